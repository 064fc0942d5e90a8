//! The drive: with it, the model runs from the logged torque setpoint instead
//! of the measured rack force.

mod control_util;
use control_util::*;
use crowntwin::data::channels::ix;
use crowntwin::sim::drive::{Drive, DriveParams};
use crowntwin::sim::plant::{Inputs, Plant, RigSetup};

/// A closed-loop run (feed-forward + feedback on the steel string) logs the PLC's torque setpoint
/// (controller + gear-friction compensation, as the rig logs do). Replaying the plant open loop
/// from that setpoint through the drive — lag, gear, efficiency, its friction and the limits —
/// gives back the logged hookload: the difference is a fraction of the controlled variation and
/// far below the passive one. (The logged setpoint is sampled at ≈ 15 ms, the PLC sent it every
/// 2 ms, so the replay holds it longer; that is most of the difference.)
#[test]
fn plant_runs_from_the_logged_torque_setpoint() {
    let s = scene("scenes/thesis/ffb_wave2_6bar_steel.toml", Some(40.0), |_| {});
    let out = run_scene(&s);
    let log = &out.log;
    let tq = log.col(ix::TORQUE_SP).unwrap();
    let hook = log.col(ix::HOOK).unwrap();
    let f = &s.file;
    let dp = DriveParams::default();
    let setup = RigSetup {
        air_pressure_pa: f.rig.air_pressure_bar * 1e5,
        stroke_m: f.rig.stroke_m,
        heave_m: s.wave.at(0.0, s.ramp_s).0,
        rack_force_n: 0.0,
        drive_inertia_kg: dp.reflected_inertia_kg(),
    };
    let h = f.scene.step_s;
    let mut plant = Plant::new(&s.model, &setup, h);
    // The headless run's drift phase for the scene's seed.
    let mut drive = Drive::new(dp, (f.sensors.seed as f64 * 0.618_034).fract() * std::f64::consts::TAU);
    let (mut j, mut se, mut n, mut sv) = (0usize, 0.0, 0usize, 0.0);
    let steps = (f.scene.duration_s / h).round() as usize;
    for k in 1..=steps {
        let t = k as f64 * h;
        while j + 1 < log.len() && log.t[j + 1] <= t {
            j += 1;
        }
        let sp = if log.t[j] <= t { tq[j] } else { 0.0 };
        let (z, zd) = s.wave.at(t, s.ramp_s);
        let d = drive.step_setpoint(sp, plant.outputs().stroke_rate_mps, t, h);
        plant.step(&Inputs {
            heave_m: z,
            heave_vel_mps: zd,
            rack_force_n: d.force_n,
        });
        if t >= 10.0 && (log.t[j] - t).abs() < 0.5 * h {
            se += (plant.outputs().hook_n - hook[j]).powi(2);
            sv += (hook[j] - 1860.0).powi(2);
            n += 1;
        }
    }
    let diff = (se / n as f64).sqrt();
    let controlled = (sv / n as f64).sqrt();
    eprintln!(
        "replay from the logged setpoint: {diff:.1} N RMS off the logged WT002 ({n} samples); controlled RMS {controlled:.1} N"
    );
    assert!(n > 1000);
    assert!(diff < 0.5 * controlled, "{diff} vs {controlled}");
}
