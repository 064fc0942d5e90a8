//! Where the replay departs from the run: an exact replay — the run's own
//! inputs at every plant step, its set-up, its step, evaluated at the PLC cycles the log's
//! samples hold — reproduces the plant to rounding; then each departure of a simple replay
//! (heave and WT001 at the stamps) is switched on alone and its share of the hookload error
//! measured against the plant's truth (noise-free). `cargo test --release --test identify_replay_shares -- --nocapture`
//! prints the table of docs/replay.md.

mod common_rig;

use common_rig::{Recorded, record, record_with, record_with_noise, thesis_scene};
use crowntwin::data::channels::ix;
use crowntwin::identify::replay::{
    Experiment, HEAVE_SMOOTH_HALF_S, RackObserver, expected_compensation, hermite_at, simulate, smooth_quadratic,
};
use crowntwin::sim::drive::{Drive, DriveParams, rpm_per_mps};
use crowntwin::sim::model::Model;
use crowntwin::sim::plant::{Inputs, Outputs, Plant, RigSetup};

#[derive(Debug, Clone, Copy, PartialEq)]
enum Rack {
    /// The drive's force at every step, drive inertia in the plant (the run).
    Exact,
    /// WT001 without noise (the plant's rack-sensor force) at the log's samples, linear in
    /// between, no drive inertia (the load cell's view).
    TrueSampled,
    /// WT001 as logged (noise, 0.1 N), linear in between (the simple replay).
    Logged,
    /// The drive in the loop from the logged torque setpoint (linear in between), without the
    /// drive's unknown friction drift.
    DriveFromSetpoint,
    /// The drive in the loop from the controller's part of the setpoint (linear in between)
    /// with the PLC's compensation expected at the replay's speed, without the drift.
    DriveCtrl,
    /// The same with the rack observer on WT001 estimating the drift.
    DriveObserved,
}

#[derive(Debug, Clone, Copy)]
struct Opt {
    heave_from_log: bool,
    /// Log samples placed at their stamps (inputs read there) instead of their PLC cycles.
    inputs_at_stamp: bool,
    rack: Rack,
    start_from_log: bool,
    eval_at_stamp: bool,
    step_s: Option<f64>,
    /// The speed noise the replay's expected compensation assumes, rpm (None: the sensor's).
    speed_sigma: Option<f64>,
}

const EXACT: Opt = Opt {
    heave_from_log: false,
    inputs_at_stamp: false,
    rack: Rack::Exact,
    start_from_log: false,
    eval_at_stamp: false,
    step_s: None,
    speed_sigma: None,
};

/// Hookload of the replay at each log sample, and the truth it should match.
fn replay(rec: &Recorded, model: &Model, o: Opt) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let log = &rec.log;
    let h = o.step_s.unwrap_or(rec.h);
    let ratio = (h / rec.h).round() as usize;
    let heave = log.col(ix::HEAVE).unwrap();
    let tk: Vec<f64> = if o.inputs_at_stamp {
        log.t.clone()
    } else {
        rec.step_of_sample.iter().map(|&k| k as f64 * rec.h).collect()
    };
    let (hs, hv) = smooth_quadratic(&tk, heave, HEAVE_SMOOTH_HALF_S);
    let rack_log = log.col(ix::RACK).unwrap();
    let rack_true: Vec<f64> = rec.step_of_sample.iter().map(|&k| rec.out_at(k).rack_force_n).collect();
    let sp_log = log.col(ix::TORQUE_SP).unwrap();
    let drive_inertia = match o.rack {
        Rack::TrueSampled | Rack::Logged => 0.0,
        _ => DriveParams::default().reflected_inertia_kg(),
    };
    let n0 = log.t.iter().take_while(|&&t| t < log.t[0] + 0.3).count().max(5);
    let speed = log.col(ix::SPEED).unwrap();
    let sigma = o.speed_sigma.unwrap_or(crowntwin::sim::sensors::SPEED_NOISE_RPM);
    let comp_table = Drive::new(DriveParams::default(), 0.0);
    let ctrl: Vec<f64> = sp_log
        .iter()
        .zip(speed)
        .map(|(s, r)| s - comp_table.compensation_nm(*r))
        .collect();
    let mut obs = RackObserver::new(0.0, 0.0);
    let mut next_obs = 0usize;
    let setup = if o.start_from_log {
        let mean = |c: usize| log.col(c).unwrap()[..n0].iter().sum::<f64>() / n0 as f64;
        RigSetup {
            air_pressure_pa: mean(ix::P_AIR) * 1e5,
            stroke_m: mean(ix::STROKE),
            heave_m: hs[..n0].iter().sum::<f64>() / n0 as f64,
            rack_force_n: if drive_inertia > 0.0 { 0.0 } else { mean(ix::RACK) },
            drive_inertia_kg: drive_inertia,
        }
    } else {
        RigSetup {
            drive_inertia_kg: drive_inertia,
            ..rec.setup
        }
    };
    let mut plant = Plant::new(model, &setup, h);
    let mut drive = Drive::new(
        DriveParams {
            friction_drift_nm: 0.0,
            ..Default::default()
        },
        0.0,
    );
    let lin = |y: &[f64], seg: usize, t: f64| -> f64 {
        if seg + 1 >= tk.len() || t < tk[0] {
            return y[seg.min(y.len() - 1)];
        }
        let (a, b) = (tk[seg], tk[seg + 1]);
        y[seg] + (y[seg + 1] - y[seg]) * ((t - a) / (b - a)).clamp(0.0, 1.0)
    };
    let n_steps = rec.steps.len() / ratio;
    let mut outs: Vec<Outputs> = Vec::with_capacity(n_steps + 1);
    outs.push(*plant.outputs());
    let mut seg = 0;
    for j in 1..=n_steps {
        let t = j as f64 * h;
        while seg + 1 < tk.len() && tk[seg + 1] <= t {
            seg += 1;
        }
        let exact = rec.steps[j * ratio - 1].inputs;
        let (z, zd) = if o.heave_from_log {
            if t < tk[0] {
                (hs[0], 0.0)
            } else {
                hermite_at(&tk, &hs, &hv, seg, t)
            }
        } else {
            (exact.heave_m, exact.heave_vel_mps)
        };
        let rack = match o.rack {
            Rack::Exact => {
                (0..ratio)
                    .map(|r| rec.steps[j * ratio - 1 - r].inputs.rack_force_n)
                    .sum::<f64>()
                    / ratio as f64
            }
            Rack::TrueSampled => lin(&rack_true, seg, t),
            Rack::Logged => lin(rack_log, seg, t),
            Rack::DriveFromSetpoint => {
                let sp = lin(sp_log, seg, t);
                drive.step_setpoint(sp, plant.outputs().stroke_rate_mps, t, h).force_n
            }
            Rack::DriveCtrl | Rack::DriveObserved => {
                let v = plant.outputs().stroke_rate_mps;
                let comp = expected_compensation(&drive, v * rpm_per_mps(&drive.p), sigma.max(0.1));
                let p = drive.p;
                let extra = if o.rack == Rack::DriveObserved {
                    obs.force(v, &p)
                } else {
                    0.0
                };
                drive.step_setpoint(lin(&ctrl, seg, t) + comp, v, t, h).force_n + extra
            }
        };
        plant.step(&Inputs {
            heave_m: z,
            heave_vel_mps: zd,
            rack_force_n: rack,
        });
        outs.push(*plant.outputs());
        while next_obs < tk.len() && tk[next_obs] <= t + 1e-9 {
            let o = plant.outputs();
            obs.update(tk[next_obs], rack_log[next_obs] - o.rack_force_n, o.stroke_rate_mps);
            next_obs += 1;
        }
    }
    let mut pred = Vec::new();
    let mut truth = Vec::new();
    let mut rate = Vec::new();
    for (i, &k) in rec.step_of_sample.iter().enumerate() {
        let tr = rec.out_at(k);
        let te = if o.eval_at_stamp { log.t[i] } else { k as f64 * rec.h };
        let x = te / h;
        let j = x.floor() as usize;
        if j + 1 >= outs.len() {
            break;
        }
        let w = x - j as f64;
        pred.push(outs[j].hook_n + w * (outs[j + 1].hook_n - outs[j].hook_n));
        truth.push(tr.hook_n);
        rate.push(tr.stroke_rate_mps);
    }
    (pred, truth, rate)
}

fn rms(e: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = e.fold((0.0, 0usize), |(s, n), x| (s + x * x, n + 1));
    (s / n.max(1) as f64).sqrt()
}

fn figures(rec: &Recorded, model: &Model, o: Opt) -> (f64, f64) {
    let (p, t, v) = replay(rec, model, o);
    let all = rms(p.iter().zip(&t).map(|(a, b)| a - b));
    let near = rms(p
        .iter()
        .zip(&t)
        .zip(&v)
        .filter(|(_, v)| v.abs() < 0.02)
        .map(|((a, b), _)| a - b));
    (all, near)
}

#[test]
fn each_departure_of_the_replay_from_the_run_has_its_share() {
    let scenes = [
        "follow_wave3_6bar_steel",
        "ffb_wave2_6bar_steel",
        "follow_wave2_6bar_rubber",
        "ffb_wave2_6bar_rubber",
    ];
    let variants: Vec<(&str, Opt)> = vec![
        ("exact (the run's inputs at every step)", EXACT),
        (
            "heave from the 15 ms, 10 µm log (smoothed)",
            Opt {
                heave_from_log: true,
                ..EXACT
            },
        ),
        (
            "heave from the log placed at the stamps",
            Opt {
                heave_from_log: true,
                inputs_at_stamp: true,
                ..EXACT
            },
        ),
        (
            "rack: true WT001 at the log's samples, linear",
            Opt {
                rack: Rack::TrueSampled,
                ..EXACT
            },
        ),
        (
            "rack: WT001 as logged, linear",
            Opt {
                rack: Rack::Logged,
                ..EXACT
            },
        ),
        (
            "rack: drive from the logged setpoint, no drift",
            Opt {
                rack: Rack::DriveFromSetpoint,
                ..EXACT
            },
        ),
        (
            "rack: drive, controller's sp + expected comp.",
            Opt {
                rack: Rack::DriveCtrl,
                ..EXACT
            },
        ),
        (
            "rack: the same + observer on WT001",
            Opt {
                rack: Rack::DriveObserved,
                ..EXACT
            },
        ),
        (
            "start from the log's first 0.3 s",
            Opt {
                start_from_log: true,
                ..EXACT
            },
        ),
        (
            "evaluated at the stamps",
            Opt {
                eval_at_stamp: true,
                ..EXACT
            },
        ),
        (
            "step 2 ms",
            Opt {
                step_s: Some(2e-3),
                ..EXACT
            },
        ),
        (
            "simple replay (heave, WT001, start, stamps, 2 ms)",
            Opt {
                heave_from_log: true,
                inputs_at_stamp: true,
                rack: Rack::Logged,
                start_from_log: true,
                eval_at_stamp: true,
                step_s: Some(2e-3),
                speed_sigma: None,
            },
        ),
        (
            "heave + drive/observer + start + 2 ms",
            Opt {
                heave_from_log: true,
                inputs_at_stamp: false,
                rack: Rack::DriveObserved,
                start_from_log: true,
                eval_at_stamp: false,
                step_s: Some(2e-3),
                speed_sigma: None,
            },
        ),
    ];
    for name in scenes {
        let scene = thesis_scene(name, 120.0);
        let rec = record(&scene);
        // The recording is the run: the same log as `crowntwin run` writes.
        let run = crowntwin::headless::try_run(&scene, |_| {}).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(rec.log.t, run.log.t, "{name}: the recorded log's stamps are the run's");
        assert_eq!(rec.log.col(ix::HOOK), run.log.col(ix::HOOK), "{name}: hookload");
        println!("\n{name} (120 s): hookload error against the plant's truth, N RMS (whole | |v| < 0.02 m/s)");
        let mut exact = f64::NAN;
        for (j, &(label, o)) in variants.iter().enumerate() {
            let (all, near) = figures(&rec, &scene.model, o);
            println!("  {label:<52} {all:7.2} | {near:7.2}");
            if j == 0 {
                exact = all;
            }
        }
        // The same run with another draw of the sensors' noise: the PLC's friction compensation
        // switches on the noisy speed inside its dead band, so the plant itself differs at
        // reversals by what no log of 1 PLC cycle in 7 can tell.
        let other = record_with_noise(&scene, scene.file.sensors.seed + 1000);
        let (mut se, mut sn, mut n, mut nn) = (0.0, 0.0, 0, 0);
        for (a, b) in rec.steps.iter().zip(&other.steps).step_by(15) {
            let e = a.out.hook_n - b.out.hook_n;
            se += e * e;
            n += 1;
            if a.out.stroke_rate_mps.abs() < 0.02 {
                sn += e * e;
                nn += 1;
            }
        }
        println!(
            "  {:<52} {:7.2} | {:7.2}",
            "the run again, other sensor noise (plant vs plant)",
            (se / n as f64).sqrt(),
            (sn / nn.max(1) as f64).sqrt()
        );
        for (label, exp) in [
            (
                "crowntwin's replay, WT001 (Experiment::from_log)",
                Experiment::from_log(&rec.log).unwrap(),
            ),
            (
                "... drive in the loop (from_log_with_drive)",
                Experiment::from_log_with_drive(&rec.log).unwrap(),
            ),
        ] {
            let pred = simulate(&scene.model, &exp, exp.t.len(), 2e-3);
            let (mut se, mut sn, mut n, mut nn) = (0.0, 0.0, 0, 0);
            for (i, &k) in rec.step_of_sample.iter().enumerate().take(pred.len) {
                let tr = rec.out_at(k);
                let e = pred.out[0][i] - tr.hook_n;
                se += e * e;
                n += 1;
                if tr.stroke_rate_mps.abs() < 0.02 {
                    sn += e * e;
                    nn += 1;
                }
            }
            println!(
                "  {:<52} {:7.2} | {:7.2}",
                label,
                (se / n as f64).sqrt(),
                (sn / nn.max(1) as f64).sqrt()
            );
        }
        // The share of the dead band's chatter: the speed sensor's noise off in the run (the
        // PLC looks its compensation up at the true speed) and so in the replay, which reads
        // the speed noise off the log's first 0.3 s.
        let quiet = record_with(&scene, scene.file.sensors.seed, false);
        let quiet2 = record_with(&scene, scene.file.sensors.seed + 1000, false);
        let (all, near) = plant_vs_plant(&quiet, &quiet2);
        println!("  {:<52} {all:7.2} | {near:7.2}", "speed noise off: plant vs plant");
        let mut exp = Experiment::from_log_with_drive(&quiet.log).unwrap();
        exp.speed_noise_rpm = 0.03; // the RMS of the log's 0.1 rpm rounding
        let (all, near) = against_truth(&quiet, &simulate(&scene.model, &exp, exp.t.len(), 2e-3));
        println!(
            "  {:<52} {all:7.2} | {near:7.2}",
            "speed noise off: replay, drive in the loop"
        );
        let q = |o: Opt| Opt {
            speed_sigma: Some(0.03),
            ..o
        };
        for (label, o) in [
            ("speed noise off: rack: drive + exp. comp. + observer", variants[7].1),
            ("speed noise off: heave from the log", variants[1].1),
            ("speed noise off: step 2 ms", variants[10].1),
            ("speed noise off: heave + drive/observer + start + 2 ms", variants[12].1),
        ] {
            let (all, near) = figures(&quiet, &scene.model, q(o));
            println!("  {label:<52} {all:7.2} | {near:7.2}");
        }
        // The exact replay is the run: the same plant, inputs and step give the same numbers.
        assert!(exact < 1e-6, "{name}: exact replay off by {exact} N");
    }
}

/// Hookload of two runs of the same scene against each other at every 15th step, N RMS (whole |
/// |v| < 0.02 m/s).
fn plant_vs_plant(a: &Recorded, b: &Recorded) -> (f64, f64) {
    let (mut se, mut sn, mut n, mut nn) = (0.0, 0.0, 0, 0);
    for (x, y) in a.steps.iter().zip(&b.steps).step_by(15) {
        let e = x.out.hook_n - y.out.hook_n;
        se += e * e;
        n += 1;
        if x.out.stroke_rate_mps.abs() < 0.02 {
            sn += e * e;
            nn += 1;
        }
    }
    ((se / n.max(1) as f64).sqrt(), (sn / nn.max(1) as f64).sqrt())
}

/// A replay's hookload against the run's truth at the log's samples, N RMS (whole | near).
fn against_truth(rec: &Recorded, pred: &crowntwin::identify::replay::Prediction) -> (f64, f64) {
    let (mut se, mut sn, mut n, mut nn) = (0.0, 0.0, 0, 0);
    for (i, &k) in rec.step_of_sample.iter().enumerate().take(pred.len) {
        let tr = rec.out_at(k);
        let e = pred.out[0][i] - tr.hook_n;
        se += e * e;
        n += 1;
        if tr.stroke_rate_mps.abs() < 0.02 {
            sn += e * e;
            nn += 1;
        }
    }
    ((se / n.max(1) as f64).sqrt(), (sn / nn.max(1) as f64).sqrt())
}
