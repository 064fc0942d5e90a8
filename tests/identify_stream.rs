//! The model beside a live stream ([`StreamReplay`]) is the batch replay
//! ([`replay::simulate`]) computed as the samples arrive: fed a real rig log sample by sample,
//! it predicts every sample the batch predicts, to the bit, behind the newest sample by no
//! more than the smoothing window and one sampling interval.

use crowntwin::data::channels::N;
use crowntwin::data::csvlog::Log;
use crowntwin::identify::replay::{self, Experiment, HEAVE_SMOOTH_HALF_S, OUT_CHANNELS, REPLAY_STEP_S};
use crowntwin::identify::stream::{StreamPoint, StreamReplay};
use crowntwin::sim::model::Model;
use std::path::PathBuf;

fn rig_log() -> Log {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data/rig/april/passive_wave2_6bar.csv");
    crowntwin::data::load_log(&p).unwrap_or_else(|e| panic!("{e}"))
}

fn thesis() -> Model {
    Model::parse(crowntwin::scene::THESIS_MODEL, "thesis").unwrap_or_else(|e| panic!("{e}"))
}

fn row(log: &Log, i: usize) -> [f64; N] {
    std::array::from_fn(|c| log.col(c).map_or(f64::NAN, |v| v[i]))
}

fn feed(s: &mut StreamReplay, log: &Log, n: usize) -> Vec<StreamPoint> {
    let mut out = Vec::new();
    for i in 0..n {
        s.push(log.t[i], &row(log, i), &mut out);
    }
    out
}

#[test]
fn the_stream_model_is_the_batch_replay_sample_for_sample() {
    let log = rig_log();
    // 40 s of the log: the ramp and several wave periods (0.08 Hz) with reversals.
    let n = log.t.partition_point(|&t| t < log.t[0] + 40.0);
    let model = thesis();
    let exp = Experiment::from_log(&log).unwrap_or_else(|e| panic!("{e}"));
    let batch = replay::simulate(&model, &exp, n, REPLAY_STEP_S);
    assert!(!batch.diverged);

    let mut s = StreamReplay::new(model, REPLAY_STEP_S);
    let got = feed(&mut s, &log, n);
    assert!(s.started() && !s.diverged());
    // Every sample but the newest ones, whose smoothing window is not complete yet.
    let lag_s = log.t[n - 1] - got.last().map_or(f64::NAN, |p| p.t_s);
    let max_interval = log.t.windows(2).take(n).map(|w| w[1] - w[0]).fold(0.0, f64::max);
    assert!(
        lag_s <= HEAVE_SMOOTH_HALF_S + 2.0 * max_interval,
        "the model is {lag_s} s behind"
    );
    assert!(got.len() + 10 >= n, "{} of {n} samples evaluated", got.len());
    for (i, p) in got.iter().enumerate() {
        assert_eq!(p.t_s, log.t[i]);
        for (k, ch) in OUT_CHANNELS.iter().enumerate() {
            assert_eq!(p.model[k], batch.out[k][i], "sample {i}, output {k}");
            assert_eq!(p.measured[k], log.col(*ch).map_or(f64::NAN, |v| v[i]));
        }
        assert_eq!(p.friction_n, batch.friction[i]);
        assert_eq!(p.stroke_rate_mps, batch.stroke_rate[i]);
    }
    // And the model is a model of this rig: the hookload residual over the run is a fraction
    // of the passive hookload swing (Table 7.2: ≈ 350 N RMS about the mean).
    let res: Vec<f64> = got.iter().map(|p| p.residual(0)).collect();
    let rms = (res.iter().map(|r| r * r).sum::<f64>() / res.len() as f64).sqrt();
    assert!(rms < 350.0, "hookload residual RMS {rms} N");
}

#[test]
fn a_rig_restart_starts_the_model_again_from_a_new_equilibrium() {
    let log = rig_log();
    let n = log.t.partition_point(|&t| t < log.t[0] + 5.0);
    let mut s = StreamReplay::new(thesis(), REPLAY_STEP_S);
    let first = feed(&mut s, &log, n);
    assert_eq!(s.restarts(), 0);
    // The rig's clock starts again (the PLC restarted): the same data give the same model.
    let second = feed(&mut s, &log, n);
    assert_eq!(s.restarts(), 1);
    // (The first pass's tail, still in its smoothing window, went with the first run.)
    assert_eq!(second, first);
}

#[test]
fn the_stream_with_the_drive_in_the_loop_is_the_batch_replay_with_it() {
    let log = rig_log();
    let n = log.t.partition_point(|&t| t < log.t[0] + 30.0);
    let model = thesis();
    let exp = Experiment::from_log_with_drive(&log).unwrap_or_else(|e| panic!("{e}"));
    assert!(exp.drive_sp.is_some(), "the April log holds the setpoint and the speed");
    let batch = replay::simulate(&model, &exp, n, REPLAY_STEP_S);
    let mut s = StreamReplay::with_drive(model, REPLAY_STEP_S);
    let got = feed(&mut s, &log, n);
    assert!(got.len() + 10 >= n, "{} of {n} samples evaluated", got.len());
    for (i, p) in got.iter().enumerate() {
        for k in 0..OUT_CHANNELS.len() {
            assert_eq!(p.model[k], batch.out[k][i], "sample {i}, output {k}");
        }
    }
}

/// Residual RMS / noise floor of the stream model against `rig-sim` serving the twin's own
/// plant (`scenes/bridge/rig-sim-plant.toml`: its scene, one frame per 2 ms PLC cycle, as
/// the bridge delivers them to the HMI's mirror), over `secs` of rig time: hookload and WOB
/// (whole | near reversals, |model stroke rate| < 0.02 m/s), stroke about its bias.
fn live_mirror_floor(with_drive: bool, secs: f64) -> ([f64; 2], [f64; 2], f64) {
    use crowntwin::bridge::FrameSource;
    use crowntwin::data::channels::ix;
    use crowntwin::sim::sensors::noise_floor;
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let cfg = crowntwin::bridge::RigSimConfig::load(root.join("scenes/bridge/rig-sim-plant.toml"))
        .unwrap_or_else(|e| panic!("{e}"));
    let scene = crowntwin::scene::Scene::load(&cfg.plant.scene).unwrap_or_else(|e| panic!("{e}"));
    let mut src = crowntwin::runtime::plant_source::PlantSource::new(&scene).unwrap_or_else(|e| panic!("{e}"));
    let model = scene.model.clone();
    let mut s = if with_drive {
        StreamReplay::with_drive(model, REPLAY_STEP_S)
    } else {
        StreamReplay::new(model, REPLAY_STEP_S)
    };
    let mut pts = Vec::new();
    while let Some(f) = src.next().unwrap_or_else(|e| panic!("{e}")) {
        if f.t_s > secs {
            break;
        }
        s.push(f.t_s, &f.values, &mut pts);
    }
    assert!(s.started() && !s.diverged() && pts.len() as f64 > 0.99 * secs / 2e-3);
    let rms = |k: usize, near: bool| {
        let (mut se, mut n) = (0.0, 0usize);
        for p in &pts {
            if !near || p.stroke_rate_mps.abs() < 0.02 {
                se += p.residual(k).powi(2);
                n += 1;
            }
        }
        (se / n.max(1) as f64).sqrt() / noise_floor(OUT_CHANNELS[k]).unwrap_or(f64::NAN)
    };
    let k_stroke = OUT_CHANNELS.iter().position(|&c| c == ix::STROKE).unwrap_or(3);
    let bias = pts.iter().map(|p| p.residual(k_stroke)).sum::<f64>() / pts.len() as f64;
    let stroke = (pts.iter().map(|p| (p.residual(k_stroke) - bias).powi(2)).sum::<f64>() / pts.len() as f64).sqrt()
        / noise_floor(ix::STROKE).unwrap_or(f64::NAN);
    ([rms(0, false), rms(0, true)], [rms(4, false), rms(4, true)], stroke)
}

/// The live mirror's floor: the model beside `rig-sim` serving the twin's
/// own plant is the batch replay on every PLC cycle. With the drive in the loop each frame
/// holds the setpoint the PLC wrote for the next cycle, compensation and all, so the
/// dead band's noise-driven switching is in the data; with WT001 as the input (what the HMI's
/// mirror runs, `StreamReplay::new`) the load cell's noise drives the model. Printed, and
/// bounded by the replay's own floors (docs/replay.md).
#[test]
fn the_live_mirror_against_the_twins_own_plant() {
    let mut hooks = Vec::new();
    for (label, drive) in [
        ("WT001 as the input", false),
        ("drive in the loop (the HMI's mirror)", true),
    ] {
        let (hook, wob, stroke) = live_mirror_floor(drive, 60.0);
        println!(
            "rig-sim plant (follow_wave3_6bar_steel, 60 s, 2 ms frames), {label}: residual / noise floor: \
             hookload {:.2} (near reversals {:.2}), WOB {:.2} ({:.2}), stroke {stroke:.2}",
            hook[0], hook[1], wob[0], wob[1]
        );
        hooks.push(hook);
    }
    // The mirror's replay is at most the batch replay's floor on this scene's 15 ms log
    // (tests/identify_replay.rs: hookload 2.45 × the noise over the whole log, 3.28 near zero),
    // and the drive in the loop beats WT001 as the input.
    let (wt001, drive) = (hooks[0], hooks[1]);
    assert!(
        drive[0] <= 2.5 && drive[1] <= 3.3,
        "drive in the loop: hookload {drive:?} × noise"
    );
    assert!(
        drive[0] < wt001[0] && drive[1] < wt001[1],
        "{drive:?} vs WT001 {wt001:?}"
    );
}

/// A reconnect to a rig that kept running (the link lost for a second, `StreamReplay::restart`
/// as the live mirror calls it): the model starts again from the motion the new samples show
/// (`Start::Motion`) and predicts the rest of the run as the uninterrupted stream does — every
/// channel within a sensor scale of it (RMS of the difference over `SENSOR_SCALE`), where the
/// start from the mean of the first 0.3 s of motion left PT001 off for the whole run.
#[test]
fn a_reconnect_starts_the_model_again_from_the_motion_it_joins() {
    use crowntwin::identify::replay::{SENSOR_SCALE, Start};
    let log = rig_log();
    let model = Model::load(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenes/models/april_fitted.toml"))
        .unwrap_or_else(|e| panic!("{e}"));
    let n = log.t.partition_point(|&t| t < log.t[0] + 90.0);
    let mut whole = StreamReplay::with_drive(model.clone(), REPLAY_STEP_S);
    let reference = feed(&mut whole, &log, n);
    let (lost, back) = (
        log.t.partition_point(|&t| t < 40.0),
        log.t.partition_point(|&t| t < 41.0),
    );
    let mut s = StreamReplay::with_drive(model, REPLAY_STEP_S);
    let mut got = Vec::new();
    for i in (0..lost).chain(back..n) {
        if i == back {
            s.restart();
        }
        s.push(log.t[i], &row(&log, i), &mut got);
    }
    assert_eq!(s.restarts(), 1);
    assert!(
        matches!(s.start_kind(), Some(Start::Motion { .. })),
        "{:?}",
        s.start_kind()
    );
    let after: Vec<&StreamPoint> = got.iter().filter(|p| p.t_s >= 41.0 && p.model[0].is_finite()).collect();
    assert!(after.len() > 2000, "{} samples after the reconnect", after.len());
    let by_t = |t: f64| {
        reference
            .iter()
            .find(|p| p.t_s == t)
            .expect("the sample in the reference")
    };
    for k in 0..OUT_CHANNELS.len() {
        let rms = (after
            .iter()
            .map(|p| ((p.model[k] - by_t(p.t_s).model[k]) / SENSOR_SCALE[k]).powi(2))
            .sum::<f64>()
            / after.len() as f64)
            .sqrt();
        println!(
            "{}: reconnected − uninterrupted {rms:.2} × its sensor scale",
            replay::out_name(k)
        );
        assert!(
            rms <= 2.0,
            "{}: {rms:.2} × its sensor scale after the reconnect",
            replay::out_name(k)
        );
    }
}
