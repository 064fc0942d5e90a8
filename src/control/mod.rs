//! Controllers, filters and the PLC's scan scheduling (thesis §4.2–4.4, §6.4; docs/rig.md §4).
//! Pure and deterministic: no GUI, no clocks; the caller owns the loop and calls
//! [`plc::Plc::cycle`] once per OB34 cycle with the *measured* channels, and holds the torque
//! setpoint it returns until the next cycle (zero-order hold).
//!
//! - [`chebyshev`]: the hookload filter of §6.4, designed from its numbers.
//! - [`pi`]: FB3041, the discrete PI of eq. 4.1 with anti-windup.
//! - [`friction`]: FB3002, the friction feed-forward (velocity gain, Stribeck eq. 3.19, LuGre
//!   eq. 3.37–3.39) and its adaptive successor (RLS on the LuGre level).
//! - [`velocity`]: stroke-rate sources: MRU, encoder derivative, fused.
//! - [`schedule`]: feedback gains scheduled on the drill string's stiffness.
//! - [`mpc`]: nonlinear MPC with a real-time iteration.
//! - [`safety`]: limits, stroke-end guard, instability detector.
//! - [`plc`]: OB34 and the filter task, the modes, the force → torque output.
//! - [`tune`]: tuning the friction estimator on a passive log, as §7.2 did on the rig.
//! - [`config`]: the scene file's `[controller]` section.
//!
//! Sign conventions (docs/rig.md §3): rack force up + (it stretches the string: + hookload), stroke
//! rate extending +, hookload error e = setpoint − WT002.

#![warn(missing_docs)]

pub mod chebyshev;
pub mod config;
pub mod friction;
pub mod mpc;
pub mod pi;
pub mod plc;
pub mod safety;
pub mod schedule;
pub mod tune;
pub mod velocity;

pub use config::ControllerSection;
pub use plc::{Plc, PlcOutput};

use crate::data::channels::{Sample, ix};
use serde::{Deserialize, Serialize};

/// Control modes (the rig logs' `control_mode`, and the controllers beyond the thesis).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// Passive: constant-tension setpoint 0, the drive only cancels its own friction.
    Follow,
    /// PI feedback on the filtered hookload only.
    Fb,
    /// Friction feed-forward only.
    Ff,
    /// Feed-forward and feedback combined (Table 7.2's "active").
    Ffb,
    /// Nonlinear MPC (real-time iteration) on the reduced model with LuGre friction.
    Mpc,
    /// Feed-forward with friction re-estimated online, plus the PI.
    Adaptive,
    /// LuGre feed-forward plus a PI scheduled on the identified drill-string stiffness.
    Scheduled,
}

impl Mode {
    /// Every mode, in the order the HMI lists them.
    pub const ALL: [Mode; 7] = [
        Mode::Follow,
        Mode::Fb,
        Mode::Ff,
        Mode::Ffb,
        Mode::Mpc,
        Mode::Adaptive,
        Mode::Scheduled,
    ];

    /// One line for the HMI.
    pub fn label(self) -> &'static str {
        match self {
            Mode::Follow => "follow (passive: the drive cancels its own friction)",
            Mode::Fb => "fb (PI on the filtered hookload)",
            Mode::Ff => "ff (friction feed-forward)",
            Mode::Ffb => "ffb (feed-forward + PI)",
            Mode::Mpc => "mpc (nonlinear MPC)",
            Mode::Adaptive => "adaptive (online friction + PI)",
            Mode::Scheduled => "scheduled (PI scheduled on stiffness)",
        }
    }

    /// Whether the mode closes a hookload loop on a setpoint.
    pub fn uses_setpoint(self) -> bool {
        !matches!(self, Mode::Follow | Mode::Ff)
    }

    /// Whether the mode has a PI (P, Ti, the hookload filter).
    pub fn uses_feedback(self) -> bool {
        matches!(self, Mode::Fb | Mode::Ffb | Mode::Adaptive | Mode::Scheduled)
    }

    /// Whether the mode has a friction feed-forward (the estimator's parameters).
    pub fn uses_feed_forward(self) -> bool {
        matches!(self, Mode::Ff | Mode::Ffb | Mode::Adaptive | Mode::Scheduled)
    }

    /// The spelling in scene files and logs.
    pub fn as_str(self) -> &'static str {
        match self {
            Mode::Follow => "follow",
            Mode::Fb => "fb",
            Mode::Ff => "ff",
            Mode::Ffb => "ffb",
            Mode::Mpc => "mpc",
            Mode::Adaptive => "adaptive",
            Mode::Scheduled => "scheduled",
        }
    }
}

/// Errors building a controller.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ControlError {
    /// A setting is out of range or missing.
    #[error("controller.{field}: {message}")]
    Config {
        /// The setting.
        field: String,
        /// What is wrong.
        message: String,
    },
    /// The filter specification is wrong.
    #[error(transparent)]
    Filter(#[from] chebyshev::FilterError),
}

/// The channels the PLC reads in one OB34 cycle (SI units, gauge pressures).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Measurements {
    /// PLC time, s.
    pub t_s: f64,
    /// WT002 hookload, N.
    pub hook_n: f64,
    /// WT001 rack force, N.
    pub rack_n: f64,
    /// GT001 stroke, m.
    pub stroke_m: f64,
    /// MRU heave, m.
    pub mru_heave_m: f64,
    /// MRU heave velocity, m/s (up +).
    pub mru_vel_mps: f64,
    /// PT001 air pressure, Pa.
    pub p_air_pa: f64,
    /// PT002 fluid pressure, Pa.
    pub p_fluid_pa: f64,
    /// Drive speed, rpm.
    pub motor_rpm: f64,
}

impl Measurements {
    /// From one sample of the rig-log channels (log units: bar → Pa).
    pub fn from_sample(s: &Sample) -> Measurements {
        Measurements {
            t_s: s.t_s,
            hook_n: s.v[ix::HOOK],
            rack_n: s.v[ix::RACK],
            stroke_m: s.v[ix::STROKE],
            mru_heave_m: s.v[ix::MRU_HEAVE],
            mru_vel_mps: s.v[ix::MRU_VEL],
            p_air_pa: s.v[ix::P_AIR] * 1e5,
            p_fluid_pa: s.v[ix::P_FLUID] * 1e5,
            motor_rpm: s.v[ix::SPEED],
        }
    }
}

/// What the controller was designed with: its own model of the rig (not the plant it runs on,
/// §4.4), the drive, and what the scene tells about the set-up.
#[derive(Debug, Clone)]
pub struct Design {
    /// The design model.
    pub model: crate::sim::model::Model,
    /// The drive's parameters (gear, pinion, efficiency, limits).
    pub drive: crate::sim::drive::DriveParams,
    /// Drill-string stiffness and damping of the scene's preset, if it names one.
    pub scene_string: Option<(f64, f64)>,
}
