//! Replay: drive the model with what a rig log holds and evaluate it where the log's samples
//! were taken. Used by `compare`, `fit`, `diagnose` and, sample by sample, by the model beside
//! the live rig ([`super::stream`]): one [`Stepper`] for all of them.
//!
//! How the replay reproduces the run (docs/replay.md measures each
//! choice against the plant's truth, `tests/identify_replay_shares.rs`):
//!
//! - **When a sample was taken.** The PLC Log stamps a sample with its own clock but holds the
//!   PLC's latest values (§7.1): every channel of a sample is the PLC cycle (OB34, 2 ms) at or
//!   before the stamp. The replay places each sample at that cycle ([`plc_instant`]), for the
//!   inputs it reads and for the outputs it predicts. Evaluating at the stamps instead puts a
//!   0–2 ms lag between model and log on the string's 10 Hz ringing.
//! - **Platform motion.** The heave command is logged every ≈ 15 ms with 10 µm steps; local
//!   quadratic fits over ±50 ms give its value and velocity at the samples and a cubic Hermite
//!   curve joins them ([`smooth_quadratic`], [`hermite_at`]).
//! - **The rack force: WT001, or the drive in the loop.** By default ([`Experiment::from_log`],
//!   what `compare`, `fit` and `diagnose` use) the input is WT001, linear between the samples'
//!   PLC cycles. [`Experiment::from_log_with_drive`] runs the drive instead. WT001 carries the load cell's 4.5 N noise and
//!   is sampled every 15 ms, while the force on the block has fast content: the drive's own
//!   inertia (≈ 108 kg reflected, docs/rig.md §3) reacting to the stroke acceleration at the
//!   string's 10 Hz, and the gear friction switching at every reversal (eq. 6.1, inside the
//!   PLC's ±5 rpm dead band, §6.4). Fed as an input, WT001's noise excites the lightly damped
//!   string and its 15 ms samples misplace the reversal steps. With the torque setpoint
//!   (`drive_torque_sp_Nm`) the replay can run the drive model of
//!   [`crate::sim::drive`] instead, as the run does. The drive holds the setpoint of the last
//!   PLC cycle for the whole next cycle (OB34 writes it once per cycle). On the cycle a sample
//!   holds, the log gives that setpoint whole — the controller's part and the compensation the
//!   PLC looked up at its noisy speed ([`Setpoint::split`]); on the other cycles the
//!   controller's part is linear between samples and the compensation is its expectation at
//!   the replay's own speed over the speed sensor's 2 rpm noise. The rig logs show the PLC
//!   does exactly that lookup: their setpoint in follow mode is eq. 6.1 at the logged speed,
//!   zero inside ±5 rpm, to the last digit, with no filter or hysteresis (§6.4). Then the
//!   gear friction at the replay's stroke rate, and the drive's inertia on the stroke
//!   coordinate. What the drive model cannot know
//!   — the slow, direction-dependent drift of the gear friction (§6.4: ≈ 50 N) — a
//!   [`RackObserver`] estimates from WT001: one slowly varying force per stroke direction,
//!   corrected at every sample by the difference between WT001 and the model's WT001, with a
//!   time constant ([`RACK_OBSERVER_TAU_S`]) long enough that the load cell's noise averages
//!   out. With the drive in the loop the identity replay's hookload error is a third of
//!   WT001's on wave 3 on the steel rod and within the plant's own noise-driven spread, but
//!   the replayed rack force then depends on the model's own reversals, and the diagnosis
//!   demos lose their verdicts with it (docs/replay.md): opt-in for `compare`, `fit` and `diagnose`;
//!   the live mirror runs it.
//! - **Where the seals stick.** With the drive in the loop, a [`StrokeObserver`] keeps the
//!   model's stick position on the measured stroke while the seals hold (a scalar Kalman filter
//!   with the encoder's noise floor as its measurement noise), on strings soft enough that the
//!   stroke can tell where the block sits better than the load cells can tell the force it
//!   carries (the rubber hose, not the steel rod: the observer's notes and docs/replay.md).
//! - **Start.** A log that begins at rest (the platform moves less than the encoder's noise
//!   floor, [`REST_SPAN_M`], over its first 0.3 s: the rig before its ramp, every crowntwin
//!   run) starts from the mean of the first 0.3 s (air pressure, stroke, heave, rack force),
//!   the seals unloaded (bristles undeflected), as a run starts ([`Start::Rest`]). A log that
//!   begins in motion (a bridge recording, a log cut mid-run, the live mirror joining a
//!   running rig) starts from the state the first samples show ([`Start::Motion`],
//!   [`estimate_start`]): the values at the first sample's PLC cycle from least-squares lines
//!   over the first [`START_FIT_S`] (the stroke carried by the smooth heave command, the
//!   crown block's velocity from the hookload's slope), the model's own steady state for that
//!   motion for everything the channels do not show (`Plant::new_in_motion`: the gas mass
//!   that gives the measured pressure at the measured stroke, the orifice's drop for the flow
//!   the cylinders take, the bristles the stroke rate before the start left, the pretension
//!   that balances the block with the friction it carries). A mean over 0.3 s of motion
//!   instead puts the model's stroke centimetres from the first sample's: the first step
//!   closes the gap through the orifice (PT002 to 110 bar) and rings the string, and the gas
//!   mass and pretension it sets are off for the whole replay (docs/replay.md measures both).
//! - **Step.** [`REPLAY_STEP_S`] on a grid through the first sample's PLC cycle, so that with a
//!   step dividing the PLC cycle every sample falls on a step's end. Nothing depends on the
//!   step the plant that made the log used.

use crate::data::channels::{CHANNELS, ix};
use crate::data::csvlog::{Log, LogError};
use crate::sim::drive::{Drive, DriveParams, rpm_per_mps};
use crate::sim::effects::custom::SensorTerms;
use crate::sim::model::Model;
use crate::sim::plant::{Inputs, Motion, Outputs, Plant, RigSetup};
use crate::sim::sensors::{SPEED_NOISE_RPM, noise_floor};

/// Output channels compared with the model, in this order ([`crate::data::channels::OUTPUTS`]).
pub const OUT_CHANNELS: [usize; N_OUT] = crate::data::channels::OUTPUTS;

/// How many output channels are compared ([`OUT_CHANNELS`]).
pub use crate::data::channels::N_OUT;

/// Fixed scale of each output's sensor, in log units (the normalisation of residuals): the
/// sensor's noise floor, what it can tell apart. Load cells 5 N (4.6 N RMS at rest in the
/// rig logs), pressure transmitters 5 mbar (3 mbar RMS at rest, 1.5 mbar steps of the 14-bit
/// input), wire encoder 0.2 mm (2.5 steps of its 12-bit drum). With these, a residual of the
/// sensor's noise weighs the same in every channel, so effects that show mainly in the
/// pressures (accumulator friction, heat transfer, the orifice) or in the stroke (string
/// compliance) are not drowned by the hookload.
pub const SENSOR_SCALE: [f64; N_OUT] = [5.0, 0.005, 0.005, 0.0002, 5.0];

/// Integration step used for replay and fitting, s: 2 ms keeps the hookload within 1 N of a
/// step-halved reference (tests/integration.rs) at half the cost of 1 ms, and divides the
/// PLC cycle.
pub const REPLAY_STEP_S: f64 = 2e-3;

/// The PLC cycle whose values the PLC Log holds (OB34), s.
pub const PLC_CYCLE_S: f64 = 2e-3;

/// Half width of the local quadratic fits that smooth the heave command, s.
pub const HEAVE_SMOOTH_HALF_S: f64 = 0.05;

/// The starting equilibrium is the mean of the first this many seconds of a log ...
pub const EQUILIBRIUM_S: f64 = 0.3;
/// ... and of at least this many samples.
pub const EQUILIBRIUM_MIN_SAMPLES: usize = 5;

/// A log whose heave command spans less than this over its first [`EQUILIBRIUM_S`] begins at
/// rest, m: the encoder's noise floor ([`SENSOR_SCALE`]), so that the rest start's mean lies
/// within what the stroke can tell of the first sample's.
pub const REST_SPAN_M: f64 = 2e-4;

/// A mid-run start reads its values off least-squares lines over this many seconds from the
/// first sample, s: 13 samples at 15 ms take the encoder's 31 µm and the load cells' 4.5 N to
/// 17 µm and 2.5 N at the window's end, while the rig's motion (wave periods of 8–12 s) bends
/// a line over 0.2 s by less than a µm of stroke.
pub const START_FIT_S: f64 = 0.2;
/// ... and of at least this many samples (else the rest start, [`Start::RestFallback`]).
pub const START_FIT_MIN_SAMPLES: usize = 5;

/// The platform's neutral heave, m: where a run starts at rest (docs/rig.md §2's waves and the
/// JONSWAP seas are about it), so where the model's gas volume V0 holds.
pub const HEAVE_NEUTRAL_M: f64 = 0.0;

/// Time constant of the [`RackObserver`], s: the gear friction drifts over minutes (§6.4), the
/// load cell's 4.5 N noise averages to ≈ 4.5·√(15 ms / 2τ) ≈ 0.4 N.
pub const RACK_OBSERVER_TAU_S: f64 = 1.0;

/// Name of output k.
pub fn out_name(k: usize) -> &'static str {
    CHANNELS[OUT_CHANNELS[k]].name
}

/// The PLC cycle at or before a PLC Log stamp: the instant whose values the sample holds, s.
pub fn plc_instant(stamp_s: f64) -> f64 {
    // 1e-6 of a cycle absorbs the stamps' rounding to 0.1 ms.
    (stamp_s / PLC_CYCLE_S + 1e-6).floor() * PLC_CYCLE_S
}

/// A log prepared for replay: inputs, measured outputs and the starting equilibrium.
#[derive(Debug, Clone)]
pub struct Experiment {
    /// Name (the log's file).
    pub name: String,
    /// Sample times (the log's stamps), s.
    pub t: Vec<f64>,
    /// The PLC cycle each sample holds ([`plc_instant`] of its stamp), s: where the replay
    /// reads the inputs and evaluates the model.
    pub t_plc: Vec<f64>,
    /// Heave command, m, smoothed (see [`smooth_quadratic`]).
    pub heave: Vec<f64>,
    /// Heave velocity at the samples, m/s, from the same local fits.
    pub heave_vel: Vec<f64>,
    /// Rack force (WT001), N.
    pub rack: Vec<f64>,
    /// The drive's torque setpoint at each sample, split into the controller's part and the
    /// PLC's friction compensation at the logged speed, when the drive runs in the loop
    /// ([`Experiment::from_log_with_drive`]); None: WT001 is the input.
    pub drive_sp: Option<Vec<Setpoint>>,
    /// The speed sensor's noise, rpm RMS: how the PLC's compensation is spread about its dead
    /// band when the drive runs in the loop. [`SPEED_NOISE_RPM`], which the rig logs show at
    /// rest (1.3–2.5 rpm, white from sample to sample; their setpoint in follow mode is
    /// eq. 6.1 at the logged, noisy speed, zero inside ±5 rpm, to the last digit: §6.4).
    pub speed_noise_rpm: f64,
    /// Measured outputs (log units) in [`OUT_CHANNELS`] order; None where the log lacks one.
    pub measured: [Option<Vec<f64>>; N_OUT],
    /// Whether the replay keeps the seals' stick position on the measured stroke
    /// ([`StrokeObserver`], where it helps: [`StrokeObserver::useful_for`]); set by
    /// [`Experiment::from_log_with_drive`].
    pub stroke_observer: bool,
    /// Starting equilibrium (at rest), or the values at the first sample (in motion).
    pub setup: RigSetup,
    /// How the replay starts: at rest, or in the motion the first samples show.
    pub start: Start,
}

/// How a replay starts (the module's notes, "Start").
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Start {
    /// The log begins at rest: the equilibrium of its first [`EQUILIBRIUM_S`].
    Rest,
    /// The log begins in motion: the state estimated from its first samples.
    Motion {
        /// Platform heave velocity at the first sample, m/s (up +).
        heave_vel_mps: f64,
        /// Platform heave acceleration, m/s².
        heave_acc_mps2: f64,
        /// Hookload slope, N/s (the crown block's velocity on a compliant string, ks·ż_c);
        /// None when the log has no hookload channel (the block is then taken still).
        hook_rate_n_per_s: Option<f64>,
        /// Hookload at the first sample, N: the string's pretension and, through the block's
        /// balance, the seals' friction; None without a hookload channel (the seals then at
        /// their law's steady state for the stroke rate, the pretension from the balance).
        hook_n: Option<f64>,
    },
    /// The log begins in motion but its first samples cannot tell the state (too few in the
    /// first [`START_FIT_S`], or a value not finite): the rest start, with the reason.
    RestFallback {
        /// Why.
        reason: &'static str,
    },
}

impl Start {
    /// What the plant is told of the motion (None: the rest start).
    pub fn motion(&self) -> Option<Motion> {
        match *self {
            Start::Motion {
                heave_vel_mps,
                heave_acc_mps2,
                hook_rate_n_per_s,
                hook_n,
            } => Some(Motion {
                heave_vel_mps,
                heave_acc_mps2,
                hook_rate_n_per_s: hook_rate_n_per_s.unwrap_or(f64::NAN),
                hook_n: hook_n.unwrap_or(f64::NAN),
                heave_neutral_m: HEAVE_NEUTRAL_M,
            }),
            _ => None,
        }
    }

    /// One line for a user: how the replay of a log started.
    pub fn describe(&self) -> String {
        match self {
            Start::Rest => "starts at rest (the equilibrium of its first 0.3 s)".to_string(),
            Start::Motion {
                heave_vel_mps,
                hook_rate_n_per_s,
                ..
            } => format!(
                "starts in motion (heave rate {:.1} mm/s): state estimated from the first {:.1} s{}",
                heave_vel_mps * 1e3,
                START_FIT_S,
                if hook_rate_n_per_s.is_none() {
                    "; no hookload channel: the crown block taken still, the seals at their steady friction"
                } else {
                    ""
                }
            ),
            Start::RestFallback { reason } => {
                format!("starts in motion, but {reason}: replayed from the rest start, which rings at first")
            }
        }
    }
}

/// How the replay of one log starts, for the outputs of `compare` and `diagnose`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct LogStart {
    /// The log.
    pub log: String,
    /// Its start.
    pub start: Start,
    /// The same in words ([`Start::describe`]).
    pub text: String,
}

/// The start of each experiment's replay.
pub fn log_starts(exps: &[Experiment]) -> Vec<LogStart> {
    exps.iter()
        .map(|e| LogStart {
            log: e.name.clone(),
            start: e.start,
            text: e.start.describe(),
        })
        .collect()
}

/// One line per log whose replay does not start at rest (nothing for a log at rest).
pub fn fmt_starts(f: &mut std::fmt::Formatter<'_>, starts: &[LogStart]) -> std::fmt::Result {
    for s in starts.iter().filter(|s| s.start != Start::Rest) {
        writeln!(f, "{}: {}", s.log, s.text)?;
    }
    Ok(())
}

/// The first samples of a log or a stream, for [`estimate_start`]: PLC instants, the heave
/// command raw and smoothed (value and rate, as the replay's input), and the channels read
/// at the start (log units, `t` the stamps; `hook` None when the log has neither WT002 nor WT003).
pub(crate) struct FirstSamples<'a> {
    pub t: &'a [f64],
    pub t_plc: &'a [f64],
    pub heave_raw: &'a [f64],
    pub heave: &'a [f64],
    pub heave_vel: &'a [f64],
    pub stroke: &'a [f64],
    pub p_air: &'a [f64],
    pub rack: &'a [f64],
    pub hook: Option<&'a [f64]>,
}

/// The replay's start from the first samples (the module's notes, "Start"): the rest
/// equilibrium of the first [`EQUILIBRIUM_S`] when the platform stood still there, else the
/// values at the first sample's PLC cycle and the motion there. Needs [`equilibrium_samples`]
/// of them.
pub(crate) fn estimate_start(f: &FirstSamples) -> (RigSetup, Start) {
    let n0 = equilibrium_samples(f.t);
    let t = f.t_plc;
    let mean = |x: &[f64]| x[..n0].iter().sum::<f64>() / n0 as f64;
    let rest = RigSetup {
        air_pressure_pa: mean(f.p_air) * 1e5,
        stroke_m: mean(f.stroke),
        heave_m: mean(f.heave),
        rack_force_n: mean(f.rack),
        drive_inertia_kg: 0.0,
    };
    let (lo, hi) = f.heave_raw[..n0]
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| (a.min(x), b.max(x)));
    if hi - lo <= REST_SPAN_M || !(hi - lo).is_finite() {
        return (rest, Start::Rest);
    }
    let m = start_window(t);
    if m < START_FIT_MIN_SAMPLES {
        return (
            rest,
            Start::RestFallback {
                reason: "fewer than 5 samples in its first 0.2 s",
            },
        );
    }
    let w = ..m;
    let window_finite = |x: &[f64]| x[w].iter().all(|v| v.is_finite());
    if ![f.heave, f.heave_vel, f.stroke, f.p_air, f.rack]
        .iter()
        .all(|x| window_finite(x))
    {
        return (
            rest,
            Start::RestFallback {
                reason: "a value in its first 0.2 s is not finite",
            },
        );
    }
    // The stroke carried to the first instant by the smooth heave: s + z_p moves only with
    // the crown block (s = s_n + z_c − z_p, docs/rig.md §3).
    let carried: Vec<f64> = (0..m).map(|i| f.stroke[i] + f.heave[i]).collect();
    let (s_plus_z, _) = line_at(&t[w], &carried, t[0]);
    let (p_air, _) = line_at(&t[w], &f.p_air[w], t[0]);
    let (rack, _) = line_at(&t[w], &f.rack[w], t[0]);
    let hook = f.hook.filter(|h| window_finite(h)).map(|h| line_at(&t[w], &h[w], t[0]));
    // The heave's acceleration from a quadratic over the window (its rate is the smoothed
    // input's, the one the replay's first step takes).
    let acc = quadratic_fit(&t[w], &f.heave_raw[w], t[0]).map_or(0.0, |c| 2.0 * c[2]);
    let setup = RigSetup {
        air_pressure_pa: p_air * 1e5,
        stroke_m: s_plus_z - f.heave[0],
        heave_m: f.heave[0],
        rack_force_n: rack,
        drive_inertia_kg: 0.0,
    };
    (
        setup,
        Start::Motion {
            heave_vel_mps: f.heave_vel[0],
            heave_acc_mps2: acc,
            hook_rate_n_per_s: hook.map(|h| h.1),
            hook_n: hook.map(|h| h.0),
        },
    )
}

/// Number of samples a mid-run start reads: those within [`START_FIT_S`] of the first.
pub(crate) fn start_window(t_plc: &[f64]) -> usize {
    t_plc
        .first()
        .map_or(0, |&t0| t_plc.partition_point(|&x| x <= t0 + START_FIT_S + 1e-9))
}

/// Least-squares line through (t, y) evaluated at `at`: (value, slope).
fn line_at(t: &[f64], y: &[f64], at: f64) -> (f64, f64) {
    let n = t.len() as f64;
    let tm = t.iter().map(|x| x - at).sum::<f64>() / n;
    let ym = y.iter().sum::<f64>() / n;
    let (mut sxy, mut sxx) = (0.0, 0.0);
    for (x, v) in t.iter().zip(y) {
        let dx = x - at - tm;
        sxy += dx * (v - ym);
        sxx += dx * dx;
    }
    let b = if sxx > 0.0 { sxy / sxx } else { 0.0 };
    (ym - b * tm, b)
}

/// Least-squares quadratic a + b·x + c·x², x = t − `at`: [a, b, c] (None if singular).
fn quadratic_fit(t: &[f64], y: &[f64], at: f64) -> Option<[f64; 3]> {
    let mut m = [[0.0f64; 3]; 3];
    let mut r = [0.0f64; 3];
    for (x, v) in t.iter().zip(y) {
        let x = x - at;
        let p = [1.0, x, x * x];
        for a in 0..3 {
            r[a] += p[a] * v;
            for b in 0..3 {
                m[a][b] += p[a] * p[b];
            }
        }
    }
    solve3(m, r)
}

impl Experiment {
    /// Prepares a log. Needs heave, rack force, air pressure and stroke.
    pub fn from_log(log: &Log) -> Result<Experiment, LogError> {
        let heave_raw = log.require(ix::HEAVE)?;
        let rack = log.require(ix::RACK)?.to_vec();
        let p_air = log.require(ix::P_AIR)?;
        let stroke = log.require(ix::STROKE)?;
        if log.len() < 10 {
            return Err(LogError {
                file: log.source.clone(),
                line: 0,
                message: format!("{} samples is too short to replay", log.len()),
            });
        }
        let t_plc: Vec<f64> = log.t.iter().map(|&t| plc_instant(t)).collect();
        let (heave, heave_vel) = smooth_quadratic(&t_plc, heave_raw, HEAVE_SMOOTH_HALF_S);
        let (setup, start) = estimate_start(&FirstSamples {
            t: &log.t,
            t_plc: &t_plc,
            heave_raw,
            heave: &heave,
            heave_vel: &heave_vel,
            stroke,
            p_air,
            rack: &rack,
            hook: log.col(ix::HOOK).or(log.col(ix::WOB)),
        });
        let measured = std::array::from_fn(|k| log.col(OUT_CHANNELS[k]).map(|c| c.to_vec()));
        Ok(Experiment {
            name: log.source.clone(),
            t: log.t.clone(),
            t_plc,
            heave,
            heave_vel,
            rack,
            drive_sp: None,
            speed_noise_rpm: SPEED_NOISE_RPM,
            measured,
            stroke_observer: false,
            setup,
            start,
        })
    }

    /// Prepares a log for a replay with the drive in the loop (see the module's notes): the
    /// controller's setpoint from the log's torque setpoint and speed, the drive's inertia on
    /// the stroke, and the [`StrokeObserver`] on the measured stroke. Without both channels (or
    /// with a non-finite value) WT001 stays the input, without the observer.
    pub fn from_log_with_drive(log: &Log) -> Result<Experiment, LogError> {
        let mut exp = Experiment::from_log(log)?;
        if let (Some(sp), Some(rpm)) = (log.col(ix::TORQUE_SP), log.col(ix::SPEED))
            && sp.iter().chain(rpm).all(|x| x.is_finite())
        {
            let d = Drive::new(DriveParams::default(), 0.0);
            let mut split: Vec<Setpoint> = Vec::with_capacity(sp.len());
            for (s, r) in sp.iter().zip(rpm) {
                let prev = split.last().map(|p| p.controller_nm);
                split.push(Setpoint::split(*s, *r, &d, prev));
            }
            exp.drive_sp = Some(split);
            exp.stroke_observer = true;
            exp.setup.drive_inertia_kg = DriveParams::default().reflected_inertia_kg();
        }
        Ok(exp)
    }

    /// Index of the first sample at or after time `t`.
    pub fn index_at(&self, t: f64) -> usize {
        self.t.partition_point(|&x| x < t)
    }

    /// The inputs at sample i.
    pub(crate) fn knot(&self, i: usize) -> Knot {
        Knot {
            t: self.t_plc[i],
            z: self.heave[i],
            zd: self.heave_vel[i],
            rack: self.rack[i],
            sp: self.drive_sp.as_ref().map_or(f64::NAN, |s| s[i].controller_nm),
            comp: self.drive_sp.as_ref().map_or(f64::NAN, |s| s[i].compensation_nm),
        }
    }
}

/// A logged torque setpoint (`drive_torque_sp_Nm`), split as the PLC made it (§6.4): what the
/// controller asked for, and the friction compensation the PLC added from its lookup table at
/// the measured speed (both Nm, at the motor).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Setpoint {
    /// The controller's part, Nm.
    pub controller_nm: f64,
    /// The compensation at the logged speed, Nm.
    pub compensation_nm: f64,
}

impl Setpoint {
    /// Splits a logged setpoint `total_nm` at the logged speed `rpm` with the PLC's table;
    /// `prev_controller_nm`: the controller's part of the sample before, if any.
    ///
    /// The log holds the speed to 0.1 rpm, the PLC looked its table up at the speed itself: a
    /// logged speed within half a digit of the dead band's edge may have had the
    /// compensation on or off. Of the two, the split keeps the one whose controller's part is
    /// nearer the sample before's (the compensation steps by the whole 0.09 Nm, 180 N at the
    /// rack; taking the wrong one would spread a false step of the controller's over the
    /// samples either side).
    pub fn split(total_nm: f64, rpm: f64, table: &Drive, prev_controller_nm: Option<f64>) -> Setpoint {
        let of = |c: f64| Setpoint {
            controller_nm: total_nm - c,
            compensation_nm: c,
        };
        let half_digit = 0.5 * 10f64.powi(-(CHANNELS[ix::SPEED].decimals as i32));
        let db = table.p.deadband_rpm;
        let here = of(table.compensation_nm(rpm));
        match prev_controller_nm {
            Some(prev) if (rpm.abs() - db).abs() <= half_digit + 1e-9 => {
                let beyond = of(table.compensation_nm(rpm.signum() * (db + half_digit)));
                let inside = of(0.0);
                if (beyond.controller_nm - prev).abs() < (inside.controller_nm - prev).abs() {
                    beyond
                } else {
                    inside
                }
            }
            _ => here,
        }
    }
}

/// Number of samples of the starting equilibrium: those of the first [`EQUILIBRIUM_S`], at
/// least [`EQUILIBRIUM_MIN_SAMPLES`] (at most all).
pub(crate) fn equilibrium_samples(t: &[f64]) -> usize {
    t.iter()
        .take_while(|&&x| x < t[0] + EQUILIBRIUM_S)
        .count()
        .max(EQUILIBRIUM_MIN_SAMPLES)
        .min(t.len())
}

/// The inputs a log holds at one sample, placed at its PLC cycle.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Knot {
    /// PLC instant, s.
    pub t: f64,
    /// Smoothed heave, m, and its velocity, m/s.
    pub z: f64,
    pub zd: f64,
    /// WT001, N.
    pub rack: f64,
    /// The controller's torque setpoint, Nm (NaN: WT001 is the input).
    pub sp: f64,
    /// The PLC's compensation at the logged speed, Nm (NaN: WT001 is the input).
    pub comp: f64,
}

/// The model's outputs and some states at the log's timestamps (up to the last one simulated).
#[derive(Debug, Clone, Default)]
pub struct Prediction {
    /// Outputs in [`OUT_CHANNELS`] order, log units.
    pub out: [Vec<f64>; N_OUT],
    /// Stroke rate, m/s.
    pub stroke_rate: Vec<f64>,
    /// Seal friction, N.
    pub friction: Vec<f64>,
    /// Number of samples predicted (prefix of the log).
    pub len: usize,
    /// Whether the simulation blew up (non-finite state); the prediction stops there.
    pub diverged: bool,
    /// The plant's account of it (the state there, the custom term that failed), when it has one.
    pub cause: Option<crate::sim::plant::Diverged>,
}

/// Estimates the part of the rack force the drive model cannot know — the gear friction's
/// slow drift, different in each direction (§6.4) — from WT001: a force per stroke direction
/// (d₊ extending, d₋ retracting, blended by the direction weights of the drive's own friction
/// law), each a first-order filter of time constant [`RACK_OBSERVER_TAU_S`] on the WT001
/// residual while the stroke slides that way faster than [`RACK_OBSERVER_MIN_SPEED_MPS`] —
/// and until that filter's memory is full, the running mean of the residuals seen so far (so
/// the estimate is there after the first slides of the ramp instead of after τ of them).
/// Near reversals the force switches inside the PLC's dead band on the speed sensor's noise,
/// which the log does not hold cycle by cycle: residuals there would kick the estimate.
#[derive(Debug, Clone, Copy)]
pub struct RackObserver {
    pos: f64,
    neg: f64,
    /// Updates of each direction so far.
    n_pos: u32,
    n_neg: u32,
    t_last: f64,
}

/// The [`RackObserver`] learns only while |stroke rate| exceeds this, m/s (≈ 100 rpm at the
/// motor, twenty times the PLC's dead band).
pub const RACK_OBSERVER_MIN_SPEED_MPS: f64 = 0.005;

impl RackObserver {
    /// Both directions at `d0`, N, from time `t0`.
    pub fn new(d0: f64, t0: f64) -> RackObserver {
        RackObserver {
            pos: d0,
            neg: d0,
            n_pos: 0,
            n_neg: 0,
            t_last: t0,
        }
    }

    /// The estimate of the direction the stroke slides in at `stroke_rate_mps` counted as the
    /// mean of `n` residuals already (a mid-run start's estimate from its first samples), so
    /// that the next residual is averaged in, not taken whole; nothing at rates the observer
    /// does not learn at.
    pub fn primed(mut self, stroke_rate_mps: f64, n: u32) -> RackObserver {
        if stroke_rate_mps > RACK_OBSERVER_MIN_SPEED_MPS {
            self.n_pos = n;
        } else if stroke_rate_mps < -RACK_OBSERVER_MIN_SPEED_MPS {
            self.n_neg = n;
        }
        self
    }

    /// Weight of the extending direction at a stroke rate (the drive's smoothing of its
    /// friction over 1 rpm, [`Drive::gear_friction_at`]).
    fn weight(stroke_rate_mps: f64, drive: &DriveParams) -> f64 {
        let rpm = stroke_rate_mps * rpm_per_mps(drive);
        0.5 * (1.0 + rpm / (rpm * rpm + 1.0).sqrt())
    }

    /// The force to add to the drive model's, N.
    pub fn force(&self, stroke_rate_mps: f64, drive: &DriveParams) -> f64 {
        let w = Self::weight(stroke_rate_mps, drive);
        w * self.pos + (1.0 - w) * self.neg
    }

    /// Corrects the estimate with a WT001 residual (measured − model), N, at time `t`.
    pub fn update(&mut self, t: f64, residual_n: f64, stroke_rate_mps: f64) {
        let dt = (t - self.t_last).max(0.0);
        self.t_last = t;
        let g = 1.0 - (-dt / RACK_OBSERVER_TAU_S).exp();
        let (d, n) = if stroke_rate_mps > RACK_OBSERVER_MIN_SPEED_MPS {
            (&mut self.pos, &mut self.n_pos)
        } else if stroke_rate_mps < -RACK_OBSERVER_MIN_SPEED_MPS {
            (&mut self.neg, &mut self.n_neg)
        } else {
            return;
        };
        *n = n.saturating_add(1);
        *d += g.max(1.0 / f64::from(*n)) * residual_n;
    }
}

/// The [`StrokeObserver`] takes the seals as holding while the model's |stroke rate| is below
/// this, m/s: the thesis's Stribeck velocity (vs = 2 mm/s, Table 3.2), below which the seals
/// are in their presliding, breakaway regime.
pub const STROKE_OBSERVER_HOLD_MPS: f64 = 0.002;

/// The [`StrokeObserver`] learns the replay's stroke offset while the model's |stroke rate|
/// exceeds this, m/s: at 5 mm/s the stroke crosses an encoder step (82 µm) in 16 ms, about one
/// log sample, so the readings' quantisation error is spread over the step and averages to
/// zero (at rest it does not: with the noise a quarter of the step, the mean of readings of a
/// still stroke is off by up to 8 µm, and one reading by 17–41 µm RMS).
pub const STROKE_OBSERVER_SLIDE_MPS: f64 = 0.005;

/// Keeps the model's stick position on the measured stroke: while the seals hold,
/// where the stroke sits is set by the forces between the log's samples — inside the PLC's
/// ±5 rpm dead band the drive's compensation switches every 2 ms cycle on the speed sensor's
/// noise (§6.4), the log holds one cycle in seven — and no force pulls a model that stopped
/// elsewhere back: on the rubber hose the replay's seals stuck 60–370 µm off the plant's after
/// slow reversals and stayed there until the next long slide (docs/replay.md, "The stroke observer").
///
/// A scalar Kalman filter on that stick position, from the stroke (GT001) alone:
/// - innovation: the measured stroke less the model's, less the replay's constant stroke
///   offset (the start's equilibrium is the mean of the first 0.3 s of readings, off by up to
///   half an encoder step), which is learnt as the mean innovation while sliding faster than
///   [`STROKE_OBSERVER_SLIDE_MPS`] (then the model's stroke has no memory of where it stuck:
///   LuGre forgets after Fc/σ0 ≈ 0.18 mm of slide);
/// - measurement noise: the encoder's noise floor, r = 20² + 82²/12 µm² (30.9 µm RMS,
///   `sim::sensors::noise_floor`);
/// - process noise: while the model counts as holding, the true stick position may creep at
///   up to [`STROKE_OBSERVER_HOLD_MPS`], so by q = (vs·Δt)² per sample (30 µm over 15 ms);
///   holding starts from one sample's creep (a slide erased the memory). At 15 ms the gain
///   settles at 0.61 and leaves the model's stroke (L·r)^½ ≈ 24 µm from the truth.
///
/// Each correction moves the model along its stuck equilibrium
/// ([`Plant::shift_stuck_stroke`]): the crown block, the bristles, the fluid. On a string as
/// stiff as the steel rod that is not what the stroke can tell: the 24 µm it leaves are
/// ks·24 µm of hookload — 31 N on the rod (1.3e6 N/m), 2 N on the rubber hose (8e4 N/m) — while
/// the steel replay's stroke error with the seals holding is 19 µm RMS on wave 3 (24 N of
/// hookload, ks times it), below one reading's 31 µm: forced on, the observer makes every steel
/// case of `tests/identify_replay.rs` worse (docs/replay.md). So the observer runs only where the
/// hookload it can inject stays below the load cells' noise floor, ks·(L·r)^½ < 4.5 N, i.e.
/// ks below ≈ 1.9e5 N/m ([`StrokeObserver::useful_for`]).
#[derive(Debug, Clone, Copy)]
pub struct StrokeObserver {
    /// Variance of the stick position's estimate, m².
    p: f64,
    /// Whether the seals held at the last sample.
    holding: bool,
    /// The replay's stroke offset (mean innovation while sliding), m, and its sample count.
    offset_m: f64,
    n_offset: u32,
    /// Time of the last sample, s.
    t_last: f64,
}

impl StrokeObserver {
    /// An observer from time `t0`.
    pub fn new(t0: f64) -> StrokeObserver {
        StrokeObserver {
            p: 0.0,
            holding: false,
            offset_m: 0.0,
            n_offset: 0,
            t_last: t0,
        }
    }

    /// The encoder's measurement variance, m².
    fn r() -> f64 {
        noise_floor(ix::STROKE).map_or(f64::NAN, |x| x * x)
    }

    /// Steady-state gain of the filter at a sample interval `dt`: with q = (vs·dt)², the
    /// prior variance solves P² − q·P − q·r = 0 and L = P/(P + r).
    pub fn steady_gain(dt: f64) -> f64 {
        let (q, r) = ((STROKE_OBSERVER_HOLD_MPS * dt).powi(2), Self::r());
        let p = 0.5 * (q + (q * q + 4.0 * q * r).sqrt());
        p / (p + r)
    }

    /// Whether the observer helps on a string of stiffness `ks` (N/m; None: rigid, nothing to
    /// correct): the hookload its residual stroke error makes at the log's nominal 15 ms,
    /// ks·(L·r)^½, is below the load cells' noise floor.
    pub fn useful_for(ks: Option<f64>) -> bool {
        let residual_m = (Self::steady_gain(0.015) * Self::r()).sqrt();
        ks.is_some_and(|k| k * residual_m < noise_floor(ix::HOOK).unwrap_or(0.0))
    }

    /// The stroke correction (m) for a sample at time `t`: the measured stroke less the
    /// model's, `innovation_m`, at the model's stroke rate; 0 unless the seals hold.
    pub fn correction(&mut self, t: f64, innovation_m: f64, stroke_rate_mps: f64) -> f64 {
        let dt = (t - self.t_last).max(0.0);
        self.t_last = t;
        let speed = stroke_rate_mps.abs();
        if speed >= STROKE_OBSERVER_SLIDE_MPS {
            self.n_offset = self.n_offset.saturating_add(1);
            self.offset_m += (innovation_m - self.offset_m) / f64::from(self.n_offset);
        }
        let q = (STROKE_OBSERVER_HOLD_MPS * dt).powi(2);
        if speed >= STROKE_OBSERVER_HOLD_MPS {
            self.holding = false;
            return 0.0;
        }
        self.p = if self.holding { self.p + q } else { q };
        self.holding = true;
        let gain = self.p / (self.p + Self::r());
        self.p *= 1.0 - gain;
        gain * (innovation_m - self.offset_m)
    }
}

/// The model stepping through a log: plant, the drive in the loop when the log has the
/// setpoint, the rack observer. Batch ([`simulate`]) and stream ([`super::stream`]) replays
/// both drive one, so they predict the same samples.
#[derive(Debug, Clone)]
pub(crate) struct Stepper {
    plant: Plant,
    /// The drive, the rack observer and the speed noise the PLC's compensation sees, rpm.
    drive: Option<(Drive, RackObserver, f64)>,
    h: f64,
    t0: f64,
    k: u64,
    /// The knot before the present segment's start (the setpoint of a PLC cycle just before a
    /// sample applies in the step that ends at the sample).
    knot_before: Option<Knot>,
    /// The present segment's start.
    knot_start: Option<Knot>,
    /// Outputs at the previous and the present step's end, and their times.
    pub prev: Outputs,
    pub cur: Outputs,
    pub t_prev: f64,
    pub t_cur: f64,
    /// The model's sensor terms: the prediction is what the channels read, not the truth.
    terms: SensorTerms,
    /// The stroke observer, when the replay keeps the seals' stick position on the measured
    /// stroke.
    stroke_obs: Option<StrokeObserver>,
    /// The plant's inputs of the last step (what a reference trace records).
    pub last_inputs: Inputs,
}

impl Stepper {
    /// The model at its start at time `t0`; `drive`: the log holds the setpoint (the drive
    /// runs in the loop), with the speed sensor's noise, rpm RMS; `motion`: the rig is caught
    /// in motion ([`Start::motion`]), with the samples of the first [`START_FIT_S`] as
    /// (PLC instant s, total torque setpoint Nm — NaN without the drive —, WT001 N).
    pub fn new(
        model: &Model,
        setup: &RigSetup,
        h: f64,
        t0: f64,
        drive: Option<f64>,
        stroke_obs: bool,
        motion: Option<(Motion, &[(f64, f64, f64)])>,
    ) -> Stepper {
        let plant = match &motion {
            Some((m, _)) => Plant::new_in_motion(model, setup, m, h),
            None => Plant::new(model, setup, h),
        };
        let string_ks = plant.string_stiffness();
        let out = *plant.outputs();
        let drive = drive.map(|sigma| {
            // The drift is what the observer estimates; the model's own drive has none.
            let p = DriveParams {
                friction_drift_nm: 0.0,
                ..DriveParams::default()
            };
            let d = Drive::new(p, 0.0);
            // At rest the drive's force is the rack force of the set-up (no friction at v = 0).
            // In motion the observer starts with what WT001 holds beyond the drive's force,
            // averaged over the first samples (each at its logged setpoint, compensation
            // included, and the stroke rate there, v + z̈_s·(t − t0) with z̈_s ≈ −z̈_p): WT001
            // reads the drive's force plus m_d·z̈_p, its inertia's reaction to the stroke
            // acceleration (z̈_c ≈ 0). At a reversal one sample would not do: the logged
            // compensation switches by 180 N there on the speed sensor's noise (§6.4).
            let (d0, n0) = match &motion {
                Some((m, w)) if w.iter().any(|s| s.1.is_finite() && s.2.is_finite()) => {
                    let lim = d.torque_limit_nm();
                    let (mut sum, mut n) = (0.0, 0.0);
                    for &(t, sp, wt001) in w.iter().filter(|s| s.1.is_finite() && s.2.is_finite()) {
                        let v = out.stroke_rate_mps - m.heave_acc_mps2 * (t - t0);
                        let friction = d.gear_friction_at(v * rpm_per_mps(&d.p), t);
                        let force = (d.p.efficiency * sp.clamp(-lim, lim) - friction) * d.p.force_per_torque();
                        sum += wt001 - setup.drive_inertia_kg * m.heave_acc_mps2 - force;
                        n += 1.0;
                    }
                    (sum / n, n as u32)
                }
                _ => (setup.rack_force_n, 0),
            };
            let obs = RackObserver::new(d0, t0).primed(out.stroke_rate_mps, n0);
            (d, obs, sigma)
        });
        Stepper {
            plant,
            drive,
            h,
            t0,
            k: 0,
            knot_before: None,
            knot_start: None,
            prev: out,
            cur: out,
            t_prev: t0,
            t_cur: t0,
            terms: SensorTerms::of(&model.custom),
            stroke_obs: (stroke_obs && StrokeObserver::useful_for(string_ks)).then(|| StrokeObserver::new(t0)),
            last_inputs: Inputs::default(),
        }
    }

    /// Time the next step ends, s.
    pub fn next_t(&self) -> f64 {
        self.t0 + (self.k + 1) as f64 * self.h
    }

    /// One step to [`Stepper::next_t`] with the inputs of the segment from knot `a` to `b`
    /// (a.t ≤ t ≤ b.t); false when the state is no longer finite.
    pub fn step(&mut self, a: &Knot, b: &Knot) -> bool {
        let t = self.next_t();
        self.k += 1;
        let (z, zd) = hermite2(a, b, t);
        let v = self.cur.stroke_rate_mps;
        if self.knot_start.is_none_or(|k| k.t != a.t) {
            self.knot_before = self.knot_start;
            self.knot_start = Some(*a);
        }
        let rack = match &mut self.drive {
            Some((drive, obs, sigma)) => {
                // The drive holds the setpoint of the last PLC cycle before t for the whole
                // cycle (the PLC writes it once per OB34). On the cycle a sample holds, the log
                // gives it whole, the compensation as the PLC looked it up; on the others the
                // controller's part is linear between samples and the compensation is its
                // expectation at the replay's speed over the speed sensor's noise.
                let tc = ((t - 1e-9) / PLC_CYCLE_S).floor() * PLC_CYCLE_S;
                let (ka, kb) = match self.knot_before {
                    Some(before) if tc < a.t - 1e-9 => (before, *a),
                    _ => (*a, *b),
                };
                let (ctrl, comp) = if (tc - ka.t).abs() < 1e-9 && ka.comp.is_finite() {
                    (ka.sp, ka.comp)
                } else {
                    (
                        lin(ka.t, ka.sp, kb.t, kb.sp, tc),
                        expected_compensation(drive, v * rpm_per_mps(&drive.p), *sigma),
                    )
                };
                let p = drive.p;
                drive.step_setpoint(ctrl + comp, v, t, self.h).force_n + obs.force(v, &p)
            }
            // Between log samples WT001 is linear: the sample is the force at its PLC cycle.
            None => lin(a.t, a.rack, b.t, b.rack, t),
        };
        self.last_inputs = Inputs {
            heave_m: z,
            heave_vel_mps: zd,
            rack_force_n: rack,
        };
        self.plant.step(&self.last_inputs);
        self.prev = self.cur;
        self.t_prev = self.t_cur;
        self.cur = *self.plant.outputs();
        self.t_cur = t;
        let c = &self.cur;
        c.hook_n.is_finite() && c.p_fluid_pa.is_finite() && c.stroke_m.is_finite()
    }

    /// Outputs (in [`OUT_CHANNELS`] order), stroke rate and friction at time `t` within the
    /// last step (linear between its ends).
    ///
    /// With sensor terms (custom effects of kind sensor) each mapped channel is what it would
    /// read given that truth; `at` is then called at increasing `t` (a lag's state moves on).
    /// A term that reads a non-finite value makes the prediction NaN there (the replay then
    /// reports divergence).
    pub fn at(&mut self, t: f64) -> ([f64; N_OUT], f64, f64) {
        let w = if self.t_cur > self.t_prev {
            ((t - self.t_prev) / (self.t_cur - self.t_prev)).clamp(0.0, 1.0)
        } else {
            1.0
        };
        let (mut out, rate, friction) = interpolate(&self.prev, &self.cur, w);
        if !self.terms.is_empty() {
            let mut values = [0.0; crate::data::channels::N];
            for (k, &c) in OUT_CHANNELS.iter().enumerate() {
                values[c] = out[k];
            }
            let o = if w < 0.5 { &self.prev } else { &self.cur };
            let mut vars = o.custom_vars(0.0);
            vars[crate::sim::effects::custom::var::T] = t;
            if self.terms.apply(&mut vars, &mut values).is_err() {
                return ([f64::NAN; N_OUT], rate, friction);
            }
            for (k, &c) in OUT_CHANNELS.iter().enumerate() {
                out[k] = values[c];
            }
        }
        (out, rate, friction)
    }

    /// Feeds the measured WT001 and stroke of a sample at time `t` (within the last step) to
    /// the rack observer and the stroke observer.
    pub fn observe(&mut self, t: f64, rack_measured_n: f64, stroke_measured_m: f64) {
        let w = if self.t_cur > self.t_prev {
            ((t - self.t_prev) / (self.t_cur - self.t_prev)).clamp(0.0, 1.0)
        } else {
            1.0
        };
        let model = self.prev.rack_force_n + w * (self.cur.rack_force_n - self.prev.rack_force_n);
        let v = self.cur.stroke_rate_mps;
        if let Some((_, obs, _)) = &mut self.drive
            && rack_measured_n.is_finite()
        {
            obs.update(t, rack_measured_n - model, v);
        }
        if let Some(so) = &mut self.stroke_obs
            && stroke_measured_m.is_finite()
        {
            let s_model = self.prev.stroke_m + w * (self.cur.stroke_m - self.prev.stroke_m);
            let ds = so.correction(t, stroke_measured_m - s_model, v);
            if ds != 0.0 && self.plant.shift_stuck_stroke(ds) {
                self.cur = *self.plant.outputs();
            }
        }
    }
}

/// Simulates `model` on `exp` from its start up to sample index `until` (exclusive), with
/// step `h`.
pub fn simulate(model: &Model, exp: &Experiment, until: usize, h: f64) -> Prediction {
    let until = until.min(exp.t.len());
    let mut pred = Prediction::default();
    for v in pred.out.iter_mut() {
        v.reserve(until);
    }
    if until == 0 {
        return pred;
    }
    let t0 = exp.t_plc[0];
    let drive = exp.drive_sp.is_some().then_some(exp.speed_noise_rpm);
    let window: Vec<(f64, f64, f64)> = (0..start_window(&exp.t_plc))
        .map(|i| {
            let k = exp.knot(i);
            (k.t, k.sp + k.comp, k.rack)
        })
        .collect();
    let motion = exp.start.motion().map(|m| (m, window.as_slice()));
    let mut st = Stepper::new(model, &exp.setup, h, t0, drive, exp.stroke_observer, motion);
    // OUT_CHANNELS[3] is the stroke (GT001), the stroke observer's measurement.
    let stroke_meas = exp.measured[3].as_deref();
    let mut i = 0;
    let mut seg = 0usize;
    // The samples at the first instant are the equilibrium itself.
    while i < until && exp.t_plc[i] <= t0 {
        push(&mut pred, st.at(t0));
        i += 1;
    }
    let n = exp.t.len();
    while i < until {
        // A cancelled fit or diagnosis stops here (`identify::cancel`).
        if st.k % 256 == 0 {
            crate::identify::cancel::check();
        }
        let t = st.next_t();
        while seg + 1 < n && exp.t_plc[seg + 1] <= t {
            seg += 1;
        }
        let (a, b) = (exp.knot(seg), exp.knot((seg + 1).min(n - 1)));
        if !st.step(&a, &b) {
            pred.diverged = true;
            pred.cause = st.plant.check().err();
            break;
        }
        while i < until && exp.t_plc[i] <= t + 1e-9 {
            push(&mut pred, st.at(exp.t_plc[i]));
            st.observe(exp.t_plc[i], exp.rack[i], stroke_meas.map_or(f64::NAN, |s| s[i]));
            i += 1;
        }
    }
    pred.len = pred.out[0].len();
    pred
}

/// Linear interpolation between (ta, ya) and (tb, yb) at t, held outside.
#[inline]
fn lin(ta: f64, ya: f64, tb: f64, yb: f64, t: f64) -> f64 {
    if tb > ta {
        ya + (yb - ya) * ((t - ta) / (tb - ta)).clamp(0.0, 1.0)
    } else {
        yb
    }
}

/// Heave and its velocity at t between two knots (cubic Hermite; held after the last).
#[inline]
fn hermite2(a: &Knot, b: &Knot, t: f64) -> (f64, f64) {
    if b.t <= a.t || t >= b.t {
        return (b.z, b.zd);
    }
    hermite_at(&[a.t, b.t], &[a.z, b.z], &[a.zd, b.zd], 0, t.max(a.t))
}

/// The PLC's friction compensation (§6.4) at the true motor speed `rpm`, averaged over the
/// speed sensor's Gaussian noise of RMS `sigma` (the PLC looks the table up at the measured
/// speed every cycle; the log holds one cycle in seven): the table's value at |rpm| times the
/// probability that the measured speed lies beyond the dead band on either side, Nm.
pub fn expected_compensation(drive: &Drive, rpm: f64, sigma: f64) -> f64 {
    let db = drive.p.deadband_rpm;
    let p_pos = 0.5 * erfc((db - rpm) / (sigma * std::f64::consts::SQRT_2));
    let p_neg = 0.5 * erfc((db + rpm) / (sigma * std::f64::consts::SQRT_2));
    // The table beyond the dead band at the true speed's magnitude (its slope is 5e-5 Nm/rpm).
    let r = rpm.abs().max(db + 1e-9);
    let plus = drive.compensation_nm(r);
    let minus = -drive.compensation_nm(-r);
    p_pos * plus - p_neg * minus
}

/// Complementary error function (Numerical Recipes' erfcc, fractional error < 1.2e-7).
fn erfc(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let r = t
        * (-z * z - 1.265_512_23
            + t * (1.000_023_68
                + t * (0.374_091_96
                    + t * (0.096_784_18
                        + t * (-0.186_288_06
                            + t * (0.278_868_07
                                + t * (-1.135_203_98
                                    + t * (1.488_515_87 + t * (-0.822_152_23 + t * 0.170_872_77)))))))))
            .exp();
    if x >= 0.0 { r } else { 2.0 - r }
}

/// Local quadratic least-squares fits over ±`half_s` seconds (Savitzky–Golay on an irregular
/// grid): smoothed values and derivatives. The logged heave command carries 10 µm steps (five
/// decimals), which as finite differences over 15 ms are ±0.7 mm/s of velocity noise — a
/// third of the seals' Stribeck velocity; the platform's motion itself is smooth.
pub fn smooth_quadratic(t: &[f64], y: &[f64], half_s: f64) -> (Vec<f64>, Vec<f64>) {
    let n = t.len();
    let mut ys = vec![0.0; n];
    let mut ds = vec![0.0; n];
    let (mut lo, mut hi) = (0usize, 0usize);
    for i in 0..n {
        while t[lo] < t[i] - half_s {
            lo += 1;
        }
        while hi + 1 < n && t[hi + 1] <= t[i] + half_s {
            hi += 1;
        }
        (ys[i], ds[i]) = quadratic_at(t, y, i, lo, hi);
    }
    (ys, ds)
}

/// Value and derivative at sample `i` of the least-squares quadratic through samples
/// `lo..=hi`; with fewer than 4 samples (or a singular fit), the sample itself and the
/// central difference of its neighbours.
pub(crate) fn quadratic_at(t: &[f64], y: &[f64], i: usize, lo: usize, hi: usize) -> (f64, f64) {
    let n = t.len();
    // Normal equations of y ≈ a + b·x + c·x², x = t − t_i.
    let mut m = [[0.0f64; 3]; 3];
    let mut r = [0.0f64; 3];
    for j in lo..=hi {
        let x = t[j] - t[i];
        let p = [1.0, x, x * x];
        for a in 0..3 {
            r[a] += p[a] * y[j];
            for b in 0..3 {
                m[a][b] += p[a] * p[b];
            }
        }
    }
    match solve3(m, r) {
        Some(c) if hi - lo >= 3 => (c[0], c[1]),
        _ => {
            let (a, b) = (i.saturating_sub(1), (i + 1).min(n - 1));
            let d = if t[b] > t[a] {
                (y[b] - y[a]) / (t[b] - t[a])
            } else {
                0.0
            };
            (y[i], d)
        }
    }
}

fn solve3(m: [[f64; 3]; 3], r: [f64; 3]) -> Option<[f64; 3]> {
    let det = |a: [[f64; 3]; 3]| {
        a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1]) - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
            + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0])
    };
    let d = det(m);
    if d.abs() < 1e-300 {
        return None;
    }
    let mut out = [0.0; 3];
    for (k, o) in out.iter_mut().enumerate() {
        let mut a = m;
        for row in 0..3 {
            a[row][k] = r[row];
        }
        *o = det(a) / d;
    }
    Some(out)
}

/// Cubic Hermite interpolation of (t, y, dy/dt) at `x` in the segment starting at sample
/// `seg` (t[seg] ≤ x): value and derivative, held after the last sample.
#[inline]
pub fn hermite_at(t: &[f64], y: &[f64], d: &[f64], seg: usize, x: f64) -> (f64, f64) {
    let n = t.len();
    if n == 0 {
        return (0.0, 0.0);
    }
    if seg + 1 >= n || x >= t[n - 1] {
        return (y[n - 1], 0.0);
    }
    let i = seg + 1;
    let (t0, t1) = (t[i - 1], t[i]);
    let hh = t1 - t0;
    if hh <= 0.0 {
        return (y[i], d[i]);
    }
    let s = (x - t0) / hh;
    let (s2, s3) = (s * s, s * s * s);
    let h00 = 2.0 * s3 - 3.0 * s2 + 1.0;
    let h10 = s3 - 2.0 * s2 + s;
    let h01 = -2.0 * s3 + 3.0 * s2;
    let h11 = s3 - s2;
    let v = h00 * y[i - 1] + h10 * hh * d[i - 1] + h01 * y[i] + h11 * hh * d[i];
    let dv = ((6.0 * s2 - 6.0 * s) * y[i - 1]
        + (3.0 * s2 - 4.0 * s + 1.0) * hh * d[i - 1]
        + (-6.0 * s2 + 6.0 * s) * y[i]
        + (3.0 * s2 - 2.0 * s) * hh * d[i])
        / hh;
    (v, dv)
}

/// The model's outputs in [`OUT_CHANNELS`] order (log units), stroke rate and friction,
/// interpolated a fraction `w` of the way from outputs `a` to `b`.
pub(crate) fn interpolate(a: &Outputs, b: &Outputs, w: f64) -> ([f64; N_OUT], f64, f64) {
    let l = |x: f64, y: f64| x + w * (y - x);
    (
        [
            l(a.hook_n, b.hook_n),
            l(a.p_air_pa, b.p_air_pa) * 1e-5,
            l(a.p_fluid_pa, b.p_fluid_pa) * 1e-5,
            l(a.stroke_m, b.stroke_m),
            l(a.wob_n, b.wob_n),
        ],
        l(a.stroke_rate_mps, b.stroke_rate_mps),
        l(a.friction_n, b.friction_n),
    )
}

fn push(pred: &mut Prediction, (out, rate, friction): ([f64; N_OUT], f64, f64)) {
    for (v, x) in pred.out.iter_mut().zip(out) {
        v.push(x);
    }
    pred.stroke_rate.push(rate);
    pred.friction.push(friction);
}
