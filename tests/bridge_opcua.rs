//! OPC UA path against the project's rig simulator on loopback: recorded = sent, the strongest
//! security policy, user/password, the server killed and restarted, and the arming guard.
#![cfg(feature = "bridge")]

mod bridge_common;

use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use bridge_common::*;
use crowntwin::bridge::config::{OpcUaClientConfig, OpcUaServerConfig, OpcUaUser, RigSimConfig, UserRole};
use crowntwin::bridge::opcua::OpcUaSource;
use crowntwin::bridge::run::{ArmGuard, RigSim};
use crowntwin::bridge::tagmap::{NodeRef, TagMap};
use crowntwin::bridge::{Frame, FrameSource, StopFlag, VecSource};

fn sim_cfg(dir: &std::path::Path, bind: &str, speed: f64) -> RigSimConfig {
    let mut c = RigSimConfig::default();
    c.udp.enabled = false;
    c.replay.speed = speed;
    c.opcua = OpcUaServerConfig {
        bind: bind.into(),
        pki_dir: dir.join("pki-server"),
        ..OpcUaServerConfig::default()
    };
    c
}

fn client_cfg(dir: &std::path::Path, endpoint: String) -> OpcUaClientConfig {
    OpcUaClientConfig {
        endpoint,
        pki_dir: dir.join("pki-client"),
        trust_server_certs: true,
        publish_interval_ms: 20,
        queue_size: 64,
        retry_initial_ms: 100,
        retry_max_ms: 1000,
        ..OpcUaClientConfig::default()
    }
}

/// Wait for the subscription's initial values (the simulator's zeros), then return.
fn wait_subscribed(c: &mut OpcUaSource) {
    let t0 = Instant::now();
    while c.stats().delivered == 0 {
        assert!(
            t0.elapsed() < Duration::from_secs(15),
            "no initial notification: {:?}",
            c.last_error()
        );
        let _ = c.next_timed_for(Duration::from_millis(100)).expect("next");
    }
    // Let any further initial notifications pass.
    while c.next_timed_for(Duration::from_millis(300)).expect("next").is_some() {}
}

fn collect(c: &mut OpcUaSource, n: usize, timeout: Duration) -> Vec<Frame> {
    let t0 = Instant::now();
    let mut v = Vec::new();
    while v.len() < n && t0.elapsed() < timeout {
        if let Some(f) = c.next_timed_for(Duration::from_millis(100)).expect("next") {
            v.push(f.frame);
        }
    }
    v
}

fn roundtrip(atomic: bool) {
    let t00 = Instant::now();
    let dir = tmp();
    let sent = rig_frames(200);
    let (gated, gate) = Gated::new(sent.clone());
    let sim = RigSim::start(
        sim_cfg(dir.path(), "127.0.0.1:0", 4.0),
        Box::new(gated),
        StopFlag::new(),
    )
    .expect("sim");
    let server = sim.opcua_server().expect("server");
    let mut map = server.tag_map().clone();
    if atomic {
        map.frame = Some(NodeRef::String(server.namespace(), "Rig.frame".into()));
    }
    let stop = StopFlag::new();
    let endpoint = sim.opcua_endpoint().expect("endpoint");
    let mut c = OpcUaSource::connect(client_cfg(dir.path(), endpoint), map, stop.clone()).expect("client");
    wait_subscribed(&mut c);
    eprintln!("subscribed {:?}", t00.elapsed());
    // The strongest offered: Aes256Sha256RsaPss, SignAndEncrypt.
    let sec = c.security().expect("security");
    assert!(
        sec.contains("Aes256_Sha256_RsaPss") && sec.ends_with("SignAndEncrypt"),
        "{sec}"
    );
    gate.store(true, Ordering::SeqCst);
    let got = collect(&mut c, sent.len(), Duration::from_secs(15));
    eprintln!("collected {:?}", t00.elapsed());
    assert_eq!(got.len(), sent.len(), "stats {:?}", c.stats());
    for (i, (g, s)) in got.iter().zip(&sent).enumerate() {
        let ok = if atomic { same(g, s) } else { same_num(g, s) };
        assert!(ok, "frame {i}: got {g:?}, sent {s:?}");
    }
    stop.stop();
    sim.join().expect("sim");
    eprintln!("joined {:?}", t00.elapsed());
    drop(c);
    eprintln!("dropped {:?}", t00.elapsed());
}

#[test]
fn per_tag_frames_recorded_equal_sent() {
    roundtrip(false);
}

#[test]
fn frame_array_recorded_equal_sent() {
    roundtrip(true);
}

#[test]
fn user_password_identity_and_wrong_password() {
    let dir = tmp();
    let mut cfg = sim_cfg(dir.path(), "127.0.0.1:0", 1.0);
    cfg.opcua.anonymous = false;
    cfg.opcua.users = vec![OpcUaUser {
        user: "operator".into(),
        password: "s3cret".into(),
        ..OpcUaUser::default()
    }];
    // Nothing to serve: the server stays up until the simulator is dropped.
    let sim = RigSim::start(cfg, Box::new(VecSource::default()), StopFlag::new()).expect("sim");
    let endpoint = sim.opcua_endpoint().expect("endpoint");
    let map = sim.opcua_server().expect("server").tag_map().clone();

    let mut good = client_cfg(dir.path(), endpoint.clone());
    good.user = Some("operator".into());
    good.password = Some("s3cret".into());
    let stop = StopFlag::new();
    let mut c = OpcUaSource::connect(good, map.clone(), stop.clone()).expect("client");
    wait_subscribed(&mut c);
    stop.stop();

    // Anonymous is not offered: no endpoint matches, the client says so.
    let stop = StopFlag::new();
    let c2 = OpcUaSource::connect(client_cfg(dir.path(), endpoint.clone()), map.clone(), stop.clone()).expect("client");
    std::thread::sleep(Duration::from_millis(1500));
    assert_eq!(c2.stats().delivered, 0);
    assert!(
        c2.last_error().is_some_and(|e| e.contains("no endpoint")),
        "{:?}",
        c2.last_error()
    );
    stop.stop();

    // Wrong password: never connected, no frames.
    let mut bad = client_cfg(dir.path(), endpoint);
    bad.user = Some("operator".into());
    bad.password = Some("guess".into());
    let stop = StopFlag::new();
    let c3 = OpcUaSource::connect(bad, map, stop.clone()).expect("client");
    std::thread::sleep(Duration::from_millis(2000));
    assert_eq!(c3.stats().delivered, 0);
    assert!(!c3.connected());
    stop.stop();
    drop(sim);
}

#[test]
fn server_killed_and_restarted_client_reconnects_and_resumes() {
    let dir = tmp();
    // Reserve a port, then serve on it twice.
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("port")
        .port();
    let bind = format!("127.0.0.1:{port}");
    let frames = rig_frames(120);
    let (a, b) = frames.split_at(60);
    let (gated, gate) = Gated::new(a.to_vec());
    let sim1 = RigSim::start(sim_cfg(dir.path(), &bind, 4.0), Box::new(gated), StopFlag::new()).expect("sim1");
    let map = sim1.opcua_server().expect("server").tag_map().clone();
    let stop = StopFlag::new();
    let mut c = OpcUaSource::connect(
        client_cfg(dir.path(), sim1.opcua_endpoint().expect("endpoint")),
        map,
        stop.clone(),
    )
    .expect("client");
    wait_subscribed(&mut c);
    gate.store(true, Ordering::SeqCst);
    let first = collect(&mut c, 60, Duration::from_secs(10));
    assert_eq!(first.len(), 60);
    sim1.join().expect("sim1 ends after its frames");
    // The server is gone now. Start it again on the same port with the rest of the log.
    std::thread::sleep(Duration::from_millis(500));
    let (gated, gate) = Gated::new(b.to_vec());
    let sim2 = RigSim::start(sim_cfg(dir.path(), &bind, 4.0), Box::new(gated), StopFlag::new()).expect("sim2");
    // Wait for the client to be back (its first notification is the new server's zeros).
    let t0 = Instant::now();
    let before = c.stats().delivered;
    while c.stats().delivered == before {
        assert!(
            t0.elapsed() < Duration::from_secs(15),
            "no reconnect: {:?} {:?} connected {}",
            c.last_error(),
            c.stats(),
            c.connected()
        );
        let _ = c.next_timed_for(Duration::from_millis(100)).expect("next");
    }
    while c.next_timed_for(Duration::from_millis(300)).expect("next").is_some() {}
    gate.store(true, Ordering::SeqCst);
    let second = collect(&mut c, 60, Duration::from_secs(10));
    assert_eq!(second.len(), 60, "stats {:?}", c.stats());
    for (g, s) in first.iter().chain(&second).zip(&frames) {
        assert!(same_num(g, s), "got {g:?}, sent {s:?}");
    }
    assert!(c.stats().reconnects >= 1, "{:?}", c.stats());
    stop.stop();
    sim2.join().expect("sim2");
}

/// The simulator with an anonymous (read-only) identity, a write user and a read user.
fn sim_with_users(dir: &std::path::Path) -> RigSimConfig {
    let mut cfg = sim_cfg(dir, "127.0.0.1:0", 1.0);
    cfg.opcua.users = vec![
        OpcUaUser {
            user: "operator".into(),
            password: "s3cret".into(),
            role: UserRole::Write,
            ..OpcUaUser::default()
        },
        OpcUaUser {
            user: "viewer".into(),
            password: "look".into(),
            ..OpcUaUser::default()
        },
    ];
    cfg
}

fn as_user(mut c: OpcUaClientConfig, user: &str, password: &str) -> OpcUaClientConfig {
    c.user = Some(user.into());
    c.password = Some(password.into());
    c
}

#[test]
fn only_an_authenticated_write_user_writes_and_only_in_range() {
    use opcua_variant::double;
    let dir = tmp();
    let sim = RigSim::start(
        sim_with_users(dir.path()),
        Box::new(VecSource::default()),
        StopFlag::new(),
    )
    .expect("sim");
    let server = sim.opcua_server().expect("server");
    let endpoint = sim.opcua_endpoint().expect("endpoint");
    let map = server.tag_map().clone();
    let node = map.setpoint.clone().expect("setpoint node");
    let stop = StopFlag::new();
    // Anonymous: reads, cannot write.
    let mut anon =
        OpcUaSource::connect(client_cfg(dir.path(), endpoint.clone()), map.clone(), stop.clone()).expect("anon");
    wait_subscribed(&mut anon);
    let e = anon
        .write_raw(&[(node.clone(), double(0.1))])
        .expect_err("anonymous write accepted");
    eprintln!("anonymous: {e}");
    // A read user: cannot write either.
    let mut viewer = OpcUaSource::connect(
        as_user(client_cfg(dir.path(), endpoint.clone()), "viewer", "look"),
        map.clone(),
        stop.clone(),
    )
    .expect("viewer");
    wait_subscribed(&mut viewer);
    assert!(
        viewer.write_raw(&[(node.clone(), double(0.1))]).is_err(),
        "read user wrote"
    );
    // A wrong password never gets a session.
    let bad = OpcUaSource::connect(
        as_user(client_cfg(dir.path(), endpoint.clone()), "operator", "guess"),
        map.clone(),
        stop.clone(),
    )
    .expect("bad");
    std::thread::sleep(Duration::from_millis(1500));
    assert!(!bad.connected());
    assert!(bad.write_raw(&[(node.clone(), double(0.1))]).is_err());
    // The write user, over a signed channel: in range goes through, the rest is refused.
    let mut op = OpcUaSource::connect(
        as_user(client_cfg(dir.path(), endpoint), "operator", "s3cret"),
        map,
        stop.clone(),
    )
    .expect("operator");
    wait_subscribed(&mut op);
    assert!(
        op.security().is_some_and(|s| !s.ends_with("None")),
        "{:?}",
        op.security()
    );
    for v in [1e9, f64::NAN, f64::INFINITY, -0.81] {
        assert!(op.write_raw(&[(node.clone(), double(v))]).is_err(), "{v} accepted");
    }
    // The write user on the wrong nodes or with the wrong
    // types — the read-only alarm word, the frame array, a string or an array as the setpoint,
    // a mode outside 0–3 — is refused, and nothing reaches the rig.
    use crowntwin::bridge::opcua::Variant;
    let served = server.tag_map().clone();
    let alarms = served.alarms.clone().expect("alarms node");
    let mode = served.mode_write.clone().expect("mode node");
    let ns = match &alarms {
        NodeRef::String(ns, _) => *ns,
        other => panic!("{other}"),
    };
    let frame = NodeRef::String(ns, "Rig.frame".into());
    for (n, v) in [
        (alarms, Variant::UInt32(0)),
        (frame, Variant::from(vec![0.0f64; 14])),
        (node.clone(), Variant::from("0.1")),
        (node.clone(), Variant::from(vec![0.1f64, 0.2])),
        (mode.clone(), Variant::Byte(7)),
        (mode, Variant::Double(f64::NAN)),
    ] {
        let what = format!("{n} = {v:?}");
        assert!(op.write_raw(&[(n, v)]).is_err(), "{what} accepted");
    }
    assert!(server.writes().setpoints.is_empty() && server.writes().modes.is_empty());
    op.write_raw(&[(node.clone(), double(0.2))])
        .expect("in-range write by the write user");
    assert_eq!(server.writes().setpoints, vec![0.2]);
    stop.stop();
    drop(sim);
}

/// A Double variant for a raw write.
mod opcua_variant {
    /// The OPC UA Double.
    pub fn double(x: f64) -> crowntwin::bridge::opcua::Variant {
        crowntwin::bridge::opcua::Variant::Double(x)
    }
}

#[test]
fn arming_guard_blocks_writes_unless_armed_confirmed_and_alarm_free() {
    let dir = tmp();
    let sim = RigSim::start(
        sim_with_users(dir.path()),
        Box::new(VecSource::default()),
        StopFlag::new(),
    )
    .expect("sim");
    let server = sim.opcua_server().expect("server");
    let stop = StopFlag::new();
    let mut c = OpcUaSource::connect(
        as_user(
            client_cfg(dir.path(), sim.opcua_endpoint().expect("endpoint")),
            "operator",
            "s3cret",
        ),
        server.tag_map().clone(),
        stop.clone(),
    )
    .expect("client");
    wait_subscribed(&mut c);

    // Read-only by default.
    let mut g = ArmGuard::new(false);
    g.confirm();
    assert!(g.write_setpoint(&mut c, 0.1).is_err());
    // Armed, but not confirmed.
    let mut g = ArmGuard::new(true);
    assert!(g.write_setpoint(&mut c, 0.1).is_err());
    g.confirm();
    // Armed and confirmed, but the rig shows an alarm.
    let alarm = Frame {
        alarms: 0x4,
        ..Frame::default()
    };
    g.observe(&alarm);
    assert!(g.write_setpoint(&mut c, 0.1).is_err());
    assert!(g.write_mode(&mut c, crowntwin::bridge::Mode::Ffb).is_err());
    // Or the twin does.
    g.observe(&Frame::default());
    g.set_twin_alarm(true);
    assert!(g.write_setpoint(&mut c, 0.1).is_err());
    g.set_twin_alarm(false);
    // Out of the drive's range: 1.6 kN at the rack = 0.8 Nm.
    assert!(g.write_setpoint(&mut c, 0.9).is_err());
    assert!(g.write_setpoint(&mut c, f64::NAN).is_err());
    assert_eq!(
        server.writes().setpoints,
        Vec::<f64>::new(),
        "a refused write reached the rig"
    );
    assert_eq!(g.refused(), 6);
    // Now it goes through.
    g.write_setpoint(&mut c, 0.25).expect("armed write");
    g.write_mode(&mut c, crowntwin::bridge::Mode::Fb).expect("armed mode");
    let w = server.writes();
    assert_eq!(w.setpoints, vec![0.25]);
    assert_eq!(w.modes, vec![1]);
    stop.stop();
    drop(sim);
}

/// The decision is made where the write leaves: a write the operator confirmed
/// while armed, still queued when the operator disarms (or an alarm arrives, or the
/// confirmation ages), is refused when it is sent, reported and counted; nothing reaches the
/// rig's server.
#[test]
fn a_write_queued_while_armed_is_refused_if_it_leaves_after_a_disarm() {
    use crowntwin::bridge::arm::{ArmSwitch, MAX_CONFIRM_AGE_S, RigWrite, WritePath, WriteRequest};
    let dir = tmp();
    let sim = RigSim::start(
        sim_with_users(dir.path()),
        Box::new(VecSource::default()),
        StopFlag::new(),
    )
    .expect("sim");
    let server = sim.opcua_server().expect("server");
    let stop = StopFlag::new();
    let mut c = OpcUaSource::connect(
        as_user(
            client_cfg(dir.path(), sim.opcua_endpoint().expect("endpoint")),
            "operator",
            "s3cret",
        ),
        server.tag_map().clone(),
        stop.clone(),
    )
    .expect("client");
    wait_subscribed(&mut c);
    let switch = ArmSwitch::new(true);
    let mut path = WritePath::new(switch.clone());
    let setpoint = |confirmed_at| WriteRequest {
        write: RigWrite::Setpoint(0.2),
        confirmed_at,
    };
    // Queued while armed and freshly confirmed; the operator disarms before it leaves.
    path.request(setpoint(Instant::now())).expect("queued");
    switch.disarm();
    let out = path.send_pending(Some(&mut c));
    assert_eq!(out.len(), 1);
    let e = out[0].1.as_ref().expect_err("sent after the disarm").to_string();
    assert!(e.contains("disarmed"), "{e}");
    // A rig alarm that arrives after the request.
    switch.arm().expect("started armed");
    path.request(setpoint(Instant::now())).expect("queued");
    path.observe(&Frame {
        alarms: 0x2,
        ..Frame::default()
    });
    let e = path.send_pending(Some(&mut c))[0]
        .1
        .as_ref()
        .expect_err("alarm")
        .to_string();
    assert!(e.contains("rig alarm"), "{e}");
    path.observe(&Frame::default());
    // A confirmation that aged in the queue.
    let old = Instant::now()
        .checked_sub(Duration::from_secs_f64(MAX_CONFIRM_AGE_S + 0.5))
        .expect("clock older than the limit");
    path.request(setpoint(old)).expect("queued");
    let e = path.send_pending(Some(&mut c))[0]
        .1
        .as_ref()
        .expect_err("stale")
        .to_string();
    assert!(e.contains("old"), "{e}");
    assert_eq!(path.refused(), 3);
    assert!(server.writes().setpoints.is_empty(), "a refused write reached the rig");
    // Armed, fresh, no alarm: it reaches the rig.
    path.request(setpoint(Instant::now())).expect("queued");
    let out = path.send_pending(Some(&mut c));
    assert!(out[0].1.is_ok(), "{out:?}");
    assert_eq!(server.writes().setpoints, vec![0.2]);
    stop.stop();
    drop(sim);
}

#[test]
fn example_tagmap_matches_the_simulator() {
    let dir = tmp();
    let sim = RigSim::start(
        sim_cfg(dir.path(), "127.0.0.1:0", 1.0),
        Box::new(VecSource::default()),
        StopFlag::new(),
    )
    .expect("sim");
    let served = sim.opcua_server().expect("server").tag_map().clone();
    let file = TagMap::load(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/bridge/tagmap.toml"))
        .expect("tagmap.toml");
    assert_eq!(file.channels, served.channels);
    assert_eq!(file.time, served.time);
    assert_eq!(file.setpoint, served.setpoint);
    drop(sim);
}

#[test]
fn opcua_bench_short_run_loses_nothing() {
    let dir = tmp();
    for atomic in [true, false] {
        let r = crowntwin::bridge::bench::bench_opcua(200.0, Duration::from_secs(2), 20, atomic, dir.path())
            .unwrap_or_else(|e| panic!("bench: {e}"));
        println!("{r}");
        assert_eq!(r.sent, 400);
        assert_eq!(r.lost, 0, "{r}");
    }
}

#[test]
fn x509_user_identity() {
    use crowntwin::bridge::config::OpcUaX509User;
    let dir = tmp();
    let cert = dir.path().join("user_cert.der");
    let key = dir.path().join("user_key.pem");
    crowntwin::bridge::opcua::create_user_certificate("operator", &cert, &key).expect("cert");
    let mut cfg = sim_cfg(dir.path(), "127.0.0.1:0", 1.0);
    cfg.opcua.anonymous = false;
    cfg.opcua.x509_users = vec![OpcUaX509User {
        user: "operator".into(),
        cert: cert.clone(),
        role: UserRole::Write,
    }];
    let sim = RigSim::start(cfg, Box::new(VecSource::default()), StopFlag::new()).expect("sim");
    let mut c_cfg = client_cfg(dir.path(), sim.opcua_endpoint().expect("endpoint"));
    c_cfg.user_cert = Some(cert);
    c_cfg.user_key = Some(key);
    let stop = StopFlag::new();
    let mut c = OpcUaSource::connect(
        c_cfg,
        sim.opcua_server().expect("server").tag_map().clone(),
        stop.clone(),
    )
    .expect("client");
    wait_subscribed(&mut c);
    assert!(c.security().is_some_and(|s| s.ends_with("SignAndEncrypt")));
    stop.stop();
    drop(sim);
}
