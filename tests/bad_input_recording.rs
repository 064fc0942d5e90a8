//! Nothing measured is lost: `crowntwin bridge --record` on a UDP
//! peer that streams or goes quiet, ended by kill -9, SIGTERM or SIGINT; the run's limits
//! honoured while the peer is quiet; recordings never overwrite; a disk that refuses stops the
//! recording, not the mirror. Frames are compared bit for bit with what was sent.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use crowntwin::bridge::bench::synthetic_frame;
use crowntwin::bridge::record::read_recording;
use crowntwin::bridge::udp::{UdpSender, UdpSenderConfig};
use crowntwin::bridge::{Frame, N_CHANNELS};

fn exe() -> PathBuf {
    std::env::var_os("CROWNTWIN_BIN")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_BIN_EXE_crowntwin")))
}

fn free_udp_port() -> u16 {
    std::net::UdpSocket::bind("127.0.0.1:0")
        .and_then(|s| s.local_addr())
        .map(|a| a.port())
        .expect("port")
}

/// Chunk interval of the recordings here [ms]: a kill loses at most this (plus one poll).
const INTERVAL_MS: u64 = 200;

struct Bridge {
    child: Child,
    port: u16,
    record: PathBuf,
    stderr: PathBuf,
}

fn start_bridge(dir: &Path, extra: &str) -> Bridge {
    let port = free_udp_port();
    let cfg = dir.join("udp.toml");
    std::fs::write(
        &cfg,
        format!(
            "source = \"udp\"\n{extra}\n[udp]\nbind = \"127.0.0.1:{port}\"\n[record]\nchunk_messages = 100000\nchunk_interval_ms = {INTERVAL_MS}\n"
        ),
    )
    .expect("cfg");
    let record = dir.join("rec.mcap");
    let stderr = dir.join("stderr.txt");
    let child = Command::new(exe())
        .args(["bridge", "--config"])
        .arg(&cfg)
        .arg("--record")
        .arg(&record)
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&stderr).expect("stderr"))
        .spawn()
        .expect("spawn bridge");
    // The recording's header is on disk once the bridge is up.
    let t0 = Instant::now();
    while !record.exists() {
        assert!(t0.elapsed() < Duration::from_secs(20), "bridge did not start");
        std::thread::sleep(Duration::from_millis(10));
    }
    std::thread::sleep(Duration::from_millis(200));
    Bridge {
        child,
        port,
        record,
        stderr,
    }
}

fn sender(port: u16) -> UdpSender {
    UdpSender::new(&UdpSenderConfig {
        target: format!("127.0.0.1:{port}"),
        ..UdpSenderConfig::default()
    })
    .expect("sender")
}

/// Sends frames 0..n at 500 Hz.
fn stream(tx: &mut UdpSender, from: u64, n: u64) -> Vec<Frame> {
    let t0 = Instant::now();
    (from..from + n)
        .map(|k| {
            let f = synthetic_frame(k, 500.0);
            tx.send(&f).expect("send");
            let due = t0 + Duration::from_micros(2000 * (k - from + 1));
            if let Some(d) = due.checked_duration_since(Instant::now()) {
                std::thread::sleep(d);
            }
            f
        })
        .collect()
}

fn signal(child: &Child, sig: &str) {
    let ok = Command::new("kill")
        .args([sig, &child.id().to_string()])
        .status()
        .expect("kill")
        .success();
    assert!(ok, "kill {sig}");
}

fn wait_exit(child: &mut Child, limit: Duration) -> std::process::ExitStatus {
    let t0 = Instant::now();
    loop {
        if let Some(s) = child.try_wait().expect("wait") {
            return s;
        }
        if t0.elapsed() > limit {
            let _ = child.kill();
            panic!("bridge did not exit within {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn same(a: &Frame, b: &Frame) -> bool {
    a.t_s.to_bits() == b.t_s.to_bits()
        && a.mode == b.mode
        && a.alarms == b.alarms
        && (0..N_CHANNELS).all(|i| a.values[i].to_bits() == b.values[i].to_bits())
}

/// The recording holds a prefix of `sent` of at least `min` frames, bit for bit.
fn check_prefix(path: &Path, sent: &[Frame], min: usize) -> (usize, bool) {
    let r = read_recording(path).expect("read recording");
    assert!(
        r.frames.len() >= min,
        "recovered {} of {} (want ≥ {min})",
        r.frames.len(),
        sent.len()
    );
    assert!(r.frames.len() <= sent.len());
    for (k, (g, s)) in r.frames.iter().zip(sent).enumerate() {
        assert!(same(g, s), "frame {k}: {g:?} vs {s:?}");
    }
    (r.frames.len(), r.complete)
}

#[test]
fn kill_9_after_the_peer_went_quiet_loses_nothing() {
    let d = tempfile::tempdir().expect("tempdir");
    let mut b = start_bridge(d.path(), "");
    let mut tx = sender(b.port);
    let sent = stream(&mut tx, 0, 300);
    // Quiet for more than one chunk interval and one poll: the open chunk is on disk.
    std::thread::sleep(Duration::from_millis(INTERVAL_MS + 600));
    b.child.kill().expect("SIGKILL");
    let _ = b.child.wait();
    let (n, complete) = check_prefix(&b.record, &sent, sent.len());
    assert_eq!(n, 300);
    assert!(!complete, "a killed recording has no footer");
    // And the data layer opens the cut recording as a rig log.
    let log = crowntwin::data::load_log(&b.record).expect("load_log");
    assert_eq!(log.len(), 300);
    assert!(log.meta_value("recovered").is_some());
}

#[test]
fn kill_9_while_streaming_loses_at_most_one_interval() {
    let d = tempfile::tempdir().expect("tempdir");
    let mut b = start_bridge(d.path(), "");
    let mut tx = sender(b.port);
    let sent = stream(&mut tx, 0, 750);
    b.child.kill().expect("SIGKILL");
    let _ = b.child.wait();
    // One interval at 500 Hz is 100 frames; one poll (100 ms) 50 more.
    let (n, _) = check_prefix(&b.record, &sent, sent.len() - 150 - 50);
    eprintln!("kill -9 while streaming: {n} of {} frames recovered", sent.len());
}

#[test]
fn sigterm_finishes_the_recording_streaming_and_quiet() {
    for quiet in [false, true] {
        let d = tempfile::tempdir().expect("tempdir");
        let mut b = start_bridge(d.path(), "");
        let mut tx = sender(b.port);
        let sent = stream(&mut tx, 0, 400);
        if quiet {
            std::thread::sleep(Duration::from_millis(500));
        }
        signal(&b.child, "-TERM");
        if !quiet {
            // Still streaming while the bridge stops.
            let _ = stream(&mut tx, 400, 50);
        }
        let s = wait_exit(&mut b.child, Duration::from_secs(10));
        let err = std::fs::read_to_string(&b.stderr).unwrap_or_default();
        assert_eq!(s.code(), Some(0), "SIGTERM exit: {s:?} {err}");
        let r = read_recording(&b.record).expect("read");
        assert!(r.complete, "SIGTERM leaves a complete file (footer): {:?}", r.error);
        let want = if quiet { sent.len() } else { sent.len() - 5 };
        assert!(
            r.frames.len() >= want,
            "quiet {quiet}: {} of {}",
            r.frames.len(),
            sent.len()
        );
        for (k, g) in r.frames.iter().enumerate() {
            assert!(same(g, &synthetic_frame(k as u64, 500.0)), "frame {k}");
        }
    }
}

#[test]
fn ctrl_c_on_a_udp_source_is_a_clean_exit() {
    let d = tempfile::tempdir().expect("tempdir");
    let mut b = start_bridge(d.path(), "");
    let mut tx = sender(b.port);
    let sent = stream(&mut tx, 0, 100);
    std::thread::sleep(Duration::from_millis(300));
    signal(&b.child, "-INT");
    let s = wait_exit(&mut b.child, Duration::from_secs(10));
    let err = std::fs::read_to_string(&b.stderr).unwrap_or_default();
    assert_eq!(s.code(), Some(0), "{err}");
    assert!(!err.contains("Interrupted"), "{err}");
    let (n, complete) = check_prefix(&b.record, &sent, sent.len());
    assert!(complete && n == 100);
}

#[test]
fn duration_and_max_frames_hold_while_the_peer_is_quiet() {
    for extra in ["duration_s = 1.0", "max_frames = 10\nduration_s = 30.0"] {
        let d = tempfile::tempdir().expect("tempdir");
        let t0 = Instant::now();
        let mut b = start_bridge(d.path(), extra);
        if extra.starts_with("max_frames") {
            let mut tx = sender(b.port);
            stream(&mut tx, 0, 10);
        }
        let s = wait_exit(&mut b.child, Duration::from_secs(10));
        // A live source that never delivered a frame is a failed run (exit 1, after the
        // recording is finished); one that did ends cleanly.
        let want = if extra.starts_with("max_frames") { 0 } else { 1 };
        assert_eq!(s.code(), Some(want), "{extra}");
        assert!(t0.elapsed() < Duration::from_secs(8), "{extra}: {:?}", t0.elapsed());
        let r = read_recording(&b.record).expect("read");
        assert!(r.complete);
    }
}

#[test]
fn a_recording_never_overwrites_an_existing_file() {
    let d = tempfile::tempdir().expect("tempdir");
    let old = d.path().join("rec.mcap");
    std::fs::write(&old, b"an earlier recording").expect("write");
    let mut b = {
        // start_bridge waits for rec.mcap, which exists already: wait for rec.1.mcap instead.
        let port = free_udp_port();
        let cfg = d.path().join("udp.toml");
        std::fs::write(
            &cfg,
            format!("source = \"udp\"\nduration_s = 1.0\n[udp]\nbind = \"127.0.0.1:{port}\"\n"),
        )
        .expect("cfg");
        Command::new(exe())
            .args(["bridge", "--config"])
            .arg(&cfg)
            .arg("--record")
            .arg(&old)
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("spawn")
    };
    let s = wait_exit(&mut b, Duration::from_secs(15));
    // No sender: the frameless run ends with exit 1, its (empty) recording finished.
    assert_eq!(s.code(), Some(1));
    assert_eq!(std::fs::read(&old).expect("read"), b"an earlier recording");
    assert!(read_recording(d.path().join("rec.1.mcap")).expect("numbered").complete);
}

#[test]
fn a_disk_that_refuses_stops_the_recording_not_the_mirror() {
    let d = tempfile::tempdir().expect("tempdir");
    let log = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/rig/may/follow_wave2_6bar_steel.csv");
    let cfg = d.path().join("replay.toml");
    std::fs::write(
        &cfg,
        format!(
            "source = \"replay\"\n[replay]\npath = \"{}\"\nspeed = inf\n[record]\nchunk_messages = 200\ncompression = \"none\"\n",
            log.display()
        ),
    )
    .expect("cfg");
    let rec = d.path().join("rec.mcap");
    // A file-size limit of 256 KiB (SIGXFSZ ignored, so the write fails with EFBIG) stands
    // in for a full disk.
    let out = Command::new("sh")
        .arg("-c")
        .arg("trap '' XFSZ; ulimit -f 512; exec \"$0\" \"$@\"")
        .arg(exe())
        .args(["bridge", "--config"])
        .arg(&cfg)
        .arg("--record")
        .arg(&rec)
        .output()
        .expect("run");
    let err = String::from_utf8_lossy(&out.stderr);
    let code = out.status.code().expect("exit code");
    assert!(code != 0 && code != 101 && code != 134, "{code}: {err}");
    assert!(err.contains("recording stopped"), "{err}");
    // The mirror went through the whole log: 7727 rows.
    assert!(err.contains("the mirror went on: 7727 frames"), "{err}");
    let r = read_recording(&rec).expect("what was recorded is readable");
    assert!(!r.frames.is_empty() && r.frames.len() < 7727, "{}", r.frames.len());
}

/// CRC-valid datagrams from the peer's address carrying a
/// time of 1e300 s, channels of ±1e300 or ±inf. Recorded, one such message would make the whole
/// recording unreadable (`convert`: "t_s = 1e300 is beyond ±1e7 s"): the decoder refuses them
/// where they are read (counted as malformed), every genuine frame around them is recorded, and
/// the recording converts.
#[test]
fn crafted_datagrams_with_absurd_times_or_values_never_spoil_the_recording() {
    use crowntwin::bridge::datagram::{Datagram, encode};
    let d = tempfile::tempdir().expect("tempdir");
    let mut b = start_bridge(d.path(), "");
    let mut tx = sender(b.port);
    let mut sent = stream(&mut tx, 0, 200);
    let evil = std::net::UdpSocket::bind("127.0.0.1:0").expect("socket");
    let mut frame = synthetic_frame(200, 500.0);
    let mut crafted = Vec::new();
    for t in [1e300, -1e300, 2e7] {
        crafted.push(Frame { t_s: t, ..frame });
    }
    for x in [1e300, f64::INFINITY, f64::NEG_INFINITY, -2e6] {
        frame.values[7] = x;
        crafted.push(frame);
    }
    for (k, f) in crafted.iter().enumerate() {
        let dg = Datagram {
            session: 0x5eed,
            seq: 1_000 + k as u64,
            sent_unix_ns: 0,
            frame: *f,
        };
        evil.send_to(&encode(&dg), ("127.0.0.1", b.port)).expect("send");
        std::thread::sleep(Duration::from_millis(2));
    }
    sent.extend(stream(&mut tx, 200, 200));
    std::thread::sleep(Duration::from_millis(INTERVAL_MS + 100));
    signal(&b.child, "-TERM");
    let s = wait_exit(&mut b.child, Duration::from_secs(20));
    let err = std::fs::read_to_string(&b.stderr).unwrap_or_default();
    assert_eq!(s.code(), Some(0), "{s:?} {err}");
    let (n, complete) = check_prefix(&b.record, &sent, sent.len());
    assert_eq!(n, sent.len());
    assert!(complete);
    let out = d.path().join("rec.csv");
    let o = Command::new(exe())
        .arg("convert")
        .arg(&b.record)
        .arg(&out)
        .output()
        .expect("convert");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}
