//! The `[controller]` section of a scene file.
//!
//! ```toml
//! [controller]
//! mode = "ffb"                 # follow | fb | ff | ffb | mpc | adaptive | scheduled
//! setpoint_N = 1860.0          # hookload setpoint (fb, ffb, mpc, adaptive, scheduled)
//! P = 0.4                      # PI gain, N of rack force per N of hookload error (eq. 4.1)
//! Ti_s = 0.1                   # integral time, s
//! feed_forward = "lugre"       # none | velocity | stribeck | lugre | adaptive
//! velocity_source = "mru"      # mru | encoder | fused
//! filter = "chebyshev"         # chebyshev | none (on WT002, every filter_every cycles)
//! [controller.lugre]
//! sigma2 = 1500.0
//! ```
//! The older `[control] mode = "follow"` spelling is read as the same section.

use super::chebyshev::ChebyshevSpec;
use super::friction::{AdaptiveParams, FeedForwardKind, LugreParams, StribeckParams, VelocityGainParams};
use super::mpc::MpcParams;
use super::pi::AntiWindup;
use super::safety::SafetyParams;
use super::schedule::ScheduleParams;
use super::velocity::{VelocityParams, VelocitySource};
use super::{ControlError, Mode};
use serde::{Deserialize, Serialize};

/// The hookload filter in the feedback path.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum FilterKind {
    /// The Chebyshev type I low-pass of §6.4, run every `filter_every` PLC cycles.
    #[default]
    Chebyshev,
    /// Raw WT002 every cycle.
    None,
}

/// `[controller]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerSection {
    /// Mode.
    pub mode: Mode,
    /// Hookload setpoint, N.
    #[serde(rename = "setpoint_N", default)]
    pub setpoint_n: Option<f64>,
    /// PI gain P (N/N).
    #[serde(rename = "P", default = "default_p")]
    pub p: f64,
    /// PI integral time Ti, s.
    #[serde(rename = "Ti_s", default = "default_ti")]
    pub ti_s: f64,
    /// OB34 cycle, s.
    #[serde(default = "default_cycle")]
    pub cycle_s: f64,
    /// The filter task runs every this many OB34 cycles (10 × 2 ms = 20 ms).
    #[serde(default = "default_filter_every")]
    pub filter_every: u32,
    /// Feedback filter.
    #[serde(default)]
    pub filter: FilterKind,
    /// Chebyshev design numbers.
    #[serde(default)]
    pub chebyshev: ChebyshevSpec,
    /// Feed-forward; by default LuGre in the modes that have one.
    #[serde(default)]
    pub feed_forward: Option<FeedForwardKind>,
    /// Velocity for the feed-forward.
    #[serde(default)]
    pub velocity_source: VelocitySource,
    /// Velocity estimator settings.
    #[serde(default)]
    pub velocity: VelocityParams,
    /// Anti-windup.
    #[serde(default)]
    pub anti_windup: AntiWindup,
    /// Back-calculation tracking time, s.
    #[serde(default = "default_tt")]
    pub tt_s: f64,
    /// Ramp of the setpoint from the hookload at engagement, s.
    #[serde(default = "default_sp_ramp")]
    pub setpoint_ramp_s: f64,
    /// LuGre estimator.
    #[serde(default)]
    pub lugre: LugreParams,
    /// Stribeck map.
    #[serde(default)]
    pub stribeck: StribeckParams,
    /// Velocity gain.
    #[serde(default)]
    pub velocity_gain: VelocityGainParams,
    /// Adaptive feed-forward.
    #[serde(default)]
    pub adaptive: AdaptiveParams,
    /// Stiffness-scheduled gains.
    #[serde(default)]
    pub schedule: ScheduleParams,
    /// Nonlinear MPC.
    #[serde(default)]
    pub mpc: MpcParams,
    /// Limits, stroke guard, instability detector.
    #[serde(default)]
    pub safety: SafetyParams,
    /// The model the controller was designed with (relative to the scene file, or `thesis`);
    /// the plant's own model when absent. Model-based controllers (mpc, adaptive) read their
    /// masses, areas and friction shape from it.
    #[serde(default)]
    pub design_model: Option<String>,
    /// Whether the controller may read the drill string's stiffness from the scene (the
    /// `scheduled` controller identifies it online otherwise).
    #[serde(default)]
    pub stiffness_from_scene: bool,
}

fn default_p() -> f64 {
    0.4
}
fn default_ti() -> f64 {
    0.1
}
fn default_cycle() -> f64 {
    0.002
}
fn default_filter_every() -> u32 {
    10
}
fn default_tt() -> f64 {
    0.05
}
fn default_sp_ramp() -> f64 {
    5.0
}

impl Default for ControllerSection {
    fn default() -> Self {
        ControllerSection {
            mode: Mode::Follow,
            setpoint_n: None,
            p: default_p(),
            ti_s: default_ti(),
            cycle_s: default_cycle(),
            filter_every: default_filter_every(),
            filter: FilterKind::default(),
            chebyshev: ChebyshevSpec::default(),
            feed_forward: None,
            velocity_source: VelocitySource::default(),
            velocity: VelocityParams::default(),
            anti_windup: AntiWindup::default(),
            tt_s: default_tt(),
            setpoint_ramp_s: default_sp_ramp(),
            lugre: LugreParams::default(),
            stribeck: StribeckParams::default(),
            velocity_gain: VelocityGainParams::default(),
            adaptive: AdaptiveParams::default(),
            schedule: ScheduleParams::default(),
            mpc: MpcParams::default(),
            safety: SafetyParams::default(),
            design_model: None,
            stiffness_from_scene: false,
        }
    }
}

impl ControllerSection {
    /// The feed-forward this section runs: the explicit one, or the mode's default.
    pub fn feed_forward_kind(&self) -> FeedForwardKind {
        match (self.mode, self.feed_forward) {
            (Mode::Follow | Mode::Fb, _) => FeedForwardKind::None,
            (Mode::Adaptive, None) => FeedForwardKind::Adaptive,
            (_, Some(k)) => k,
            (_, None) => FeedForwardKind::Lugre,
        }
    }

    /// Whether the mode closes a hookload loop (needs a setpoint).
    pub fn has_feedback(&self) -> bool {
        matches!(
            self.mode,
            Mode::Fb | Mode::Ffb | Mode::Mpc | Mode::Adaptive | Mode::Scheduled
        )
    }

    /// The controller's id as the run summary reports it: the mode, and for the modes with a
    /// feed-forward its kind and velocity source (`ffb+lugre@mru`).
    pub fn id(&self) -> String {
        let ff = self.feed_forward_kind();
        let base = self.mode.as_str().to_string();
        if ff == FeedForwardKind::None || matches!(self.mode, Mode::Follow) {
            base
        } else {
            format!("{base}+{}@{}", ff.as_str(), self.velocity_source.as_str())
        }
    }

    /// Checks the numbers.
    pub fn validate(&self) -> Result<(), ControlError> {
        let bad = |field: &str, msg: String| {
            Err(ControlError::Config {
                field: field.to_string(),
                message: msg,
            })
        };
        if self.has_feedback() {
            match self.setpoint_n {
                Some(sp) if sp.is_finite() && (0.0..=5000.0).contains(&sp) => {}
                Some(sp) => {
                    return bad("setpoint_N", format!("{sp} is outside the load cell's 0..5000 N"));
                }
                None => {
                    return bad(
                        "setpoint_N",
                        format!("mode '{}' needs a hookload setpoint", self.mode.as_str()),
                    );
                }
            }
        }
        if !(self.p.is_finite() && self.p >= 0.0 && self.p <= 100.0) {
            return bad("P", format!("{} must be in [0, 100]", self.p));
        }
        if !(self.ti_s.is_finite() && self.ti_s >= 0.0) {
            return bad("Ti_s", format!("{} must be ≥ 0 (0 = no integral action)", self.ti_s));
        }
        if !(self.cycle_s >= 1e-4 && self.cycle_s <= 0.05) {
            return bad("cycle_s", format!("{} must be in [0.1 ms, 50 ms]", self.cycle_s));
        }
        if !(1..=1000).contains(&self.filter_every) {
            return bad("filter_every", format!("{} must be 1..1000 cycles", self.filter_every));
        }
        if !(self.setpoint_ramp_s >= 0.0 && self.setpoint_ramp_s.is_finite()) {
            return bad("setpoint_ramp_s", format!("{} must be ≥ 0", self.setpoint_ramp_s));
        }
        let s = &self.safety;
        if !(s.force_limit_n > 0.0 && s.rate_limit_n_per_s > 0.0 && s.stroke_min_m < s.stroke_max_m) {
            return bad(
                "safety",
                "force and rate limits must be positive and stroke_min_m < stroke_max_m".into(),
            );
        }
        let l = &self.lugre;
        if !(l.sigma0 > 0.0 && l.fc > 0.0 && l.fs >= l.fc && l.vs > 0.0) {
            return bad("lugre", "need sigma0 > 0, fc > 0, fs ≥ fc, vs > 0".into());
        }
        if self.mode == Mode::Mpc {
            self.mpc.validate()?;
        }
        if self.filter == FilterKind::Chebyshev {
            // The filter must be realisable at the filter task's rate (cutoff below Nyquist).
            super::chebyshev::Chebyshev::design(self.chebyshev, 1.0 / (self.cycle_s * self.filter_every as f64))?;
        }
        let a = &self.adaptive;
        if !(a.forgetting > 0.9 && a.forgetting <= 1.0 && a.lowpass_hz > 0.0 && a.fc_min < a.fc_max) {
            return bad(
                "adaptive",
                "need 0.9 < forgetting ≤ 1, lowpass_hz > 0, fc_min < fc_max".into(),
            );
        }
        let sc = &self.schedule;
        if !(sc.ms_max > 1.0
            && sc.p_max > 0.0
            && sc.ti_min_s > 0.0
            && sc.ti_min_s < sc.ti_max_s
            && sc.robust_band >= 1.0)
        {
            return bad(
                "schedule",
                "need ms_max > 1, p_max > 0, 0 < ti_min_s < ti_max_s, robust_band ≥ 1".into(),
            );
        }
        Ok(())
    }
}
