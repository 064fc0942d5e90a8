//! Recording: cut files read up to their last chunk, a killed recorder leaves a readable file,
//! recordings and rig logs replay paced by a mockable clock, memory stays bounded.

mod bridge_common;

use std::sync::Arc;
use std::time::Duration;

use bridge_common::*;
use crowntwin::bridge::bench::synthetic_frame;
use crowntwin::bridge::record::{McapRecorder, McapSource, RecorderConfig, read_recording};
use crowntwin::bridge::replay::{CsvSource, Paced};
use crowntwin::bridge::{CHANNELS, Frame, FrameSource, Mode, StopFlag};
use crowntwin::clock::{Clock, ManualClock};

fn frames(n: u64) -> Vec<Frame> {
    (0..n)
        .map(|k| {
            let mut f = synthetic_frame(k, 500.0);
            f.mode = Mode::Ffb;
            f.alarms = (k % 3) as u32;
            f
        })
        .collect()
}

fn record(path: &std::path::Path, fs: &[Frame], chunk_messages: usize) {
    let mut r = McapRecorder::create(
        path,
        RecorderConfig {
            chunk_messages,
            stats_interval_ms: 0,
            ..RecorderConfig::default()
        },
    )
    .expect("create");
    for (k, f) in fs.iter().enumerate() {
        r.write_frame(f, 1_000_000 + k as u64).expect("write");
    }
    r.finish().expect("finish");
}

#[test]
fn complete_recording_round_trips_with_units_and_nan() {
    let dir = tmp();
    let p = dir.path().join("a.mcap");
    let mut fs = frames(1000);
    fs[10].values[3] = f64::NAN;
    record(&p, &fs, 100);
    let r = read_recording(&p).expect("read");
    assert!(r.complete);
    assert_eq!(r.frames.len(), 1000);
    for (a, b) in r.frames.iter().zip(&fs) {
        assert!(same(a, b) || (a.values[3].is_nan() && b.values[3].is_nan()));
    }
    assert!(r.frames[10].values[3].is_nan());
    for (name, unit) in CHANNELS {
        assert_eq!(r.units.get(name).map(String::as_str), Some(unit));
    }
    // The summary is there for indexed readers too (Foxglove).
    let bytes = std::fs::read(&p).expect("bytes");
    let summary = mcap::Summary::read(&bytes).expect("summary").expect("has summary");
    // One chunk with the schemas and channels (flushed at creation), then 10 of 100 frames.
    assert_eq!(summary.chunk_indexes.len(), 11);
    assert!(summary.schemas.values().any(|s| s.encoding == "jsonschema"));
}

#[test]
fn truncated_recording_yields_every_complete_chunk() {
    let dir = tmp();
    let p = dir.path().join("full.mcap");
    let fs = frames(2000);
    record(&p, &fs, 100); // 20 chunks of 100
    let bytes = std::fs::read(&p).expect("bytes");
    let len = bytes.len();
    let mut offsets: Vec<usize> = (0..=40).map(|i| len * i / 40).collect();
    offsets.extend([1, 7, 8, 9, 30, len - 1, len - 8, len - 9]);
    offsets.sort_unstable();
    offsets.dedup();
    let mut last = 0;
    let cut = dir.path().join("cut.mcap");
    for &off in &offsets {
        std::fs::write(&cut, &bytes[..off]).expect("write cut");
        let r = read_recording(&cut).expect("a cut file still opens");
        let n = r.frames.len();
        // A prefix of what was written, whole chunks only, growing with the offset.
        assert_eq!(n % 100, 0, "offset {off}: {n} frames is not whole chunks");
        assert!(n >= last, "offset {off}: fewer frames than a shorter cut");
        for (a, b) in r.frames.iter().zip(&fs) {
            assert!(same(a, b), "offset {off}: invented or altered frame");
        }
        if off < len {
            assert!(!r.complete, "offset {off} of {len} reported complete");
        }
        last = n;
    }
    // Cutting off only the summary/footer loses nothing.
    assert_eq!(last, 2000);
    // Halfway through the file, about half of the chunks are there.
    std::fs::write(&cut, &bytes[..len / 2]).expect("write");
    let n = read_recording(&cut).expect("read").frames.len();
    assert!((800..=1100).contains(&n), "{n}");
}

/// Child half of the kill test: records forever until killed.
#[test]
fn child_recorder() {
    let Ok(path) = std::env::var("CROWNTWIN_CHILD_RECORD") else {
        return;
    };
    let mut r = McapRecorder::create(
        &path,
        RecorderConfig {
            chunk_messages: 50,
            ..RecorderConfig::default()
        },
    )
    .expect("create");
    let mut k = 0u64;
    loop {
        r.write_frame(&synthetic_frame(k, 500.0), k).expect("write");
        k += 1;
        if k.is_multiple_of(50) {
            std::thread::sleep(Duration::from_millis(2));
        }
    }
}

#[test]
fn recorder_killed_with_sigkill_leaves_a_readable_file() {
    let dir = tmp();
    let p = dir.path().join("killed.mcap");
    let mut child = std::process::Command::new(std::env::current_exe().expect("exe"))
        .args(["--exact", "child_recorder", "--nocapture", "--test-threads=1"])
        .env("CROWNTWIN_CHILD_RECORD", &p)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("spawn child");
    let t0 = std::time::Instant::now();
    while std::fs::metadata(&p).map(|m| m.len()).unwrap_or(0) < 200_000 {
        assert!(t0.elapsed() < Duration::from_secs(15), "child wrote too little");
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().expect("SIGKILL"); // Child::kill is SIGKILL on Unix
    let _ = child.wait();
    let r = read_recording(&p).expect("read killed file");
    assert!(!r.complete);
    assert!(r.frames.len() >= 500, "{}", r.frames.len());
    assert_eq!(r.frames.len() % 50, 0, "partial chunk surfaced");
    for (k, f) in r.frames.iter().enumerate() {
        assert!(same(f, &synthetic_frame(k as u64, 500.0)), "frame {k}");
    }
}

#[test]
fn recording_replays_paced_on_a_mock_clock() {
    let dir = tmp();
    let p = dir.path().join("r.mcap");
    let fs = frames(500); // t = 2 ms .. 1000 ms
    record(&p, &fs, 100);
    let clock = ManualClock::new();
    let mut src = Paced::with_clock(
        McapSource::open(&p).expect("open"),
        4.0,
        Arc::new(clock.clone()),
        StopFlag::new(),
    )
    .expect("paced");
    let mut n = 0;
    while let Some(f) = src.next().expect("next") {
        // Released no earlier than its due time at 4x.
        let due = (f.t_s - fs[0].t_s) / 4.0;
        assert!((clock.now().as_secs_f64() - due).abs() < 1e-6);
        n += 1;
    }
    assert_eq!(n, 500);
    let span = (fs[499].t_s - fs[0].t_s) / 4.0;
    assert!((clock.now().as_secs_f64() - span).abs() < 1e-6);
}

#[test]
fn rig_log_csv_replays_at_real_time_on_a_mock_clock() {
    let csv = CsvSource::open(rig_log()).expect("open");
    assert_eq!(csv.metadata().get("control_mode").map(String::as_str), Some("follow"));
    let clock = ManualClock::new();
    let mut src = Paced::with_clock(csv, 1.0, Arc::new(clock.clone()), StopFlag::new()).expect("paced");
    let first = src.next().expect("next").expect("row");
    let mut last = first;
    let mut n = 1u64;
    while let Some(f) = src.next().expect("next") {
        assert!(f.t_s > last.t_s);
        last = f;
        n += 1;
    }
    // Rows = lines minus 9 metadata, header and units lines (docs/rig.md §7).
    let lines = std::fs::read_to_string(rig_log()).expect("read").lines().count() as u64;
    let comments = std::fs::read_to_string(rig_log())
        .expect("read")
        .lines()
        .filter(|l| l.starts_with('#'))
        .count() as u64;
    assert_eq!(n, lines - comments - 1);
    assert_eq!(src.stats().malformed, 0);
    assert!((clock.now().as_secs_f64() - (last.t_s - first.t_s)).abs() < 1e-6);
    assert_eq!(first.mode, Mode::Follow);
    // First row of passive_wave2_6bar.csv: a hookload around 1.2 kN at 6 bar.
    let hook = first.get("wt002_hook_N").expect("hook");
    assert!((500.0..3000.0).contains(&hook), "{hook}");
}

fn rss_kib() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    s.lines()
        .find(|l| l.starts_with("VmRSS:"))?
        .split_whitespace()
        .nth(1)?
        .parse()
        .ok()
}

/// Child half of the memory test: records in a process of its own (the other tests of this
/// binary would blur a process-wide RSS) and prints RSS after warm-up and at the end.
#[test]
fn child_memory() {
    let Ok(path) = std::env::var("CROWNTWIN_CHILD_MEMORY") else {
        return;
    };
    let mut r = McapRecorder::create(&path, RecorderConfig::default()).expect("create");
    let mut k = 0u64;
    let mut write = |n: u64, r: &mut McapRecorder| {
        for _ in 0..n {
            r.write_frame(&synthetic_frame(k, 500.0), k).expect("write");
            k += 1;
        }
    };
    write(50_000, &mut r); // warm up: buffers at their steady size
    let a = rss_kib().unwrap_or(0);
    write(300_000, &mut r); // 600 more chunks, 10 min at 500 Hz
    let b = rss_kib().unwrap_or(0);
    r.finish().expect("finish");
    println!("RSS_KIB {a} {b}");
}

#[test]
fn memory_does_not_grow_with_recording_length() {
    if rss_kib().is_none() {
        return; // no /proc: nothing to measure
    }
    let dir = tmp();
    let p = dir.path().join("long.mcap");
    let out = std::process::Command::new(std::env::current_exe().expect("exe"))
        .args(["--exact", "child_memory", "--nocapture", "--test-threads=1"])
        .env("CROWNTWIN_CHILD_MEMORY", &p)
        .output()
        .expect("run child");
    let text = String::from_utf8_lossy(&out.stdout);
    let line = text
        .lines()
        .find_map(|l| l.split("RSS_KIB ").nth(1))
        .unwrap_or_else(|| panic!("child printed no RSS: {text}"));
    let v: Vec<u64> = line.split_whitespace().filter_map(|x| x.parse().ok()).collect();
    let (a, b) = (v[0], v[1]);
    // 300 k frames are ≈ 90 MB of JSON. The recorder keeps the open chunk and one index entry
    // per chunk (a few hundred bytes); 600 chunks may add well under 1 MiB.
    assert!(b.saturating_sub(a) < 1024, "RSS grew {} KiB", b.saturating_sub(a));
    assert_eq!(read_recording(&p).expect("read").frames.len(), 350_000);
}

#[test]
fn bridge_records_a_replayed_log_and_replays_its_own_recording() {
    use crowntwin::bridge::config::{BridgeConfig, SourceConfig};
    use crowntwin::bridge::run::run_bridge;
    let dir = tmp();
    let first = dir.path().join("from_csv.mcap");
    let mut cfg = BridgeConfig {
        source: SourceConfig::Replay,
        ..BridgeConfig::default()
    };
    cfg.replay.path = rig_log();
    cfg.replay.speed = f64::INFINITY;
    let s1 = run_bridge(cfg.clone(), Some(&first), StopFlag::new(), &mut |_, _| {}).expect("csv");
    let csv: Vec<Frame> = {
        let mut src = CsvSource::open(rig_log()).expect("open");
        let mut v = Vec::new();
        while let Some(f) = src.next().expect("row") {
            v.push(f);
        }
        v
    };
    assert_eq!(s1.frames, csv.len() as u64);
    // Replay the recording through the bridge like any log, record it again.
    let second = dir.path().join("from_mcap.mcap");
    cfg.replay.path = first.clone();
    let s2 = run_bridge(cfg, Some(&second), StopFlag::new(), &mut |_, _| {}).expect("mcap");
    assert_eq!(s2.frames, s1.frames);
    let r = read_recording(&second).expect("read");
    assert!(r.complete);
    assert_eq!(r.frames.len(), csv.len());
    for (a, b) in r.frames.iter().zip(&csv) {
        assert!(same(a, b));
    }
}
