//! The bad-input suite: malformed files, arguments and configs given to the
//! release binary. Every case must end in bounded time (60 s, the child is killed otherwise)
//! under a 4 GB address-space limit, with a non-zero exit that is not a panic (101) or an abort
//! (134), and a message naming the field, line or time at fault. The clean cases are here too,
//! so they stay clean.

mod common;

use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use crowntwin::data::channels::{CHANNELS, N};

/// The binary under test (CI passes the one `cargo test` built).
fn exe() -> PathBuf {
    std::env::var_os("CROWNTWIN_BIN")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_BIN_EXE_crowntwin")))
}

/// What a run of the binary did.
#[derive(Debug)]
struct Outcome {
    code: Option<i32>,
    stdout: String,
    stderr: String,
    secs: f64,
    /// The child's peak resident memory [KiB] (`VmHWM`, monotone), as last read while it ran.
    peak_kib: u64,
}

/// `VmHWM` of a running process [KiB] (None once it has exited).
fn vm_hwm_kib(pid: u32) -> Option<u64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// Longest a bad input may take before the child is killed and the test fails.
const LIMIT: Duration = Duration::from_secs(60);
/// Address-space limit of the child [KiB] (`ulimit -v`): an allocation sized from input fails
/// under it (an abort, caught as 134) instead of swapping the machine.
const MEMORY_KIB: u64 = 4 * 1024 * 1024;

fn run(args: &[&dyn AsRefOs], dir: &Path) -> Outcome {
    let out = dir.join(format!("stdout.{}", std::process::id()));
    let err = dir.join(format!("stderr.{}", std::process::id()));
    let mut cmd = std::process::Command::new("sh");
    cmd.arg("-c")
        .arg(format!("ulimit -v {MEMORY_KIB}; exec \"$0\" \"$@\""))
        .arg(exe())
        .args(args.iter().map(|a| a.os()))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdin(std::process::Stdio::null())
        .stdout(std::fs::File::create(&out).expect("stdout file"))
        .stderr(std::fs::File::create(&err).expect("stderr file"));
    let t0 = Instant::now();
    let mut child = cmd.spawn().expect("spawn crowntwin");
    let mut peak_kib = 0;
    let status = loop {
        // `sh` execs the binary: the pid is crowntwin's once the exec is done.
        if let Some(k) = vm_hwm_kib(child.id()) {
            peak_kib = peak_kib.max(k);
        }
        if let Some(s) = child.try_wait().expect("wait") {
            break s;
        }
        if t0.elapsed() > LIMIT {
            let _ = child.kill();
            let _ = child.wait();
            panic!(
                "{args:?}: no exit within {LIMIT:?} (hang)",
                args = args.iter().map(|a| a.os()).collect::<Vec<_>>()
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    Outcome {
        code: status.code(),
        stdout: std::fs::read_to_string(&out).unwrap_or_default(),
        stderr: std::fs::read_to_string(&err).unwrap_or_default(),
        secs: t0.elapsed().as_secs_f64(),
        peak_kib,
    }
}

/// Anything that is an OS string argument.
trait AsRefOs: std::fmt::Debug {
    fn os(&self) -> OsString;
}
impl AsRefOs for &str {
    fn os(&self) -> OsString {
        OsString::from(self)
    }
}
impl AsRefOs for PathBuf {
    fn os(&self) -> OsString {
        self.clone().into_os_string()
    }
}

/// A refusal: non-zero, not a panic or abort, and the message names what is wrong.
fn refused(o: &Outcome, needles: &[&str]) {
    let code = o.code.unwrap_or_else(|| panic!("killed by a signal: {o:?}"));
    assert!(code != 0, "exit 0 on bad input: {o:?}");
    assert!(code != 101 && code != 134, "panic or abort ({code}): {o:?}");
    assert!(!o.stderr.contains("panicked"), "{o:?}");
    for n in needles {
        assert!(
            o.stderr.contains(n),
            "message lacks {n:?}: {} (stdout {})",
            o.stderr,
            o.stdout
        );
    }
}

fn tmp() -> tempfile::TempDir {
    tempfile::tempdir().expect("tempdir")
}

fn header() -> String {
    let names: Vec<&str> = CHANNELS.iter().map(|c| c.name).collect();
    let units: Vec<&str> = CHANNELS.iter().map(|c| c.unit).collect();
    format!("t_s,{}\n# units: s,{}\n", names.join(","), units.join(","))
}

/// A plausible row of a passive log at time t.
fn row(t: f64) -> String {
    let z = 0.26 * (std::f64::consts::TAU * 0.08 * t).sin() / 7.0;
    format!("{t:.4},{z:.5},{z:.5},0.00000,0.50000,6.0000,6.0000,0.0,1900.0,1900.0,0.0,0.0000")
}

fn log_text(n: usize, dt: f64) -> String {
    let mut s = header();
    for k in 0..n {
        s.push_str(&row(0.01 + k as f64 * dt));
        s.push('\n');
    }
    s
}

/// A log of `n` samples from t = 0.01 s every `dt`, each filled by `fill(k, values)` from zeros.
fn synthetic_log(name: &str, n: usize, dt: f64, fill: impl Fn(usize, &mut [f64; N])) -> crowntwin::data::csvlog::Log {
    let mut log = crowntwin::data::csvlog::Log::new(name);
    for k in 0..n {
        let mut v = [0.0; N];
        fill(k, &mut v);
        log.push(&crowntwin::data::channels::Sample {
            t_s: 0.01 + k as f64 * dt,
            v,
        });
    }
    log
}

fn thesis_model() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/models/thesis.toml")
}

fn shared_log() -> PathBuf {
    common::shared_data().join("rig/may/follow_wave2_6bar_steel.csv")
}

#[test]
fn convert_never_writes_over_its_input_or_an_existing_file() {
    let d = tmp();
    let a = d.path().join("a.csv");
    std::fs::copy(shared_log(), &a).expect("copy");
    let before = std::fs::read(&a).expect("read");
    for out in [a.clone(), d.path().join(".").join("a.csv")] {
        let o = run(&[&"convert", &a, &out], d.path());
        refused(&o, &["is the input"]);
    }
    // A hard link is the same file too.
    let link = d.path().join("link.csv");
    std::fs::hard_link(&a, &link).expect("link");
    refused(&run(&[&"convert", &a, &link], d.path()), &["is the input"]);
    assert_eq!(std::fs::read(&a).expect("read"), before, "the input was touched");

    let m = d.path().join("a.mcap");
    let o = run(&[&"convert", &a, &m], d.path());
    assert_eq!(o.code, Some(0), "{o:?}");
    let first = std::fs::read(&m).expect("mcap");
    refused(&run(&[&"convert", &a, &m], d.path()), &["exists", "--force"]);
    assert_eq!(std::fs::read(&m).expect("mcap"), first);
    let o = run(&[&"convert", &a, &m, &"--force"], d.path());
    assert_eq!(o.code, Some(0), "{o:?}");
    // No temporary file is left beside the outputs.
    let names: Vec<String> = std::fs::read_dir(d.path())
        .expect("dir")
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".tmp"))
        .collect();
    assert!(names.is_empty(), "{names:?}");
}

#[test]
fn mcap_with_a_channel_missing_in_some_messages_converts_to_csv_that_reads_back() {
    use crowntwin::data::csvlog::Log;
    let d = tmp();
    // A run MCAP whose heave and hookload are absent from every third message.
    let log = synthetic_log("gappy", 300, 0.015, |k, v| {
        v[3] = 0.5;
        v[4] = 6.0;
        v[5] = 6.0;
        v[7] = 1900.0;
        if k % 3 == 1 {
            v[0] = f64::NAN;
            v[7] = f64::NAN;
        }
    });
    let m = d.path().join("gappy.mcap");
    crowntwin::data::mcap_io::write_log(&log, &[], &m).expect("write mcap");
    let c = d.path().join("gappy.csv");
    let o = run(&[&"convert", &m, &c], d.path());
    assert_eq!(o.code, Some(0), "{o:?}");
    let text = std::fs::read_to_string(&c).expect("csv");
    assert!(!text.contains("NaN"), "NaN text in the CSV");
    let back = Log::read_csv(&c).expect("crowntwin reads its own CSV back");
    assert_eq!(back.len(), 300);
    let hook = back.col(7).expect("hook");
    assert!(hook[1].is_nan() && hook[0] == 1900.0 && hook[2] == 1900.0);
    // Replaying it is refused at the first missing value, with its time.
    let o = run(&[&"compare", &c, &"--model", &thesis_model()], d.path());
    refused(&o, &["heave_cmd_m", "0.025"]);
}

#[test]
fn absurd_values_and_times_name_their_line_and_column() {
    let d = tmp();
    let mut text = log_text(50, 0.015);
    text = text.replacen("1900.0,1900.0", "1e308,1900.0", 1);
    let p = d.path().join("absurd.csv");
    std::fs::write(&p, text).expect("write");
    for args in [
        vec!["compare", "--model", "scenes/models/thesis.toml"],
        vec!["tune-ff"],
        vec!["diagnose"],
    ] {
        let mut a: Vec<&dyn AsRefOs> = vec![&args[0], &p];
        a.extend(args[1..].iter().map(|s| s as &dyn AsRefOs));
        refused(
            &run(&a, d.path()),
            &["absurd.csv:3", "wt002_hook_N", "not a rig measurement"],
        );
    }
    let inf = log_text(50, 0.015).replacen("0.0000\n", "inf\n", 1);
    let p2 = d.path().join("inf.csv");
    std::fs::write(&p2, inf).expect("write");
    refused(
        &run(&[&"convert", &p2, &d.path().join("x.mcap")], d.path()),
        &["inf.csv:3", "finite"],
    );
}

#[test]
fn a_gap_is_refused_with_its_time_instead_of_being_stepped_through() {
    let d = tmp();
    let mut text = log_text(200, 0.015);
    text.push_str(&row(5e6));
    text.push('\n');
    let p = d.path().join("gap.csv");
    std::fs::write(&p, text).expect("write");
    let o = run(&[&"compare", &p, &"--model", &thesis_model()], d.path());
    refused(&o, &["gap", "2.995"]);
    assert!(o.secs < 30.0, "{o:?}");
    // One sample at t = 1e9: beyond any logger's clock.
    let p = d.path().join("far.csv");
    std::fs::write(&p, log_text(10, 0.015) + &row(1e9) + "\n").expect("write");
    refused(
        &run(
            &[
                &"fit",
                &p,
                &"--model",
                &thesis_model(),
                &"--out",
                &d.path().join("f.toml"),
            ],
            d.path(),
        ),
        &["far.csv:13", "t_s"],
    );
}

#[test]
fn a_tiny_mcap_claiming_a_huge_record_is_refused_without_an_allocation() {
    let d = tmp();
    let mut b = b"\x89MCAP0\r\n".to_vec();
    b.push(0x01); // header record
    b.extend_from_slice(&(1u64 << 40).to_le_bytes());
    b.extend_from_slice(&[0u8; 16]);
    assert_eq!(b.len(), 33);
    let m = d.path().join("huge.mcap");
    std::fs::write(&m, &b).expect("write");
    refused(
        &run(&[&"convert", &m, &d.path().join("o.csv")], d.path()),
        &["huge.mcap"],
    );
    // As the bridge's replay source.
    let cfg = d.path().join("replay.toml");
    std::fs::write(
        &cfg,
        format!(
            "source = \"replay\"\n[replay]\npath = \"{}\"\nspeed = inf\n",
            m.display()
        ),
    )
    .expect("cfg");
    let o = run(&[&"bridge", &"--config", &cfg], d.path());
    refused(&o, &["huge.mcap"]);
    assert!(o.secs < 10.0, "{o:?}");
    // As a scene's wave log.
    let scene = d.path().join("s.toml");
    std::fs::write(
        &scene,
        format!(
            "[scene]\nname = \"s\"\nduration_s = 1.0\n[rig]\nair_pressure_bar = 6.0\n[wave]\nkind = \"log\"\npath = \"{}\"\n",
            m.display()
        ),
    )
    .expect("scene");
    refused(
        &run(&[&"run", &scene, &"--out", &d.path().join("out")], d.path()),
        &["huge.mcap"],
    );
}

#[test]
fn corrupt_records_a_log_does_not_need_lose_none_of_its_messages() {
    // The `mcap` crate (0.26) panics on an attachment record shorter than its header and CRC,
    // found by the fuzzer. crowntwin's readers parse only channels, messages and metadata, so
    // corrupt schemas, attachments, indexes or statistics cost nothing: every message reads.
    let d = tmp();
    let log = synthetic_log("whole", 200, 0.015, |k, v| {
        v[3] = 0.5 + 0.01 * k as f64;
        v[7] = 1900.0;
    });
    let m = d.path().join("whole.mcap");
    crowntwin::data::mcap_io::write_log(&log, &[], &m).expect("write mcap");
    let bytes = std::fs::read(&m).expect("read");
    // After the magic (8 bytes) and the header record (opcode, u64 length, body).
    let header_len = u64::from_le_bytes(bytes[9..17].try_into().expect("8 bytes")) as usize;
    let at = 17 + header_len;
    let want = crowntwin::data::mcap_io::read_log(&m).expect("the whole file reads");
    assert_eq!(want.len(), 200);
    let (schema, message_index, chunk_index, attachment, attachment_index) = (0x03, 0x07, 0x08, 0x09, 0x0a);
    let (statistics, metadata_index, summary_offset) = (0x0b, 0x0d, 0x0e);
    for opcode in [
        schema,
        message_index,
        chunk_index,
        attachment,
        attachment_index,
        statistics,
        metadata_index,
        summary_offset,
    ] {
        for body_len in [0usize, 3, 8, 20, 31, 40] {
            for fill in [0x00u8, 0x18, 0xff] {
                let mut b = bytes[..at].to_vec();
                b.push(opcode);
                b.extend_from_slice(&(body_len as u64).to_le_bytes());
                b.extend(std::iter::repeat_n(fill, body_len));
                b.extend_from_slice(&bytes[at..]);
                let case = format!("opcode {opcode:#04x}, {body_len} bytes of {fill:#04x}");
                let got = crowntwin::data::mcap_io::read_log_from(&b[..], "spliced.mcap")
                    .unwrap_or_else(|e| panic!("{case}: {e}"));
                assert_eq!(got.t, want.t, "{case}");
                assert_eq!(got.col(3), want.col(3), "{case}");
                if fill == 0x18 && body_len == 20 {
                    // The bridge's replay source reads the same way.
                    let p = d.path().join(format!("spliced_{opcode}.mcap"));
                    std::fs::write(&p, &b).expect("write");
                    let r = crowntwin::bridge::record::read_recording(&p).expect("opens");
                    assert!(r.complete, "{case}: {:?}", r.error);
                    assert_eq!(r.frames.len(), 200, "{case}");
                }
            }
        }
    }
    // The fuzzer's input itself: refused with the file's name, no panic.
    let found = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/corpus/mcap/regress_short_attachment.mcap");
    let bytes = std::fs::read(&found).expect("the fuzzer's input");
    let e = crowntwin::data::mcap_io::read_log_from(&bytes[..], "found.mcap").expect_err("no messages");
    assert!(e.to_string().contains("found.mcap"), "{e}");
}

fn scene_with(d: &Path, name: &str, header_extra: &str, wave: &str, extra: &str) -> PathBuf {
    let p = d.join(format!("{name}.toml"));
    std::fs::write(
        &p,
        format!(
            "[scene]\nname = \"{name}\"\nduration_s = 2.0\n{header_extra}\n[rig]\nair_pressure_bar = 6.0\n[wave]\n{wave}\n{extra}"
        ),
    )
    .expect("scene");
    p
}

#[test]
fn scene_sizes_steps_and_non_finite_waves_are_refused_by_field() {
    let d = tmp();
    let cases = [
        ("step", "step_s = 1e-300", "kind = \"wave1\"", "", "scene.step_s"),
        ("step0", "step_s = 0.0", "kind = \"wave1\"", "", "scene.step_s"),
        ("stepneg", "step_s = -0.001", "kind = \"wave1\"", "", "scene.step_s"),
        ("dur", "", "kind = \"wave1\"", "", ""),
        (
            "amp",
            "",
            "kind = \"sine\"\namplitude_m = nan\nfreq_hz = 0.1",
            "",
            "wave.amplitude_m",
        ),
        ("ramp", "", "kind = \"wave2\"\nramp_s = nan", "", "wave.ramp_s"),
        (
            "comp",
            "",
            "kind = \"jonswap\"\nhs_full_m = 1.0\ntp_s = 8.0\ncomponents = 1000000000000",
            "",
            "wave.components",
        ),
        (
            "ident",
            "",
            "kind = \"wave1\"",
            "[controller]\nmode = \"follow\"\n[controller.schedule]\nident_window_s = 1e300\n",
            "ident_window_s",
        ),
        ("effect", "model = \"bogus.toml\"", "kind = \"wave1\"", "", "bogus.toml"),
        // Beyond the kinds above: the MRU filter's period.
        (
            "mru0",
            "",
            "kind = \"wave1\"",
            "[sensors]\nmru_period_s = 0.0\n",
            "sensors.mru_period_s",
        ),
        (
            "mrunan",
            "",
            "kind = \"wave1\"",
            "[sensors]\nmru_period_s = nan\n",
            "sensors.mru_period_s",
        ),
    ];
    for (name, h, w, x, field) in cases {
        let s = scene_with(d.path(), name, h, w, x);
        if name == "dur" {
            let text = std::fs::read_to_string(&s)
                .expect("read")
                .replace("duration_s = 2.0", "duration_s = 1e12");
            std::fs::write(&s, text).expect("write");
            refused(
                &run(&[&"run", &s, &"--out", &d.path().join("o")], d.path()),
                &["scene.duration_s"],
            );
            continue;
        }
        refused(&run(&[&"run", &s, &"--out", &d.path().join("o")], d.path()), &[field]);
    }
    // --frames at an absurd rate.
    let s = scene_with(d.path(), "fps", "", "kind = \"wave1\"", "");
    for fps in ["1e17", "1e300", "0"] {
        refused(
            &run(
                &[
                    &"run",
                    &s,
                    &"--out",
                    &d.path().join("o"),
                    &"--frames",
                    &d.path().join("f"),
                    &"--fps",
                    &fps,
                ],
                d.path(),
            ),
            &["--fps"],
        );
    }
}

#[test]
fn a_wave_log_without_heave_in_one_message_is_refused_with_its_time() {
    let d = tmp();
    let log = synthetic_log("w", 400, 0.01, |k, v| {
        v[0] = if k == 123 { f64::NAN } else { 0.01 };
        v[3] = 0.5;
        v[4] = 6.0;
        v[5] = 6.0;
        v[7] = 1900.0;
    });
    let m = d.path().join("w.mcap");
    crowntwin::data::mcap_io::write_log(&log, &[], &m).expect("mcap");
    let s = scene_with(
        d.path(),
        "wl",
        "",
        &format!("kind = \"log\"\npath = \"{}\"", m.display()),
        "",
    );
    refused(
        &run(&[&"run", &s, &"--out", &d.path().join("o")], d.path()),
        &["heave_cmd_m", "1.24"],
    );
}

#[test]
fn bridge_rig_sim_and_bench_bounds_name_their_field() {
    let d = tmp();
    let rs = d.path().join("rs.toml");
    let log = shared_log();
    std::fs::write(
        &rs,
        format!(
            "duration_s = inf\n[replay]\npath = \"{}\"\n[udp]\nenabled = false\n[opcua]\nenabled = false\n",
            log.display()
        ),
    )
    .expect("cfg");
    refused(&run(&[&"rig-sim", &"--config", &rs], d.path()), &["duration_s"]);
    for (body, field) in [
        ("source = \"udp\"\n[record]\nchunk_messages = 0\n", "chunk_messages"),
        (
            "source = \"udp\"\n[record]\nchunk_interval_ms = 0\n",
            "chunk_interval_ms",
        ),
        ("source = \"udp\"\n[udp]\noffset_window_s = inf\n", "offset_window_s"),
        ("source = \"udp\"\n[udp]\npeer = \"not an address\"\n", "peer"),
        ("source = \"udp\"\nduration_s = -1.0\n", "duration_s"),
        ("source = \"replay\"\n[replay]\nspeed = nan\n", "speed"),
    ] {
        let c = d.path().join("b.toml");
        std::fs::write(&c, body).expect("cfg");
        refused(&run(&[&"bridge", &"--config", &c], d.path()), &[field]);
    }
    refused(
        &run(&[&"bench", &"bridge", &"--seconds", &"1e20"], d.path()),
        &["--seconds"],
    );
    // The simulated benchmarks' length (a capacity-overflow panic at 1e300) and
    // repetitions (1e12 ran forever).
    refused(
        &run(&[&"bench", &"plant", &"--seconds", &"1e300"], d.path()),
        &["--seconds"],
    );
    refused(
        &run(
            &[&"bench", &"plant", &"--seconds", &"1", &"--repeat", &"1000000000000"],
            d.path(),
        ),
        &["--repeat"],
    );
    refused(
        &run(
            &[&"bench", &"bridge", &"--seconds", &"3000", &"--rate", &"100000"],
            d.path(),
        ),
        &["frames"],
    );
}

#[test]
fn the_clean_cases_stay_clean() {
    let d = tmp();
    // One data row.
    let one = d.path().join("one.csv");
    std::fs::write(&one, log_text(1, 0.015)).expect("write");
    let o = run(&[&"compare", &one, &"--model", &thesis_model()], d.path());
    refused(&o, &[]);
    // Duplicate time.
    let dup = d.path().join("dup.csv");
    std::fs::write(&dup, log_text(5, 0.015) + &row(0.01 + 4.0 * 0.015) + "\n").expect("write");
    refused(
        &run(&[&"compare", &dup, &"--model", &thesis_model()], d.path()),
        &["dup.csv:8", "repeats"],
    );
    // Unknown effect ids.
    refused(
        &run(&[&"diagnose", &shared_log(), &"--effects", &"warp_drive"], d.path()),
        &["warp_drive"],
    );
    // NaN in a model.
    let model = d.path().join("nan.toml");
    let text = std::fs::read_to_string(thesis_model()).expect("model");
    std::fs::write(&model, text.replacen("mass = 220.0", "mass = nan", 1)).expect("write");
    refused(
        &run(&[&"compare", &shared_log(), &"--model", &model], d.path()),
        &["mass"],
    );
    // A cut MCAP converts what is complete.
    let m = d.path().join("run.mcap");
    assert_eq!(run(&[&"convert", &shared_log(), &m], d.path()).code, Some(0));
    let bytes = std::fs::read(&m).expect("read");
    let cut = d.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).expect("write");
    let o = run(&[&"convert", &cut, &d.path().join("cut.csv")], d.path());
    assert!(o.code.is_some_and(|c| c != 101 && c != 134), "{o:?}");
}

/// The thesis model with `extra` appended (custom effects).
fn model_with(d: &Path, name: &str, extra: &str) -> PathBuf {
    let p = d.join(format!("{name}.toml"));
    let text = std::fs::read_to_string(thesis_model()).expect("model");
    std::fs::write(&p, format!("{text}\n{extra}")).expect("write model");
    p
}

/// No output and no temporary file in `dir` (a failed run leaves nothing half-written).
fn nothing_written(dir: &Path) {
    let names: Vec<String> = std::fs::read_dir(dir)
        .map(|r| {
            r.flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default();
    assert!(
        names
            .iter()
            .all(|n| !n.starts_with("run.") && !n.ends_with(".tmp") && n != "summary.json"),
        "{names:?}"
    );
}

#[test]
fn a_run_whose_plant_diverges_or_whose_sensor_term_fails_stops_with_the_time_and_term() {
    let d = tmp();
    // A custom force that is a number until t = 1.5 s: ln of a negative after (docs/rig.md §6: a
    // term that goes non-finite stops the run, naming the term).
    let force = model_with(
        d.path(),
        "force",
        "[[custom]]\nname = \"bad_force\"\nkind = \"force\"\nexpression = \"1[N] * ln(1.5 - t / 1[s])\"\n",
    );
    // A load-cell reading through a term that fails at t = 2 s.
    let sensor = model_with(
        d.path(),
        "sensor",
        "[[custom]]\nname = \"bad_gain\"\nkind = \"sensor\"\nchannel = \"wt002_hook_N\"\nexpression = \"x * (1 + 0.01 * ln(2 - t / 1[s]))\"\n",
    );
    for (model, needles) in [
        (&force, vec!["diverged", "bad_force", "t = 1.50"]),
        (&sensor, vec!["sensor term", "bad_gain", "t = 2.00"]),
    ] {
        let s = scene_with(
            d.path(),
            "div",
            &format!("model = \"{}\"", model.display()),
            "kind = \"wave2\"",
            "",
        );
        let text = std::fs::read_to_string(&s)
            .expect("scene")
            .replace("duration_s = 2.0", "duration_s = 5.0");
        std::fs::write(&s, text).expect("scene");
        let out = d.path().join("out");
        refused(&run(&[&"run", &s, &"--out", &out], d.path()), &needles);
        nothing_written(&out);
    }
    // The diverging force on a rig log: compare and fit are errors, never a NaN table.
    let o = run(&[&"compare", &shared_log(), &"--model", &force], d.path());
    refused(&o, &["diverge", "bad_force"]);
    assert!(!o.stdout.contains("NaN"), "{o:?}");
    let fitted = d.path().join("fitted.toml");
    let o = run(
        &[&"fit", &shared_log(), &"--model", &force, &"--out", &fitted],
        d.path(),
    );
    refused(&o, &["diverge"]);
    assert!(!fitted.exists());
}

#[test]
fn a_long_run_streams_its_outputs_in_bounded_memory() {
    let d = tmp();
    // Passive runs of 150 s and 1500 s, the outputs streamed: a run that kept its rows would
    // hold 90 000 more of them (≈ 250 bytes each in memory: 22 MB more).
    let mut peaks = Vec::new();
    for secs in [150.0, 1500.0] {
        let s = scene_with(d.path(), "long", "step_s = 0.002", "kind = \"wave1\"", "");
        let text = std::fs::read_to_string(&s)
            .expect("scene")
            .replace("duration_s = 2.0", &format!("duration_s = {secs}"));
        std::fs::write(&s, text).expect("scene");
        let out = d.path().join(format!("o{secs}"));
        let o = run(&[&"run", &s, &"--out", &out], d.path());
        assert_eq!(o.code, Some(0), "{o:?}");
        let log = crowntwin::data::csvlog::Log::read_csv(&out.join("run.csv")).expect("run.csv reads");
        let rows = log.len();
        // PLC Log's ≈ 15 ms: every row reached the file.
        assert!(
            (rows as f64 - secs / 0.015).abs() < 0.05 * secs / 0.015,
            "{rows} rows in {secs} s"
        );
        let mcap = crowntwin::data::mcap_io::read_log(&out.join("run.mcap")).expect("run.mcap reads");
        assert_eq!(mcap.len(), rows);
        // The same rows (the CSV writes time at 0.1 ms).
        assert!(mcap.t.iter().zip(&log.t).all(|(a, b)| (a - b).abs() <= 5e-5));
        eprintln!("{secs} s: {rows} rows, peak {} KiB, {:.1} s", o.peak_kib, o.secs);
        peaks.push((rows, o.peak_kib));
    }
    let grown_kib = peaks[1].1.saturating_sub(peaks[0].1);
    let more_rows = peaks[1].0 - peaks[0].0;
    // Kept rows would cost ≥ 200 bytes each; streamed, the peak grows by less than a tenth of that.
    assert!(
        (grown_kib as f64) * 1024.0 < 20.0 * more_rows as f64,
        "peak grew {grown_kib} KiB for {more_rows} more rows: {peaks:?}"
    );
}

#[test]
fn a_killed_run_leaves_temporaries_that_read_as_a_cut_log() {
    let d = tmp();
    let s = scene_with(d.path(), "kill", "step_s = 0.002", "kind = \"wave1\"", "");
    let text = std::fs::read_to_string(&s)
        .expect("scene")
        .replace("duration_s = 2.0", "duration_s = 20000.0");
    std::fs::write(&s, text).expect("scene");
    let out = d.path().join("o");
    let mut child = std::process::Command::new(exe())
        .args([
            std::ffi::OsStr::new("run"),
            s.as_os_str(),
            std::ffi::OsStr::new("--out"),
            out.as_os_str(),
        ])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("spawn");
    let temp = |prefix: &str| -> Option<PathBuf> {
        std::fs::read_dir(&out)
            .ok()?
            .flatten()
            .map(|e| e.path())
            .find(|p| p.file_name().is_some_and(|n| n.to_string_lossy().starts_with(prefix)))
    };
    // Until the streamed CSV holds some 10 000 rows (1 MB) and the MCAP some chunks.
    let t0 = Instant::now();
    loop {
        let big = |p: Option<PathBuf>, n: u64| p.and_then(|p| std::fs::metadata(p).ok()).is_some_and(|m| m.len() > n);
        if big(temp(".run.csv."), 1 << 20) && big(temp(".run.mcap."), 1 << 20) {
            break;
        }
        assert!(t0.elapsed() < LIMIT, "the run wrote nothing in {LIMIT:?}");
        assert!(child.try_wait().expect("wait").is_none(), "the run ended early");
        std::thread::sleep(Duration::from_millis(50));
    }
    child.kill().expect("kill -9");
    let _ = child.wait();
    assert!(
        !out.join("run.csv").exists(),
        "a killed run left a complete-looking run.csv"
    );
    let csv = temp(".run.csv.").expect("the CSV's temporary");
    let log = crowntwin::data::csvlog::Log::read_csv(&csv).expect("a killed run's CSV reads");
    assert!(log.len() > 5_000, "{} rows", log.len());
    let mcap = crowntwin::data::mcap_io::read_log(&temp(".run.mcap.").expect("the MCAP's temporary"))
        .expect("the cut MCAP reads");
    assert!(mcap.len() > 1_000, "{} rows", mcap.len());
    // What the MCAP kept is what the CSV kept, row for row.
    let n = mcap.len().min(log.len());
    // (The CSV writes time at 0.1 ms.)
    assert!(mcap.t[..n].iter().zip(&log.t[..n]).all(|(a, b)| (a - b).abs() <= 5e-5));
}

/// More inputs of the same kinds as the cases above: expressions and spreadsheet exports.
#[test]
fn red_team_expressions_and_spreadsheet_exports() {
    let d = tmp();
    // A custom expression of 100 000 unary minuses, or of 100 000 chained powers: the parser
    // recursed once per operator and overflowed its stack (abort, 134). Now a message.
    // Beyond the expression length the length limit answers first; within it, the chain limit.
    for (name, expr, says) in [
        ("negs", format!("{}1[N]", "-".repeat(100_000)), "characters"),
        ("pows", format!("1[N] * {}2", "2^".repeat(100_000)), "characters"),
        (
            "negs_short",
            format!("{}1[N]", "-".repeat(300)),
            "unary operators and powers",
        ),
        (
            "pows_short",
            format!("1[N] * {}2", "2^".repeat(300)),
            "unary operators and powers",
        ),
    ] {
        let m = model_with(
            d.path(),
            name,
            &format!("[[custom]]\nname = \"{name}\"\nkind = \"force\"\nexpression = \"{expr}\"\n"),
        );
        refused(
            &run(&[&"compare", &shared_log(), &"--model", &m], d.path()),
            &[name, says],
        );
    }
    // A CSV with a UTF-8 byte-order mark (spreadsheets write one) reads as without it.
    let text = std::fs::read_to_string(shared_log()).expect("log");
    let bom = d.path().join("bom.csv");
    std::fs::write(&bom, format!("\u{feff}{text}")).expect("write");
    let a = crowntwin::data::csvlog::Log::read_csv(&bom).expect("a BOM is not a column name");
    let b = crowntwin::data::csvlog::Log::read_csv(&shared_log()).expect("log");
    assert_eq!((a.len(), &a.t, &a.cols), (b.len(), &b.t, &b.cols));
    let o = run(&[&"convert", &bom, &d.path().join("bom.mcap")], d.path());
    assert_eq!(o.code, Some(0), "{o:?}");
}

/// The bridge's CSV replay source once counted every row with an empty cell (a channel not
/// measured, as `convert` writes a recording's `null`) as malformed and dropped it, so a
/// converted recording replayed with those rows lost. It reads them as crowntwin's own reader
/// does now, and still skips what no rig log could hold.
#[test]
fn the_bridge_replays_a_csv_with_cells_not_measured_row_for_row() {
    use crowntwin::bridge::FrameSource;
    use crowntwin::bridge::replay::CsvSource;
    let d = tmp();
    let log = synthetic_log("gappy", 300, 0.015, |k, v| {
        v[3] = 0.5;
        v[4] = 6.0;
        v[5] = 6.0;
        v[7] = if k % 3 == 1 { f64::NAN } else { 1900.0 };
    });
    let p = d.path().join("gappy.csv");
    log.write_csv(&p).expect("write");
    let mut src = CsvSource::open(&p).expect("open");
    let mut frames = Vec::new();
    while let Some(f) = src.next().expect("next") {
        frames.push(f);
    }
    assert_eq!(frames.len(), 300, "{:?}", src.stats());
    assert!(frames[1].values[7].is_nan() && frames[0].values[7] == 1900.0);
    // A value no rig log could hold is skipped, counted.
    let text = std::fs::read_to_string(&p)
        .expect("read")
        .replacen(",1900.0,", ",1e300,", 1);
    std::fs::write(&p, text).expect("write");
    let mut src = CsvSource::open(&p).expect("open");
    let mut n = 0;
    while src.next().expect("next").is_some() {
        n += 1;
    }
    assert_eq!((n, src.stats().malformed), (299, 1));
}

/// A file that is not there is named with its cause once (the library's messages carry their
/// cause; the binary does not repeat it from the error chain).
#[test]
fn a_missing_file_is_named_with_its_cause_once() {
    let d = tmp();
    let missing = d.path().join("no_such_model.toml");
    let o = run(
        &[
            &"fit",
            &"--model",
            &missing,
            &"--out",
            &d.path().join("fit.toml"),
            &shared_log(),
        ],
        d.path(),
    );
    refused(&o, &["no_such_model.toml", "cannot read"]);
    let cause = std::io::Error::from_raw_os_error(2).to_string(); // ENOENT, as the OS says it
    assert_eq!(o.stderr.matches(&cause).count(), 1, "{}", o.stderr);
    assert!(!d.path().join("fit.toml").exists());
}

/// A scene that ends within the platform's start-up ramp runs, and says why it has no hookload
/// figures instead of printing NaN.
#[test]
fn a_scene_shorter_than_its_ramp_says_so_instead_of_nan() {
    let d = tmp();
    let scene = scene_with(d.path(), "short", "", "kind = \"wave2\"\nramp_s = 10.0", "");
    let out = d.path().join("out");
    let o = run(&[&"run", &scene, &"--out", &out], d.path());
    assert_eq!(o.code, Some(0), "{o:?}");
    assert!(!o.stdout.contains("NaN") && !o.stderr.contains("NaN"), "{o:?}");
    assert!(o.stdout.contains("start-up ramp"), "{o:?}");
}

/// Makes a FIFO at `p` (a reader that opened it would block until a writer came).
fn fifo(p: &Path) {
    let c = std::ffi::CString::new(p.as_os_str().as_encoded_bytes()).expect("path");
    // SAFETY: a valid NUL-terminated path.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0, "mkfifo");
}

/// Every reader opens through one bounded function: a device, a FIFO or a folder given as any
/// input (log, model, scene, a scene's model or wave log, bridge config, tag map, sweep spec) is
/// refused at once with its path, never read until the kernel kills the process.
#[test]
fn endless_and_special_sources_are_refused_by_path_for_every_reader() {
    let d = tmp();
    let pipe = d.path().join("pipe.csv");
    fifo(&pipe);
    let folder = d.path().join("folder.toml");
    std::fs::create_dir(&folder).expect("dir");
    let zero = PathBuf::from("/dev/zero");
    let (tm, sl) = (thesis_model(), shared_log());
    for bad in [&zero, &pipe, &folder] {
        let name = bad.display().to_string();
        let s_model = scene_with(d.path(), "sm", &format!("model = \"{name}\""), "kind = \"wave1\"", "");
        let s_wave = scene_with(d.path(), "sw", "", &format!("kind = \"log\"\npath = \"{name}\""), "");
        let bridge = d.path().join("bridge.toml");
        std::fs::write(&bridge, format!("source = \"replay\"\n[replay]\npath = \"{name}\"\n")).expect("cfg");
        let opc = d.path().join("opc.toml");
        std::fs::write(
            &opc,
            format!("source = \"opcua\"\n[opcua]\nendpoint = \"opc.tcp://127.0.0.1:1\"\ntagmap = \"{name}\"\n"),
        )
        .expect("cfg");
        let out = d.path().join("out");
        let fit_out = d.path().join("fit.toml");
        let fmu_out = d.path().join("rig.fmu");
        let cases: Vec<Vec<&dyn AsRefOs>> = vec![
            vec![&"compare", bad, &"--model", &tm],
            vec![&"compare", &sl, &"--model", bad],
            vec![&"fit", bad, &"--model", &tm, &"--out", &fit_out],
            vec![&"diagnose", bad],
            vec![&"tune-ff", bad],
            vec![&"run", bad, &"--out", &out],
            vec![&"run", &s_model, &"--out", &out],
            vec![&"run", &s_wave, &"--out", &out],
            vec![&"bridge", &"--config", bad],
            vec![&"bridge", &"--config", &bridge],
            vec![&"bridge", &"--config", &opc],
            vec![&"rig-sim", &"--config", bad],
            vec![&"sweep", bad, &"--out", &out],
            vec![&"fmu", &"--model", bad, &"--out", &fmu_out],
        ];
        for c in &cases {
            let o = run(c, d.path());
            // The replay source is refused by its extension before it is opened.
            if o.stderr.contains("needs a .csv or .mcap") {
                refused(&o, &[&name]);
                continue;
            }
            refused(&o, &[&name, "not a regular file"]);
            assert!(o.peak_kib < 1024 * 1024, "{c:?} read {} KiB", o.peak_kib);
        }
        let conv = d.path().join("c.csv");
        refused(
            &run(&[&"convert", bad, &conv], d.path()),
            &[&name, "not a regular file"],
        );
        assert!(!conv.exists());
    }
}

/// The unit and expression parsers are bounded whatever the text: deep parentheses, endless
/// sums and exponents beyond any dimension are messages naming the parameter, never a stack
/// overflow (134) or a wrapped dimension — also inside a sweep worker's thread.
#[test]
fn deep_units_long_expressions_and_huge_exponents_fail_cleanly() {
    let d = tmp();
    let k = "params = { k = \"1 N\" }".to_string();
    let cases: Vec<(&str, String, String, &str)> = vec![
        (
            "deep_unit",
            format!(
                "params = {{ k = \"1 {}N{}\" }}",
                "(".repeat(100_000),
                ")".repeat(100_000)
            ),
            "-k".into(),
            "unit",
        ),
        (
            "nested_unit",
            format!("params = {{ k = \"1 {}N{}\" }}", "(".repeat(9), ")".repeat(9)),
            "-k".into(),
            "nest",
        ),
        (
            "wrap_unit",
            format!("params = {{ k = \"1 {}\" }}", vec!["m"; 60].join("*")),
            "-k".into(),
            "beyond",
        ),
        ("long_sum", k.clone(), format!("k{}", "+k".repeat(50_000)), "characters"),
        ("wrap_expr", k, format!("k{} / k^2", "*s".repeat(60)), "beyond"),
    ];
    for (name, params, expr, needle) in &cases {
        let m = model_with(
            d.path(),
            name,
            &format!("[[custom]]\nname = \"{name}\"\nkind = \"force\"\nexpression = \"{expr}\"\n{params}\n"),
        );
        refused(
            &run(&[&"compare", &shared_log(), &"--model", &m], d.path()),
            &[name, needle],
        );
    }
    // The same unit inside a sweep: its workers are threads with small stacks.
    let m = d.path().join("deep_unit.toml");
    let base = scene_with(
        d.path(),
        "base",
        &format!("model = \"{}\"", m.display()),
        "kind = \"wave1\"",
        "",
    );
    let spec = d.path().join("spec.toml");
    std::fs::write(
        &spec,
        format!(
            "[sweep]\nname = \"deep\"\nbase = \"{}\"\n[[axis]]\nkey = \"rig.air_pressure_bar\"\nvalues = [6.0, 7.0]\n",
            base.display()
        ),
    )
    .expect("spec");
    // Each cell fails with the message in its row; the sweep itself survives (no abort).
    let sw = d.path().join("sw");
    let o = run(&[&"sweep", &spec, &"--out", &sw], d.path());
    assert_eq!(o.code, Some(0), "{o:?}");
    assert!(o.stdout.contains("2 with errors"), "{o:?}");
    let table = std::fs::read_to_string(sw.join("table.json")).expect("table");
    assert!(table.contains("deep_unit") && table.contains("unit"), "{table}");
}

/// A sweep's cell count is the product of its axes and is checked when the spec is read:
/// nothing is allocated for or written of a sweep over the bound.
#[test]
fn a_sweep_of_too_many_cells_is_refused_before_anything_is_written() {
    let d = tmp();
    let base = scene_with(d.path(), "base", "", "kind = \"wave1\"", "");
    for n in [1_000usize, 100_000] {
        let spec = d.path().join(format!("big{n}.toml"));
        std::fs::write(
            &spec,
            format!(
                "[sweep]\nname = \"big\"\nbase = \"{}\"\n[[axis]]\nkey = \"rig.air_pressure_bar\"\ngrid = {{ from = 5.0, to = 7.0, n = {n} }}\n[[axis]]\nkey = \"scene.duration_s\"\ngrid = {{ from = 1.0, to = 2.0, n = {n} }}\n",
                base.display()
            ),
        )
        .expect("spec");
        let out = d.path().join(format!("out{n}"));
        let o = run(&[&"sweep", &spec, &"--out", &out], d.path());
        refused(&o, &["cells", "10000", "axis rig.air_pressure_bar"]);
        let written = std::fs::read_dir(&out).map(|r| r.count()).unwrap_or(0);
        assert_eq!(written, 0, "a refused sweep wrote {written} files");
    }
}

/// Bytes of every file under `dir` (the inputs a table case must not touch).
fn snapshot(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut v = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(p) = stack.pop() {
        for e in std::fs::read_dir(&p).expect("dir").flatten() {
            let q = e.path();
            match e.file_type() {
                Ok(t) if t.is_dir() => stack.push(q),
                Ok(t) if t.is_file() => v.push((q.clone(), std::fs::read(&q).expect("read"))),
                _ => {}
            }
        }
    }
    v.sort();
    v
}

/// One output rule for every writer, as a table: each subcommand × {its input as the output,
/// an existing output, an impossible place}. Each case is refused before any work, names the
/// path, and leaves every input (and the existing output) byte for byte as it was.
#[test]
fn every_writer_follows_one_output_rule() {
    let d = tmp();
    let inp = d.path().join("in");
    std::fs::create_dir(&inp).expect("dir");
    let log = inp.join("log.csv");
    std::fs::copy(shared_log(), &log).expect("copy");
    let model = inp.join("model.toml");
    std::fs::copy(thesis_model(), &model).expect("copy");
    let scene = inp.join("scene.toml");
    std::fs::write(
        &scene,
        "[scene]\nname = \"s\"\nduration_s = 2.0\nmodel = \"model.toml\"\n[rig]\nair_pressure_bar = 6.0\n[wave]\nkind = \"wave1\"\n",
    )
    .expect("scene");
    let bridge = inp.join("bridge.toml");
    std::fs::write(
        &bridge,
        "source = \"replay\"\nduration_s = 1.0\n[replay]\npath = \"log.csv\"\nspeed = inf\n",
    )
    .expect("cfg");
    let spec = inp.join("spec.toml");
    std::fs::write(
        &spec,
        "[sweep]\nname = \"t\"\nbase = \"scene.toml\"\n[[axis]]\nkey = \"rig.air_pressure_bar\"\nvalues = [6.0]\n",
    )
    .expect("spec");
    let existing = d.path().join("existing");
    std::fs::create_dir(&existing).expect("dir");
    let old = existing.join("old.txt");
    std::fs::write(&old, "keep").expect("write");
    let ex_file = d.path().join("existing.out");
    std::fs::write(&ex_file, "keep").expect("write");
    // A path under a regular file: no place can be made there (root or not).
    let nowhere = log.join("sub").join("out");
    let before_in = snapshot(&inp);
    // (subcommand, arguments before the output, output flag, what is written: file or folder)
    type Case<'a> = (&'a str, Vec<&'a dyn AsRefOs>, Option<&'a str>, bool, &'a Path);
    let cases: Vec<Case> = vec![
        ("convert", vec![&"convert", &log], None, true, &log),
        (
            "fit",
            vec![&"fit", &log, &"--model", &model, &"--params", &"core.mass"],
            Some("--out"),
            true,
            &model,
        ),
        ("render", vec![&"render", &scene], Some("--out"), true, &scene),
        ("fmu", vec![&"fmu", &"--model", &model], Some("--out"), true, &model),
        ("run", vec![&"run", &scene], Some("--out"), false, &inp),
        (
            "table",
            vec![&"run", &"--table", &"--model", &model],
            Some("--out"),
            false,
            &inp,
        ),
        (
            "compare",
            vec![&"compare", &log, &"--model", &model],
            Some("--out"),
            false,
            &inp,
        ),
        (
            "diagnose",
            vec![&"diagnose", &log, &"--model", &model],
            Some("--out"),
            false,
            &inp,
        ),
        ("sweep", vec![&"sweep", &spec], Some("--out"), false, &inp),
        (
            "bridge",
            vec![&"bridge", &"--config", &bridge],
            Some("--record"),
            true,
            &log,
        ),
        (
            "gui",
            vec![&"gui", &scene, &"--exit-after", &"1"],
            Some("--screenshot"),
            true,
            &scene,
        ),
    ];
    for (name, args, flag, file, input) in &cases {
        let with = |out: &Path, force: bool| -> Outcome {
            let mut a: Vec<&dyn AsRefOs> = args.clone();
            let out = out.to_path_buf();
            let f: &dyn AsRefOs = &"--force";
            if let Some(fl) = flag {
                a.push(fl);
            }
            a.push(&out);
            if force {
                a.push(f);
            }
            run(&a, d.path())
        };
        // 1. The input as the output: refused even with --force (a folder output holding an input
        // is refused too).
        let o = with(input, true);
        refused(&o, &[&input.display().to_string()]);
        assert!(
            o.stderr.contains("is the input") || o.stderr.contains("holds the input"),
            "{name}: {o:?}"
        );
        assert_eq!(snapshot(&inp), before_in, "{name}: an input changed");
        // 2. An existing output without --force.
        let target = if *file { ex_file.clone() } else { existing.clone() };
        let o = with(&target, false);
        if *name == "bridge" {
            // A recording takes the next free name instead of failing.
            assert_eq!(o.code, Some(0), "{o:?}");
            assert!(
                d.path().join("existing.1.out").exists() || o.stdout.contains("existing.1"),
                "{o:?}"
            );
        } else {
            refused(&o, &[&target.display().to_string()]);
            assert!(
                o.stderr.contains("exists") || o.stderr.contains("not empty"),
                "{name}: {o:?}"
            );
        }
        assert_eq!(std::fs::read(&ex_file).expect("read"), b"keep", "{name}");
        assert_eq!(std::fs::read(&old).expect("read"), b"keep", "{name}");
        // 3. A place that cannot be written: refused at once, naming where.
        let o = with(&nowhere, false);
        refused(&o, &["log.csv"]);
        assert!(
            o.secs < 30.0,
            "{name}: the work ran before the place was tried ({} s)",
            o.secs
        );
        assert_eq!(snapshot(&inp), before_in, "{name}: an input changed");
    }
}

/// Statistics on thin or repeated evidence: a log too short for the block test, the same log
/// twice under two names, and a log sampled faster than the PLC can log are each refused with
/// "not enough data" or the reason, never an empty verdict or a table of NaN.
#[test]
fn thin_or_repeated_evidence_is_said_instead_of_a_confident_answer() {
    let d = tmp();
    // 8 s of a real log.
    let text = std::fs::read_to_string(shared_log()).expect("log");
    let mut short = String::new();
    for l in text.lines() {
        let t: Option<f64> = l.split(',').next().and_then(|c| c.parse().ok());
        if t.is_none_or(|t| t < 8.0) {
            short.push_str(l);
            short.push('\n');
        }
    }
    let s8 = d.path().join("short8.csv");
    std::fs::write(&s8, &short).expect("write");
    refused(
        &run(&[&"diagnose", &s8, &"--effects", &"coulomb_friction"], d.path()),
        &["not enough data", "block"],
    );
    // The same log twice, by content.
    let copy = d.path().join("copy.csv");
    std::fs::copy(shared_log(), &copy).expect("copy");
    let sl = shared_log();
    for cmd in ["compare", "fit", "diagnose"] {
        let out = d.path().join(format!("{cmd}.toml"));
        let mut a: Vec<&dyn AsRefOs> = vec![&cmd, &sl, &copy, &"--model"];
        let m = thesis_model();
        a.push(&m);
        if cmd == "fit" {
            a.push(&"--out");
            a.push(&out);
        }
        refused(&run(&a, d.path()), &["same samples", "copy.csv"]);
    }
    // Sampled every 1 µs.
    let fast = d.path().join("fast.csv");
    let mut text = header();
    for k in 0..5000 {
        let t = 0.01 + k as f64 * 1e-6;
        let r = row(t);
        text.push_str(&format!("{t:.7}{}\n", &r[r.find(',').expect("row")..]));
    }
    std::fs::write(&fast, text).expect("write");
    for cmd in ["compare", "tune-ff"] {
        let mut a: Vec<&dyn AsRefOs> = vec![&cmd, &fast];
        let m = thesis_model();
        if cmd == "compare" {
            a.push(&"--model");
            a.push(&m);
        }
        refused(&run(&a, d.path()), &["fast.csv", "faster than the PLC"]);
    }
    // Few samples for the parameters asked.
    let few = d.path().join("few.csv");
    std::fs::write(&few, log_text(40, 0.015)).expect("write");
    refused(
        &run(
            &[
                &"fit",
                &few,
                &"--model",
                &thesis_model(),
                &"--out",
                &d.path().join("f.toml"),
            ],
            d.path(),
        ),
        &["not enough data"],
    );
    assert!(!d.path().join("f.toml").exists());
}

/// A live bridge whose peer never sends says so within seconds on stderr, and exits non-zero
/// at its duration with the counters; its port 0 is reported as the port it got.
#[test]
fn a_bridge_that_never_gets_a_frame_says_so_and_fails() {
    let d = tmp();
    let cfg = d.path().join("udp.toml");
    std::fs::write(
        &cfg,
        "source = \"udp\"\nduration_s = 3.0\n[udp]\nbind = \"127.0.0.1:0\"\npeer = \"127.0.0.1\"\n",
    )
    .expect("cfg");
    let o = run(&[&"bridge", &"--config", &cfg], d.path());
    refused(&o, &["no frame from udp 127.0.0.1:", "reconnects"]);
    assert!(o.stderr.contains("no frame for"), "no notice while waiting: {o:?}");
    assert!(!o.stdout.contains("127.0.0.1:0 "), "port 0 not resolved: {o:?}");
    assert!(o.stdout.contains("mirroring udp 127.0.0.1:"), "{o:?}");
}
