//! The HMI's live mode against the project's rig simulator on loopback, driven by its labels
//! with egui_kittest and the app's clock mocked: the frames the rig-sim sends arrive, the 3D
//! view and the trends follow them, the model runs beside them and its residuals are the
//! stream replay's; a lost peer shows as "disconnected, reconnecting" and the mirror resumes
//! when the sender comes back; the GUI's recording holds what was received; and a write to the rig
//! needs `--arm`, the confirmation, and no alarm.

#![cfg(feature = "gui")]

use crowntwin::app::{AppConfig, CrownApp};
use crowntwin::bridge::config::{RigSimConfig, RigSimUdpConfig};
use crowntwin::bridge::record::read_recording;
use crowntwin::bridge::run::RigSim;
use crowntwin::bridge::udp::UdpSenderConfig;
use crowntwin::bridge::{Frame, FrameSource, StopFlag, VecSource};
use crowntwin::clock::ManualClock;
use crowntwin::identify::replay::REPLAY_STEP_S;
use crowntwin::identify::stream::StreamReplay;
use crowntwin::runtime::mirror::LinkState;
use crowntwin::runtime::plant_source::PlantSource;
use crowntwin::runtime::source::SourceKind;
use crowntwin::runtime::thread::Snapshot;
use crowntwin::runtime::trends::AlarmKind;
use crowntwin::scene::Scene;
use egui_kittest::Harness;
use egui_kittest::kittest::{NodeT, Queryable};
use std::sync::Arc;
use std::time::{Duration, Instant};

const LONG: Duration = Duration::from_secs(120);

/// Wave 2 at 6 bar, follow: the rig the simulator serves and the twin's scene.
const SCENE: &str = "[scene]\nname = \"live\"\nduration_s = 30.0\n[rig]\nair_pressure_bar = 6.0\n[wave]\nkind = \"wave2\"\nramp_s = 2.0\n[control]\nmode = \"follow\"\n";

fn scene() -> Scene {
    Scene::parse(SCENE, "live", None).unwrap_or_else(|e| panic!("{e}"))
}

fn app(clock: ManualClock, armed: bool) -> CrownApp {
    let mut cfg = AppConfig::new(None);
    cfg.clock = clock.shared();
    cfg.max_lag = None;
    cfg.log_dirs = vec![];
    cfg.armed = armed;
    CrownApp::new(&scene(), cfg).unwrap_or_else(|e| panic!("{e}"))
}

fn harness<'a>(app: CrownApp) -> Harness<'a, CrownApp> {
    Harness::builder()
        .with_size([1280.0, 900.0])
        .build_ui_state(|ui, app: &mut CrownApp| app.ui(ui), app)
}

/// Frames until the simulation's snapshot satisfies `done`.
fn wait(h: &mut Harness<'_, CrownApp>, what: &str, done: impl Fn(&Snapshot) -> bool) -> Arc<Snapshot> {
    let deadline = Instant::now() + LONG;
    loop {
        h.run_steps(1);
        let s = h.state_mut().sim.sync(LONG).unwrap_or_else(|e| panic!("{e}"));
        if done(&s) {
            h.run_steps(2);
            return s;
        }
        assert!(
            Instant::now() < deadline,
            "timed out waiting for {what}: {:?}",
            s.mirror
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}

fn free_udp_port() -> u16 {
    std::net::UdpSocket::bind("127.0.0.1:0")
        .and_then(|s| s.local_addr())
        .map(|a| a.port())
        .unwrap_or_else(|e| panic!("{e}"))
}

/// A rig simulator serving `source` over UDP to `port`, paced at 2× real time.
fn udp_rig_sim(port: u16, source: Box<dyn FrameSource>) -> RigSim {
    let mut c = RigSimConfig::default();
    c.replay.speed = 2.0;
    c.opcua.enabled = false;
    c.udp = RigSimUdpConfig {
        enabled: true,
        sender: UdpSenderConfig {
            target: format!("127.0.0.1:{port}"),
            ..UdpSenderConfig::default()
        },
    };
    RigSim::start(c, source, StopFlag::new()).unwrap_or_else(|e| panic!("{e}"))
}

fn plant_frames(n: usize) -> Vec<Frame> {
    let mut p = PlantSource::new(&scene()).unwrap_or_else(|e| panic!("{e}"));
    (0..n)
        .map(|_| p.next().ok().flatten().unwrap_or_else(|| panic!("plant ended")))
        .collect()
}

/// Connect through the HMI: pick the rig, give the bridge config, click Connect, and wait
/// until the bridge source is open (its socket bound).
fn connect(h: &mut Harness<'_, CrownApp>, config: &std::path::Path) {
    h.run_steps(1);
    h.get_by_label("rig (bridge)").click();
    h.run_steps(1);
    h.get_by_label("Bridge config")
        .set_text_value_accesskit(&config.display().to_string());
    h.run_steps(1);
    h.get_by_label("Connect").click();
    wait(h, "the source to open", |s| {
        s.mirror.as_ref().is_some_and(|m| !m.source.is_empty())
    });
}

fn udp_bridge_config(dir: &std::path::Path, port: u16) -> std::path::PathBuf {
    let p = dir.join("bridge.toml");
    std::fs::write(
        &p,
        format!("source = \"udp\"\n[udp]\nbind = \"127.0.0.1:{port}\"\npeer_timeout_ms = 500\n"),
    )
    .unwrap_or_else(|e| panic!("{e}"));
    p
}

#[test]
fn live_mode_mirrors_the_rig_sim_and_runs_the_model_beside_it() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let port = free_udp_port();
    let clock = ManualClock::new();
    let mut h = harness(app(clock.clone(), false));
    connect(&mut h, &udp_bridge_config(dir.path(), port));

    // 3 s of the plant (1500 PLC scans) served over UDP.
    let n = 1500;
    let sent = plant_frames(n);
    let sim = udp_rig_sim(port, Box::new(VecSource::new(sent.clone())));
    let s = wait(&mut h, "every frame", |s| {
        s.mirror.as_ref().is_some_and(|m| m.frames == n as u64)
    });
    assert_eq!(sim.join().map(|x| x.udp_sent).ok(), Some(n as u64));
    let m = s.mirror.clone().unwrap_or_else(|| panic!("no mirror"));
    assert_eq!(s.source, SourceKind::Mirror);
    assert_eq!(m.link, LinkState::Connected);
    assert_eq!((m.stats.missing, m.stats.duplicates, m.stats.malformed), (0, 0, 0));
    assert_eq!(m.stats.received, n as u64);
    assert_eq!(m.last_frame, Some(sent[n - 1]), "the latest frame is the last one sent");

    // The 3D view and the readouts show the latest frame.
    let last = &sent[n - 1];
    let get = |f: &Frame, c: &str| f.get(c).unwrap_or(f64::NAN);
    assert_eq!(s.view.stroke_m, get(last, "gt001_stroke_m"));
    assert_eq!(s.view.heave_m, get(last, "heave_cmd_m"));
    assert_eq!(s.view.hook_n, get(last, "wt002_hook_N"));
    assert_eq!(s.view.rack_n, get(last, "wt001_rack_N"));
    assert_eq!(s.sample.v, last.values);
    assert_eq!(s.t_s, last.t_s);

    // The trends are the frames (every 10 ms), with the model beside them.
    assert!(s.trends.len() > 200, "{} trend points", s.trends.len());
    for p in s.trends.iter() {
        let f = sent
            .iter()
            .find(|f| f.t_s == p.t_s)
            .unwrap_or_else(|| panic!("trend point at {} s was never sent", p.t_s));
        assert_eq!(p.hook_n, get(f, "wt002_hook_N"));
        assert_eq!(p.stroke_m, get(f, "gt001_stroke_m"));
        assert_eq!(p.p_fluid_bar, get(f, "pt002_fluid_bar"));
        assert!(
            p.model.iter().all(|x| x.is_finite()),
            "model at {} s: {:?}",
            p.t_s,
            p.model
        );
    }

    // The residuals are the stream replay's of the same frames through the same model.
    let mut reference = StreamReplay::with_drive(scene().model, REPLAY_STEP_S);
    let mut pts = Vec::new();
    for f in &sent {
        reference.push(f.t_s, &f.values, &mut pts);
    }
    assert!(m.model_started && !m.model_diverged);
    for k in 0..5 {
        let r: Vec<f64> = pts.iter().map(|p| p.residual(k)).collect();
        let rms = (r.iter().map(|x| x * x).sum::<f64>() / r.len() as f64).sqrt();
        assert_eq!(m.residuals[k].n, r.len() as u64);
        assert!((m.residuals[k].rms - rms).abs() <= 1e-12 * rms.max(1.0), "channel {k}");
    }
    // The model is the twin of this very plant: its hookload follows the measurement to within
    // a few of the load cell's noise (4.5 N RMS) once the start-up transient has passed.
    assert!(
        m.residuals[0].rms < 100.0,
        "hookload residual {} N RMS",
        m.residuals[0].rms
    );
    assert!(h.query_by_label_contains("Link: connected").is_some());
    assert!(h.query_by_label_contains("LIVE RIG").is_some());

    // The rig goes quiet: after a second of the app's clock the link shows it.
    clock.advance(Duration::from_secs(2));
    let s = wait(&mut h, "the link to drop", |s| {
        s.mirror.as_ref().is_some_and(|m| m.link == LinkState::Reconnecting)
    });
    assert!(
        h.query_all_by_label_contains("disconnected, reconnecting")
            .next()
            .is_some()
    );
    let before = s.mirror.as_ref().map_or(0, |m| m.stats.reconnects);

    // Record from the GUI, and the rig comes back (a restarted sender, its clock from zero).
    let rec = dir.path().join("live.mcap");
    h.get_by_label("Recording file")
        .set_text_value_accesskit(&rec.display().to_string());
    h.run_steps(1);
    h.get_by_label("Record").click();
    wait(&mut h, "the recording", |s| {
        s.mirror.as_ref().is_some_and(|m| m.recording.is_some())
    });
    let again = plant_frames(500);
    let sim = udp_rig_sim(port, Box::new(VecSource::new(again.clone())));
    let s = wait(&mut h, "the second run", |s| {
        s.mirror.as_ref().is_some_and(|m| m.frames == (n + 500) as u64)
    });
    assert_eq!(sim.join().map(|x| x.udp_sent).ok(), Some(500));
    let m = s.mirror.clone().unwrap_or_else(|| panic!("no mirror"));
    assert_eq!(m.link, LinkState::Connected);
    assert!(m.stats.reconnects > before, "a restarted sender is a reconnect");
    assert_eq!(m.model_restarts, 1, "rig time went back: the model starts again");
    assert_eq!(m.last_frame, Some(again[499]));
    h.get_by_label("Stop recording").click();
    wait(&mut h, "the recording to finish", |s| {
        s.mirror.as_ref().is_some_and(|m| m.recording.is_none())
    });
    let got = read_recording(&rec).unwrap_or_else(|e| panic!("{e}"));
    assert!(got.complete, "{:?}", got.error);
    assert_eq!(got.frames, again, "the recording holds what the rig sent, nothing else");

    // Disconnect: the rig's trends stay on screen, labelled, and the screen says what happens
    // next; clearing them shows the twin's.
    h.get_by_label("Disconnect").click_accesskit();
    wait(&mut h, "the live twin back", |s| s.mirror.is_none());
    let kept = h
        .state()
        .rig
        .kept
        .clone()
        .unwrap_or_else(|| panic!("the rig's trends were dropped"));
    assert_eq!(kept.mirror.as_ref().and_then(|m| m.last_frame), Some(again[499]));
    assert!(
        !kept.trends.since(f64::NEG_INFINITY).is_empty(),
        "the kept trends hold the rig's samples"
    );
    assert!(
        h.query_by_label_contains("Disconnected from the rig at rig t")
            .is_some()
    );
    assert!(
        h.query_by_label_contains("the rig's trends, kept when it was disconnected")
            .is_some()
    );
    h.get_by_label("Clear the rig's trends").click_accesskit();
    h.run_steps(2);
    assert!(h.state().rig.kept.is_none());
}

fn frames_at(stroke_m: f64, alarms: u32, n: usize) -> Vec<Frame> {
    let base = plant_frames(1)[0];
    (0..n)
        .map(|k| {
            let mut f = base;
            f.t_s = 0.002 * (k + 1) as f64;
            f.values[3] = stroke_m;
            f.alarms = alarms;
            f
        })
        .collect()
}

#[test]
fn writes_are_refused_unless_armed_and_under_an_alarm() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let port = free_udp_port();
    let cfg = udp_bridge_config(dir.path(), port);

    // Not armed: refused at once, no dialog.
    let clock = ManualClock::new();
    let mut h = harness(app(clock.clone(), false));
    connect(&mut h, &cfg);
    let sim = udp_rig_sim(port, Box::new(VecSource::new(frames_at(0.5, 0, 50))));
    wait(&mut h, "frames", |s| s.mirror.as_ref().is_some_and(|m| m.frames == 50));
    drop(sim);
    // Read-only: the write buttons are disabled (their tooltip names --arm), and the guard
    // refuses a request all the same.
    for label in ["Write setpoint", "Write mode"] {
        assert!(
            h.get_by_label(label).accesskit_node().is_disabled(),
            "{label} looks active in read-only mode"
        );
    }
    h.get_by_label("Write setpoint").click_accesskit();
    h.run_steps(2);
    assert!(
        h.query_by_label("Confirm write").is_none(),
        "no confirmation without --arm"
    );
    h.state_mut()
        .request_write(crowntwin::runtime::mirror::RigWrite::Setpoint(0.1));
    assert!(h.state().rig.note.as_deref().is_some_and(|n| n.contains("--arm")));
    drop(h);

    // Armed, but the twin shows an alarm: the stroke 20 mm from its end.
    let mut h = harness(app(clock.clone(), true));
    connect(&mut h, &cfg);
    let sim = udp_rig_sim(port, Box::new(VecSource::new(frames_at(0.02, 0, 50))));
    let s = wait(&mut h, "frames", |s| s.mirror.as_ref().is_some_and(|m| m.frames == 50));
    drop(sim);
    assert!(s.alarms.is_active(AlarmKind::StrokeEnd));
    h.get_by_label("Write setpoint").click_accesskit();
    h.run_steps(2);
    assert!(h.query_by_label("Confirm write").is_none());
    assert!(
        h.state().rig.note.as_deref().is_some_and(|n| n.contains("twin alarm")),
        "{:?}",
        h.state().rig.note
    );

    // The stroke back in its band, but the rig's PLC reports an alarm.
    let sim = udp_rig_sim(port, Box::new(VecSource::new(frames_at(0.5, 0x4, 50))));
    wait(&mut h, "frames", |s| s.mirror.as_ref().is_some_and(|m| m.frames == 100));
    drop(sim);
    h.get_by_label("Write mode").click_accesskit();
    h.run_steps(2);
    assert!(h.query_by_label("Confirm write").is_none());
    assert!(
        h.state().rig.note.as_deref().is_some_and(|n| n.contains("rig alarm")),
        "{:?}",
        h.state().rig.note
    );
}

#[cfg(feature = "bridge")]
#[test]
fn an_armed_write_needs_the_confirmation_and_reaches_the_rig() {
    use crowntwin::bridge::config::OpcUaServerConfig;
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let mut c = RigSimConfig::default();
    c.udp.enabled = false;
    c.opcua = OpcUaServerConfig {
        bind: "127.0.0.1:0".into(),
        pki_dir: dir.path().join("pki-server"),
        // Writes need a write user over a signed channel (anonymous is read-only).
        users: vec![crowntwin::bridge::config::OpcUaUser {
            user: "operator".into(),
            password: "s3cret".into(),
            role: crowntwin::bridge::config::UserRole::Write,
            ..Default::default()
        }],
        ..OpcUaServerConfig::default()
    };
    let sim = RigSim::start(c, Box::new(VecSource::new(frames_at(0.5, 0, 200))), StopFlag::new())
        .unwrap_or_else(|e| panic!("{e}"));
    let endpoint = sim.opcua_endpoint().unwrap_or_else(|| panic!("no endpoint"));
    let tagmap = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/bridge/tagmap.toml");
    let cfg = dir.path().join("opcua.toml");
    std::fs::write(
        &cfg,
        format!(
            "source = \"opcua\"\n[opcua]\nendpoint = \"{endpoint}\"\ntagmap = \"{}\"\nuser = \"operator\"\npassword = \"s3cret\"\npki_dir = \"{}\"\ntrust_server_certs = true\npublish_interval_ms = 20\n",
            tagmap.display(),
            dir.path().join("pki-client").display()
        ),
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let server = sim.opcua_server().unwrap_or_else(|| panic!("no server"));

    let clock = ManualClock::new();
    let mut h = harness(app(clock, true));
    connect(&mut h, &cfg);
    // The served frames sit mid-stroke with no alarm.
    wait(&mut h, "the served frames", |s| {
        s.mirror
            .as_ref()
            .and_then(|m| m.last_frame)
            .is_some_and(|f| f.values[3] == 0.5 && f.t_s > 0.0)
            && !s.alarms.is_active(AlarmKind::StrokeEnd)
    });

    // Armed: the dialog asks; cancelled, nothing is written.
    h.get_by_label("Torque setpoint").set_value_accesskit(0.125);
    h.run_steps(1);
    h.get_by_label("Write setpoint").click_accesskit();
    h.run_steps(2);
    assert!(h.query_by_label("Confirm write").is_some(), "the confirmation dialog");
    h.get_by_label("Cancel").click();
    h.run_steps(2);
    assert!(h.query_by_label("Confirm write").is_none());
    assert!(
        server.writes().setpoints.is_empty(),
        "a cancelled write reached the rig"
    );

    // Confirmed: the rig receives it.
    h.get_by_label("Write setpoint").click_accesskit();
    h.run_steps(2);
    h.get_by_label("Confirm write").click();
    let deadline = Instant::now() + LONG;
    while server.writes().setpoints.is_empty() {
        assert!(
            Instant::now() < deadline,
            "the write never arrived: {:?}",
            h.state().rig.note
        );
        h.run_steps(1);
        std::thread::sleep(Duration::from_millis(10));
    }
    assert_eq!(server.writes().setpoints, vec![0.125]);
    let s = wait(&mut h, "the outcome", |s| {
        s.mirror
            .as_ref()
            .and_then(|m| m.write_note.as_deref())
            .is_some_and(|n| n.starts_with("wrote"))
    });
    assert!(s.mirror.is_some());
}

#[test]
fn a_peer_that_never_sends_is_said_on_screen_within_seconds() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let cfg = udp_bridge_config(dir.path(), free_udp_port());
    let mut h = harness(app(ManualClock::new(), false));
    connect(&mut h, &cfg);
    // Nobody sends: within a few seconds of real time the link says so, as `crowntwin bridge`
    // does on stderr, instead of "connecting" for ever.
    let s = wait(&mut h, "the quiet notice", |s| {
        s.mirror.as_ref().is_some_and(|m| m.quiet.is_some())
    });
    let m = s.mirror.as_ref().unwrap_or_else(|| panic!("no mirror"));
    assert_eq!(m.link, LinkState::Connecting);
    let text = m.link_text();
    assert!(
        text.contains("no frame for") && text.contains("none received yet"),
        "{text}"
    );
    h.run_steps(2);
    assert!(
        h.query_all_by_label_contains("none received yet").next().is_some(),
        "the notice is not on screen"
    );
}
