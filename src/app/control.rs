//! Where a controller plugs into the live twin.
//!
//! The simulation thread calls [`Controller::cycle`] once per PLC cycle (OB34, 2 ms) with the
//! *measured* sample (the rig-log channels as the PLC reads them: WT002, GT001, MRU, …) and holds
//! the torque setpoint it returns until the next cycle, exactly as `headless::run` does with the
//! follow mode. A [`ControllerFactory`] turns the HMI's [`ControlSettings`] into a controller; the
//! default one, [`PlcControllers`], builds the PLC program of `crate::control` (every mode:
//! follow, fb, ff, ffb, mpc, adaptive, scheduled) from the mode, setpoint, gains, filter and
//! friction estimator the operator set, the rest as a scene file's defaults — the same program
//! `crowntwin run` runs.

use crate::control::safety::Alarm;
use crate::control::{ControllerSection, Design, Measurements, Mode, Plc};
use crate::data::channels::Sample;
use crate::sim::drive::DriveParams;
use crate::sim::model::Model;
use std::sync::Arc;

/// The HMI's control settings (what the operator sets on the left panel).
#[derive(Debug, Clone, PartialEq)]
pub struct ControlSettings {
    /// Mode id (`follow`, `fb`, `ff`, `ffb`, `mpc`, …).
    pub mode: String,
    /// Hookload setpoint, N.
    pub setpoint_n: f64,
    /// PI gain P, N/N.
    pub p: f64,
    /// PI integral time Ti, s.
    pub ti_s: f64,
    /// Whether the hookload feedback runs through the Chebyshev filter (§6.4: type I, 2 poles,
    /// 1 % ripple, 5 Hz, at 20 ms).
    pub filter: bool,
    /// The friction estimator of the feed-forward (FB3002, LuGre, eq. 3.37–3.39).
    pub estimator: FrictionEstimator,
}

impl Default for ControlSettings {
    /// Follow mode; the rig's steel-string gains (§7.2: P = 0.4, Ti = 100 ms), the thesis's
    /// simulation setpoint 2.6 kN, the filter on.
    fn default() -> Self {
        ControlSettings {
            mode: "follow".into(),
            setpoint_n: 2600.0,
            p: 0.4,
            ti_s: 0.1,
            filter: true,
            estimator: FrictionEstimator::default(),
        }
    }
}

/// Parameters of the LuGre friction estimator used by the feed-forward.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrictionEstimator {
    /// Bristle stiffness σ0, N/m.
    pub sigma0: f64,
    /// Bristle damping σ1, N·s/m.
    pub sigma1: f64,
    /// Viscous coefficient σ2, N·s/m (the thesis tuned 1500).
    pub sigma2: f64,
    /// Coulomb level Fc, N.
    pub fc_n: f64,
    /// Static (breakaway) level Fs, N.
    pub fs_n: f64,
    /// Stribeck velocity vs, m/s.
    pub vs_mps: f64,
}

impl Default for FrictionEstimator {
    /// The thesis model's seal friction with σ2 = 1500 (the control module's defaults).
    fn default() -> Self {
        FrictionEstimator {
            sigma0: 1.5e6,
            sigma1: 2.0e3,
            sigma2: 1500.0,
            fc_n: 265.0,
            fs_n: 295.0,
            vs_mps: 0.002,
        }
    }
}

/// What a controller produced in one PLC cycle.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ControllerOutput {
    /// Motor torque setpoint without the drive's own friction compensation (the drive adds
    /// that, [`crate::sim::drive::Drive::step`]), Nm.
    pub torque_sp_nm: f64,
    /// Hookload setpoint in force now, N (None in follow).
    pub setpoint_n: Option<f64>,
    /// Filtered hookload the feedback sees, N.
    pub hook_filtered_n: Option<f64>,
    /// Whether a limit clipped the controller's command.
    pub saturated: bool,
    /// An alarm the controller raised in this cycle (it dropped to follow).
    pub alarm: Option<Alarm>,
}

/// A controller: one call per PLC cycle with the measured sample.
pub trait Controller: Send {
    /// The mode id it implements.
    fn id(&self) -> &str;
    /// One OB34 cycle.
    fn cycle(&mut self, measured: &Sample) -> ControllerOutput;
}

/// What the controller is built against: its design model, the drive, the drill-string preset.
#[derive(Debug, Clone)]
pub struct ControllerContext {
    /// The model of the rig the controller may use for its design.
    pub model: Model,
    /// The drive's parameters (torque per rack force, limits).
    pub drive: DriveParams,
    /// Drill-string stiffness and damping of the preset, if one is set.
    pub string: Option<(f64, f64)>,
    /// PLC cycle, s.
    pub cycle_s: f64,
}

/// A mode as the HMI lists it.
#[derive(Debug, Clone, PartialEq)]
pub struct ModeInfo {
    /// Id (`follow`, `fb`, …).
    pub id: String,
    /// One-line description.
    pub label: String,
    /// Whether this build can run it (false: shown greyed out with the reason).
    pub available: bool,
    /// Why not, when not available.
    pub unavailable_reason: String,
    /// Whether the mode reads the hookload setpoint.
    pub uses_setpoint: bool,
    /// Whether it has a PI (P, Ti, filter).
    pub uses_feedback: bool,
    /// Whether it has a friction feed-forward (estimator parameters).
    pub uses_feed_forward: bool,
}

/// Builds controllers from settings.
pub trait ControllerFactory: Send + Sync {
    /// The modes, in the order the HMI lists them.
    fn modes(&self) -> Vec<ModeInfo>;
    /// A controller for the settings, or why not.
    fn build(&self, settings: &ControlSettings, ctx: &ControllerContext) -> Result<Box<dyn Controller>, String>;
}

/// Follow (passive) mode: constant-tension setpoint 0, the drive only cancels its own friction
/// (RIG.md §4). The torque setpoint is zero; the drive adds its friction compensation.
#[derive(Debug, Clone, Default)]
pub struct Follow;

impl Controller for Follow {
    fn id(&self) -> &str {
        "follow"
    }
    fn cycle(&mut self, _measured: &Sample) -> ControllerOutput {
        ControllerOutput::default()
    }
}

/// The PLC program of `crate::control` as the live twin's controller: every mode.
#[derive(Debug, Clone, Default)]
pub struct PlcControllers;

fn mode(id: &str, label: &str, sp: bool, fb: bool, ff: bool) -> ModeInfo {
    ModeInfo {
        id: id.into(),
        label: label.into(),
        available: true,
        unavailable_reason: String::new(),
        uses_setpoint: sp,
        uses_feedback: fb,
        uses_feed_forward: ff,
    }
}

/// The modes of the thesis and of the control issue, in HMI order.
pub fn thesis_modes() -> Vec<ModeInfo> {
    vec![
        mode(
            "follow",
            "follow (passive: the drive cancels its own friction)",
            false,
            false,
            false,
        ),
        mode("fb", "fb (PI on the filtered hookload)", true, true, false),
        mode("ff", "ff (friction feed-forward)", false, false, true),
        mode("ffb", "ffb (feed-forward + PI)", true, true, true),
        mode("mpc", "mpc (nonlinear MPC)", true, false, false),
        mode("adaptive", "adaptive (online friction + PI)", true, true, true),
        mode("scheduled", "scheduled (PI scheduled on stiffness)", true, true, true),
    ]
}

impl ControllerFactory for PlcControllers {
    fn modes(&self) -> Vec<ModeInfo> {
        thesis_modes()
    }
    fn build(&self, s: &ControlSettings, ctx: &ControllerContext) -> Result<Box<dyn Controller>, String> {
        let mode = [
            Mode::Follow,
            Mode::Fb,
            Mode::Ff,
            Mode::Ffb,
            Mode::Mpc,
            Mode::Adaptive,
            Mode::Scheduled,
        ]
        .into_iter()
        .find(|m| m.as_str() == s.mode)
        .ok_or_else(|| format!("unknown mode '{}'", s.mode))?;
        let mut cfg = ControllerSection {
            mode,
            p: s.p,
            ti_s: s.ti_s,
            cycle_s: ctx.cycle_s,
            filter: if s.filter {
                crate::control::config::FilterKind::Chebyshev
            } else {
                crate::control::config::FilterKind::None
            },
            ..ControllerSection::default()
        };
        if cfg.has_feedback() || mode == Mode::Mpc {
            cfg.setpoint_n = Some(s.setpoint_n);
        }
        let e = &s.estimator;
        cfg.lugre.sigma0 = e.sigma0;
        cfg.lugre.sigma1 = e.sigma1;
        cfg.lugre.sigma2 = e.sigma2;
        cfg.lugre.fc = e.fc_n;
        cfg.lugre.fs = e.fs_n;
        cfg.lugre.vs = e.vs_mps;
        let design = Design {
            model: ctx.model.clone(),
            drive: ctx.drive,
            scene_string: ctx.string,
        };
        let plc = Plc::new(&cfg, &design).map_err(|e| e.to_string())?;
        Ok(Box::new(PlcController {
            id: plc.id().to_string(),
            feedback: cfg.has_feedback(),
            plc,
        }))
    }
}

/// A [`Plc`] behind the live twin's [`Controller`] interface.
struct PlcController {
    plc: Plc,
    id: String,
    feedback: bool,
}

impl Controller for PlcController {
    fn id(&self) -> &str {
        &self.id
    }
    fn cycle(&mut self, measured: &Sample) -> ControllerOutput {
        let out = self.plc.cycle(&Measurements::from_sample(measured));
        ControllerOutput {
            torque_sp_nm: out.torque_sp_nm,
            setpoint_n: out.setpoint_n.is_finite().then_some(out.setpoint_n),
            hook_filtered_n: (self.feedback && out.hook_filtered_n.is_finite()).then_some(out.hook_filtered_n),
            saturated: out.saturated,
            alarm: out.alarm,
        }
    }
}

/// The default factory, shared.
pub fn builtin() -> Arc<dyn ControllerFactory> {
    Arc::new(PlcControllers)
}
