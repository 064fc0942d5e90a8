//! `crowntwin rig-sim` serving the twin's own plant (`source = "plant"`), received by the
//! bridge over loopback UDP and recorded: the recording holds exactly the frames the plant
//! produced — nothing lost, nothing invented — and they are the scene's rig.

mod bridge_common;

use bridge_common::tmp;
use crowntwin::bridge::config::{BridgeConfig, RigSimConfig};
use crowntwin::bridge::record::read_recording;
use crowntwin::bridge::run::{RigSim, run_bridge_with};
use crowntwin::bridge::udp::{UdpSource, UdpSourceConfig};
use crowntwin::bridge::{FrameSource, Mode, RigSimSource, StopFlag};
use crowntwin::runtime::plant_source::PlantSource;
use crowntwin::runtime::plant_source::rig_sim_source;

/// 2 s of wave 2 at 6 bar in follow mode: 1000 PLC cycles of 2 ms.
const SCENE: &str = "[scene]\nname = \"served\"\nduration_s = 2.0\n[rig]\nair_pressure_bar = 6.0\n[wave]\nkind = \"wave2\"\nramp_s = 1.0\n[control]\nmode = \"follow\"\n";
const CYCLES: usize = 1000;

#[test]
fn the_plant_served_over_udp_is_recorded_frame_for_frame() {
    let dir = tmp();
    std::fs::write(dir.path().join("served.toml"), SCENE).expect("scene");
    let stop = StopFlag::new();
    // Give up (an error, not a hang) if the stream stops short of every cycle.
    let src = UdpSource::bind(
        UdpSourceConfig {
            bind: "127.0.0.1:0".into(),
            give_up_after_s: Some(30.0),
            ..UdpSourceConfig::default()
        },
        stop.clone(),
    )
    .expect("bind");
    let addr = src.local_addr().expect("addr");
    let cfg_path = dir.path().join("rig-sim.toml");
    std::fs::write(
        &cfg_path,
        format!(
            "source = \"plant\"\n[plant]\nscene = \"served.toml\"\nspeed = 1.0\n[udp]\ntarget = \"{addr}\"\n[opcua]\nenabled = false\n"
        ),
    )
    .expect("config");
    let cfg = RigSimConfig::load(&cfg_path).expect("rig-sim config");
    assert_eq!(cfg.source, RigSimSource::Plant);
    let served = rig_sim_source(&cfg).expect("plant source");
    let sim = RigSim::start(cfg, served, StopFlag::new()).expect("rig-sim");

    let out = dir.path().join("plant.mcap");
    let bridge = BridgeConfig {
        max_frames: Some(CYCLES as u64),
        ..BridgeConfig::default()
    };
    let summary = run_bridge_with(bridge, Box::new(src), Some(&out), stop, &mut |_, _| {}).expect("bridge");
    let sim = sim.join().expect("rig-sim ran");
    assert_eq!(
        sim.udp_sent, CYCLES as u64,
        "one datagram per PLC cycle until the scene ends"
    );
    assert_eq!(summary.frames, CYCLES as u64);
    let s = summary.stats;
    assert_eq!((s.malformed, s.duplicates, s.out_of_order, s.missing), (0, 0, 0, 0));

    // The same scene run again in the test: the plant is deterministic (seeded sensors).
    let scene = crowntwin::scene::Scene::parse(SCENE, "served", None).expect("scene");
    let mut reference = PlantSource::new(&scene).expect("plant");
    let mut sent = Vec::new();
    while let Some(f) = reference.next().expect("frame") {
        sent.push(f);
    }
    assert_eq!(sent.len(), CYCLES);
    let rec = read_recording(&out).expect("recording");
    assert!(rec.complete, "{:?}", rec.error);
    assert_eq!(rec.frames.len(), sent.len(), "nothing lost, nothing invented");
    for (i, (r, f)) in rec.frames.iter().zip(&sent).enumerate() {
        assert_eq!(r, f, "frame {i}");
    }

    // The frames are the rig of the scene: one per 2 ms scan, follow mode, PT001 at the 6 bar
    // setting at rest (transmitter noise 3 mbar), no alarm.
    for (k, f) in sent.iter().enumerate() {
        assert!((f.t_s - 0.002 * (k + 1) as f64).abs() < 1e-9, "t {}", f.t_s);
        assert_eq!((f.mode, f.alarms), (Mode::Follow, 0));
    }
    let p_air = sent[0].get("pt001_air_bar").unwrap_or(f64::NAN);
    assert!((p_air - 6.0).abs() < 0.02, "PT001 {p_air} bar");
    // The platform moves: wave 2 under its 1 s ramp lifts the heave command off zero.
    let heave = sent[CYCLES - 1].get("heave_cmd_m").unwrap_or(f64::NAN);
    assert!(heave.abs() > 1e-3, "heave {heave} m");
}

#[test]
fn a_plant_source_without_a_usable_scene_is_a_clear_error() {
    let dir = tmp();
    let p = dir.path().join("rig-sim.toml");
    std::fs::write(&p, "source = \"plant\"\n").expect("write");
    let cfg = RigSimConfig::load(&p).expect("parses");
    let e = rig_sim_source(&cfg).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.contains("[plant] scene"), "{e}");

    std::fs::write(&p, "source = \"plant\"\n[plant]\nscene = \"missing.toml\"\n").expect("write");
    let cfg = RigSimConfig::load(&p).expect("parses");
    let e = rig_sim_source(&cfg).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.contains("missing.toml"), "{e}");

    std::fs::write(&p, "source = \"turbine\"\n").expect("write");
    assert!(RigSimConfig::load(&p).is_err(), "an unknown source is refused");
}
