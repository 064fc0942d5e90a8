//! Co-simulation of the reduced plant behind an FMI 2.0 interface: the variables an importer
//! sees (inputs, outputs, parameters with units and bounds), the plant stepped at its fixed
//! internal step between the importer's communication points, `modelDescription.xml`, the
//! `.fmu` archive, and reference traces an importer's results are checked against.
//!
//! The C ABI itself is the `crowntwin-fmu` crate (`fmu/`), a thin layer over [`CoSim`]: every
//! decision about what a variable means, when it may be set and what an error says is made
//! here, in safe Rust, so the same rules hold for the FMU, the tests and the Python package.
//!
//! # The plant and its inputs
//! The plant is [`identify::replay`](crate::identify::replay)'s: [`Plant`] with the model
//! file's effects and custom terms, stepped at a fixed internal step (`internal_step`, default
//! [`REPLAY_STEP_S`]) on a grid from the start time. Signs and units are docs/rig.md §3's (heave up
//! +, rack force up + on the crown block, stroke extending +, gauge pressures).
//!
//! Inputs set at a communication point t apply from there on: the platform's heave at an
//! internal step ending at τ is z + ż·(τ − t) + ½·z̈·(τ − t)², its velocity ż + z̈·(τ − t) (a
//! Taylor extrapolation from what the importer gave at t; with `hold_inputs` the values are
//! held as given). The rack force or the torque setpoint is held over the communication step
//! (zero-order hold, as the PLC holds its setpoint over its cycle).
//!
//! `input_mode` selects what drives the rack:
//! - 0, rack force: `rack_force_N` is the force on the crown block (as WT001 measures it, the
//!   replay's default). The plant carries `drive_inertia` on the stroke coordinate (0: the
//!   drive's inertia is beyond the load cell; the drive's reflected ≈ 108 kg when the input is
//!   the drive's force before its inertia, as in `crowntwin run`: RigSetup::drive_inertia_kg).
//! - 1, torque setpoint: `torque_sp_Nm` is the motor's total torque setpoint (the PLC's
//!   compensation included, as the rig log's `drive_torque_sp_Nm`), and the drive model of
//!   [`crate::sim::drive`] (torque loop, limits, gear friction eq. 6.1, without the slow
//!   drift, which no model knows) makes the rack force, with its reflected inertia on the
//!   stroke.
//!
//! A communication step need not be a multiple of the internal step: the plant keeps its own
//! grid, runs until its time reaches the communication point, and the outputs there are
//! linear between its last two steps (as the replay evaluates the model between steps).
//!
//! # Outputs
//! The rig-log channels in the log's units (`gt001_stroke_m`, `pt001_air_bar`,
//! `pt002_fluid_bar`, `wt001_rack_N`, `wt002_hook_N`, `wt003_wob_N`, `drive_speed_rpm`), as
//! the sensors would read them without noise: the model's sensor terms (custom effects of
//! kind sensor) apply, evaluated once per communication point. Then the plant's internal
//! states of a run's `/sim/truth` topic ([`TRUTH_FIELDS`]), as `truth.<field>`.
//!
//! # Parameters
//! Every parameter of the model file (`core.mass`, `lugre.fc`, a custom effect's
//! `<name>.<parameter>`), SI, with the vocabulary's bounds and descriptions; the set-up
//! (`setup.air_pressure`, `setup.stroke`: the state the plant starts from, at rest on the
//! platform's heave input and the rack input at initialisation) and `internal_step`. The
//! effects' and custom terms' parameters are `tunable` in FMI's terms: set between two
//! communication steps, they apply from the next internal step on with the plant's state kept
//! ([`Plant::retune`]; a sensor term keeps its lag). The core's, the equalizer's area, the
//! set-up and `internal_step` are `fixed`: set before initialisation ends (or after a reset),
//! because the plant derives its constants and its starting equilibrium from them.
//!
//! # Errors
//! A value out of bounds, a non-finite input, a call in the wrong state, a diverging plant:
//! a [`CoSimError`] naming the variable and the value, nothing already held is changed; a
//! diverged plant stays failed until [`CoSim::reset`].

pub mod describe;
pub mod export;
pub mod package;
pub mod trace;

use crate::data::channels::{self, CHANNELS, ix};
use crate::identify::replay::REPLAY_STEP_S;
use crate::runtime::record::TRUTH_FIELDS;
use crate::sim::drive::{Drive, DriveOutput, DriveParams, rpm_per_mps};
use crate::sim::effects::custom::{SensorFault, SensorTerms};
use crate::sim::model::{Model, ParamRef, Section};
use crate::sim::params::ValueError;
use crate::sim::plant::{Diverged, Inputs, Outputs, Plant, RetuneError, RigSetup};

/// FMI 2.0 base types the interface uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VarType {
    /// fmi2Real.
    Real,
    /// fmi2Integer.
    Integer,
    /// fmi2Boolean.
    Boolean,
}

/// FMI 2.0 causality.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Causality {
    /// Set by the importer, applies from the communication point on.
    Input,
    /// Computed.
    Output,
    /// Fixed parameter.
    Parameter,
    /// Tunable parameter: also settable between communication steps.
    TunableParameter,
}

/// One scalar variable of the interface.
#[derive(Debug, Clone, PartialEq)]
pub struct Variable {
    /// Name in `modelDescription.xml`.
    pub name: String,
    /// Base type.
    pub ty: VarType,
    /// Value reference (unique per base type).
    pub vr: u32,
    /// Causality.
    pub causality: Causality,
    /// Unit ("" for none).
    pub unit: String,
    /// Start value (inputs and parameters).
    pub start: f64,
    /// Bounds (infinite: none).
    pub min: f64,
    /// Upper bound.
    pub max: f64,
    /// What it is.
    pub description: String,
}

/// What drives the rack ([`CoSim`] docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InputMode {
    /// `rack_force_N` on the crown block.
    RackForce,
    /// `torque_sp_Nm` into the drive model.
    TorqueSetpoint,
}

/// Value references of the fixed variables (Real unless said).
pub mod vr {
    /// Platform heave, m.
    pub const HEAVE: u32 = 0;
    /// Platform heave velocity, m/s.
    pub const HEAVE_VEL: u32 = 1;
    /// Platform heave acceleration, m/s².
    pub const HEAVE_ACC: u32 = 2;
    /// Rack force, N.
    pub const RACK: u32 = 3;
    /// Motor torque setpoint, Nm.
    pub const TORQUE_SP: u32 = 4;
    /// First of the seven channel outputs ([`super::OUTPUT_CHANNELS`]).
    pub const CHANNEL0: u32 = 10;
    /// First of the truth outputs ([`super::TRUTH_FIELDS`]).
    pub const TRUTH0: u32 = 20;
    /// Internal step, s.
    pub const INTERNAL_STEP: u32 = 40;
    /// Starting air pressure, Pa gauge.
    pub const AIR_PRESSURE: u32 = 41;
    /// Starting stroke, m.
    pub const STROKE: u32 = 42;
    /// Inertia on the stroke in rack-force mode, kg.
    pub const DRIVE_INERTIA: u32 = 43;
    /// First model parameter (then in [`crate::sim::model::Model::params`] order).
    pub const MODEL0: u32 = 100;
    /// Integer: input mode.
    pub const INPUT_MODE: u32 = 0;
    /// Boolean: hold the heave inputs instead of extrapolating them.
    pub const HOLD_INPUTS: u32 = 0;
}

/// The rig-log channels the interface outputs, in this order.
pub const OUTPUT_CHANNELS: [usize; 7] = [
    ix::STROKE,
    ix::P_AIR,
    ix::P_FLUID,
    ix::RACK,
    ix::HOOK,
    ix::WOB,
    ix::SPEED,
];

/// Bounds of `internal_step`, s.
pub const INTERNAL_STEP_RANGE: (f64, f64) = (1e-5, 1e-2);

/// An error of the co-simulation interface.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CoSimError {
    /// No variable of this type has this value reference.
    #[error("no {ty:?} variable has value reference {vr}")]
    UnknownVariable {
        /// The type asked for.
        ty: VarType,
        /// The reference.
        vr: u32,
    },
    /// The variable cannot be set (an output, or a parameter after initialisation).
    #[error("{name}: {reason}")]
    NotSettable {
        /// The variable.
        name: String,
        /// Why not.
        reason: String,
    },
    /// A value is refused (out of bounds, not finite).
    #[error("{name}: {message}")]
    BadValue {
        /// The variable.
        name: String,
        /// What is wrong.
        message: String,
    },
    /// A call in a state that does not allow it.
    #[error("{0}")]
    State(String),
    /// The plant's state stopped being finite.
    #[error("{0}; the instance needs a reset")]
    Diverged(Diverged),
    /// A sensor term of the model read a non-finite value.
    #[error("sensor term: {0}; the instance needs a reset")]
    Sensor(SensorFault),
    /// An output channel is not finite after the sensor terms.
    #[error("sensor term: {channel} reads {value} at t = {t} s; the instance needs a reset")]
    Reading {
        /// The channel.
        channel: &'static str,
        /// Its value.
        value: f64,
        /// Time, s.
        t: f64,
    },
    /// A model parameter changed while running that the running plant cannot take.
    #[error("{name}: {cause}")]
    Retune {
        /// The parameter.
        name: String,
        /// Why (printed, not returned as the source).
        cause: RetuneError,
    },
}

/// Parameters of the set-up and the stepping (beyond the model's).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Config {
    /// Internal step, s.
    pub internal_step_s: f64,
    /// Air pressure at the start, Pa gauge.
    pub air_pressure_pa: f64,
    /// Stroke at the start, m.
    pub stroke_m: f64,
    /// Inertia on the stroke coordinate in rack-force mode, kg.
    pub drive_inertia_kg: f64,
    /// What drives the rack.
    pub mode: InputMode,
    /// Hold the heave inputs over a communication step (no extrapolation).
    pub hold_inputs: bool,
}

impl Default for Config {
    fn default() -> Self {
        let s = RigSetup::default();
        Config {
            internal_step_s: REPLAY_STEP_S,
            air_pressure_pa: s.air_pressure_pa,
            stroke_m: s.stroke_m,
            drive_inertia_kg: 0.0,
            mode: InputMode::RackForce,
            hold_inputs: false,
        }
    }
}

/// The inputs as last set.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct InputValues {
    /// Heave, m; velocity, m/s; acceleration, m/s².
    pub heave_m: f64,
    /// Heave velocity.
    pub heave_vel_mps: f64,
    /// Heave acceleration.
    pub heave_acc_mps2: f64,
    /// Rack force, N.
    pub rack_force_n: f64,
    /// Motor torque setpoint, Nm.
    pub torque_sp_nm: f64,
}

/// The plant running: between initialisation and reset.
#[derive(Debug, Clone)]
struct Running {
    plant: Plant,
    drive: Option<Drive>,
    terms: SensorTerms,
    h: f64,
    /// Start time and plant steps taken.
    t0: f64,
    k: u64,
    /// The communication point the FMU is at.
    t: f64,
    prev: Outputs,
    cur: Outputs,
    drive_prev: f64,
    drive_cur: f64,
    /// Outputs at `t` (channels, log units; truth fields).
    channels: [f64; 7],
    truth: [f64; TRUTH_FIELDS.len()],
    /// The failure that stopped it, if one did.
    failed: Option<CoSimError>,
}

/// The co-simulation: a model, its parameters as set, the inputs, the running plant.
#[derive(Debug, Clone)]
pub struct CoSim {
    base: Model,
    model: Model,
    params: Vec<ParamRef>,
    config: Config,
    inputs: InputValues,
    running: Option<Running>,
}

/// The plant's set-up from the configuration and the inputs at the start (at rest on the
/// platform's heave; the rack carrying its input, or the drive's force at the setpoint).
fn setup_of(c: &Config, inp: &InputValues) -> RigSetup {
    let dp = DriveParams::default();
    let (rack, inertia) = match c.mode {
        InputMode::RackForce => (inp.rack_force_n, c.drive_inertia_kg),
        // At rest (no gear friction at v = 0): F = η·τ·gear/r_p.
        InputMode::TorqueSetpoint => (
            dp.efficiency * inp.torque_sp_nm * dp.force_per_torque(),
            dp.reflected_inertia_kg(),
        ),
    };
    RigSetup {
        air_pressure_pa: c.air_pressure_pa,
        stroke_m: c.stroke_m,
        heave_m: inp.heave_m,
        rack_force_n: rack,
        drive_inertia_kg: inertia,
    }
}

/// The drive of torque-setpoint mode: the rig's, without the slow friction drift (what the
/// replay's drive in the loop uses).
pub fn cosim_drive() -> Drive {
    Drive::new(
        DriveParams {
            friction_drift_nm: 0.0,
            ..DriveParams::default()
        },
        0.0,
    )
}

/// The seven output channels (log units, [`OUTPUT_CHANNELS`]) of plant outputs `o`, before
/// sensor terms; the drive speed is the true motor speed of the stroke rate (docs/rig.md §1 gearing).
pub fn channel_values(o: &Outputs) -> [f64; 7] {
    let rpm = o.stroke_rate_mps * rpm_per_mps(&DriveParams::default());
    [
        o.stroke_m,
        o.p_air_pa * 1e-5,
        o.p_fluid_pa * 1e-5,
        o.rack_force_n,
        o.hook_n,
        o.wob_n,
        rpm,
    ]
}

pub use crate::runtime::record::truth_values;

/// Applies a model's sensor terms to the channel values at time `t` (truth `o`, platform
/// velocity `heave_vel`).
pub fn apply_sensor_terms(
    terms: &mut SensorTerms,
    o: &Outputs,
    t: f64,
    heave_vel: f64,
    values: &mut [f64; 7],
) -> Result<(), SensorFault> {
    if terms.is_empty() {
        return Ok(());
    }
    let mut all = [0.0; channels::N];
    for (k, &c) in OUTPUT_CHANNELS.iter().enumerate() {
        all[c] = values[k];
    }
    let mut vars = o.custom_vars(heave_vel);
    vars[crate::sim::effects::custom::var::T] = t;
    terms.apply(&mut vars, &mut all)?;
    for (k, &c) in OUTPUT_CHANNELS.iter().enumerate() {
        values[k] = all[c];
    }
    Ok(())
}

impl CoSim {
    /// The interface of `model` at its file's values and the default set-up.
    pub fn new(model: &Model) -> CoSim {
        CoSim {
            base: model.clone(),
            model: model.clone(),
            params: model.params(),
            config: Config::default(),
            inputs: InputValues::default(),
            running: None,
        }
    }

    /// The model with the parameters as set.
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// The configuration as set.
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// Sets the configuration (before initialisation).
    pub fn set_config(&mut self, c: Config) -> Result<(), CoSimError> {
        self.settable("the configuration")?;
        check_step(c.internal_step_s).map_err(|e| CoSimError::BadValue {
            name: "internal_step".into(),
            message: e.to_string(),
        })?;
        self.config = c;
        Ok(())
    }

    /// Whether the plant runs (initialisation done, no reset since).
    pub fn is_running(&self) -> bool {
        self.running.is_some()
    }

    /// The communication point the instance is at (the start time before it runs).
    pub fn time(&self) -> Option<f64> {
        self.running.as_ref().map(|r| r.t)
    }

    /// Every variable of the interface of `model`, in `modelDescription.xml`'s order.
    pub fn variables(model: &Model) -> Vec<Variable> {
        let c = Config::default();
        let real = |vr: u32, name: &str, causality: Causality, unit: &str, start: f64, description: &str| Variable {
            name: name.to_string(),
            ty: VarType::Real,
            vr,
            causality,
            unit: unit.to_string(),
            start,
            min: f64::NEG_INFINITY,
            max: f64::INFINITY,
            description: description.to_string(),
        };
        let mut v = vec![
            real(
                vr::HEAVE,
                "heave_m",
                Causality::Input,
                "m",
                0.0,
                "platform heave z_p (up +)",
            ),
            real(
                vr::HEAVE_VEL,
                "heave_vel_mps",
                Causality::Input,
                "m/s",
                0.0,
                "platform heave velocity",
            ),
            real(
                vr::HEAVE_ACC,
                "heave_acc_mps2",
                Causality::Input,
                "m/s2",
                0.0,
                "platform heave acceleration (extrapolates the heave within a communication step)",
            ),
            real(
                vr::RACK,
                "rack_force_N",
                Causality::Input,
                "N",
                0.0,
                "force of the rack on the crown block, up + (input_mode 0)",
            ),
            real(
                vr::TORQUE_SP,
                "torque_sp_Nm",
                Causality::Input,
                "N.m",
                0.0,
                "motor torque setpoint with the PLC's friction compensation, as drive_torque_sp_Nm (input_mode 1)",
            ),
        ];
        for (k, &ch) in OUTPUT_CHANNELS.iter().enumerate() {
            let c = &CHANNELS[ch];
            v.push(real(
                vr::CHANNEL0 + k as u32,
                c.name,
                Causality::Output,
                fmi_unit(c.unit),
                0.0,
                c.description,
            ));
        }
        for (k, (name, unit)) in TRUTH_FIELDS.iter().enumerate() {
            v.push(real(
                vr::TRUTH0 + k as u32,
                &format!("truth.{name}"),
                Causality::Output,
                fmi_unit(unit),
                0.0,
                truth_description(name),
            ));
        }
        let mut p = |vr: u32, name: &str, unit: &str, start: f64, min: f64, max: f64, d: &str| {
            let mut x = real(vr, name, Causality::Parameter, unit, start, d);
            x.min = min;
            x.max = max;
            v.push(x);
        };
        p(
            vr::INTERNAL_STEP,
            "internal_step",
            "s",
            c.internal_step_s,
            INTERNAL_STEP_RANGE.0,
            INTERNAL_STEP_RANGE.1,
            "fixed integration step of the plant (the replay's 2 ms by default)",
        );
        p(
            vr::AIR_PRESSURE,
            "setup.air_pressure",
            "Pa",
            c.air_pressure_pa,
            0.0,
            5e6,
            "air pressure at the start (gauge): the run's pressure setting",
        );
        p(
            vr::STROKE,
            "setup.stroke",
            "m",
            c.stroke_m,
            0.0,
            crate::sim::rig::STROKE_M,
            "main stroke at the start",
        );
        p(
            vr::DRIVE_INERTIA,
            "drive_inertia",
            "kg",
            0.0,
            0.0,
            1e4,
            "inertia on the stroke coordinate in input_mode 0: 0 for WT001's force, the drive's reflected inertia for the drive's force",
        );
        for (i, r) in model.params().into_iter().enumerate() {
            let Some(info) = model.param_info(r) else {
                continue;
            };
            let description = match (r.section, r.spec()) {
                (Section::Custom(c), _) => {
                    let e = &model.custom[c];
                    let what = if e.description.is_empty() {
                        e.expression.as_str()
                    } else {
                        e.description.as_str()
                    };
                    format!("custom effect {}: {what}", e.name)
                }
                (_, Some(s)) => format!("{} (source: {})", s.description, s.source),
                _ => String::new(),
            };
            let causality = if tunable(r) {
                Causality::TunableParameter
            } else {
                Causality::Parameter
            };
            let mut x = real(
                vr::MODEL0 + i as u32,
                &info.name,
                causality,
                fmi_unit(&info.unit),
                model.get(r).unwrap_or(f64::NAN),
                &description,
            );
            x.min = info.min;
            x.max = info.max;
            v.push(x);
        }
        v.push(Variable {
            name: "input_mode".into(),
            ty: VarType::Integer,
            vr: vr::INPUT_MODE,
            causality: Causality::Parameter,
            unit: String::new(),
            start: 0.0,
            min: 0.0,
            max: 1.0,
            description: "what drives the rack: 0 rack_force_N, 1 torque_sp_Nm into the drive model".into(),
        });
        v.push(Variable {
            name: "hold_inputs".into(),
            ty: VarType::Boolean,
            vr: vr::HOLD_INPUTS,
            causality: Causality::Parameter,
            unit: String::new(),
            start: 0.0,
            min: f64::NEG_INFINITY,
            max: f64::INFINITY,
            description: "hold the heave inputs over a communication step instead of extrapolating them by velocity and acceleration".into(),
        });
        v
    }

    fn settable(&self, name: &str) -> Result<(), CoSimError> {
        if self.running.is_some() {
            return Err(CoSimError::NotSettable {
                name: name.to_string(),
                reason: "a fixed parameter: set it before initialisation ends (or after a reset)".into(),
            });
        }
        Ok(())
    }

    /// Sets a Real variable.
    pub fn set_real(&mut self, r: u32, v: f64) -> Result<(), CoSimError> {
        let input = |name: &str| -> Result<(), CoSimError> {
            if v.is_finite() {
                Ok(())
            } else {
                Err(CoSimError::BadValue {
                    name: name.into(),
                    message: format!("value {v} is not a finite number"),
                })
            }
        };
        match r {
            vr::HEAVE => input("heave_m").map(|_| self.inputs.heave_m = v),
            vr::HEAVE_VEL => input("heave_vel_mps").map(|_| self.inputs.heave_vel_mps = v),
            vr::HEAVE_ACC => input("heave_acc_mps2").map(|_| self.inputs.heave_acc_mps2 = v),
            vr::RACK => input("rack_force_N").map(|_| self.inputs.rack_force_n = v),
            vr::TORQUE_SP => input("torque_sp_Nm").map(|_| self.inputs.torque_sp_nm = v),
            _ if (vr::CHANNEL0..vr::CHANNEL0 + 7).contains(&r)
                || (vr::TRUTH0..vr::TRUTH0 + TRUTH_FIELDS.len() as u32).contains(&r) =>
            {
                Err(CoSimError::NotSettable {
                    name: self.name_of(VarType::Real, r),
                    reason: "an output".into(),
                })
            }
            vr::INTERNAL_STEP | vr::AIR_PRESSURE | vr::STROKE | vr::DRIVE_INERTIA => {
                let name = self.name_of(VarType::Real, r);
                self.settable(&name)?;
                let bounds = match r {
                    vr::INTERNAL_STEP => INTERNAL_STEP_RANGE,
                    vr::AIR_PRESSURE => (0.0, 5e6),
                    vr::STROKE => (0.0, crate::sim::rig::STROKE_M),
                    _ => (0.0, 1e4),
                };
                if !(v.is_finite() && v >= bounds.0 && v <= bounds.1) {
                    return Err(CoSimError::BadValue {
                        name,
                        message: format!("value {v} is outside [{}, {}]", bounds.0, bounds.1),
                    });
                }
                let c = &mut self.config;
                match r {
                    vr::INTERNAL_STEP => c.internal_step_s = v,
                    vr::AIR_PRESSURE => c.air_pressure_pa = v,
                    vr::STROKE => c.stroke_m = v,
                    _ => c.drive_inertia_kg = v,
                }
                Ok(())
            }
            _ => {
                let p = self.model_param(r)?;
                let name = self.model.param_name(p);
                if !tunable(p) {
                    self.settable(&name)?;
                }
                // Model::set checks finiteness and bounds and names the parameter.
                let mut m = self.model.clone();
                m.set(p, v).map_err(|e| CoSimError::BadValue {
                    name: name.clone(),
                    // The parameter is named by `name`: the cause alone.
                    message: match e {
                        crate::sim::model::ModelError::Value { cause, .. } => cause.to_string(),
                        crate::sim::model::ModelError::Absent { what, .. } => what,
                        other => other.to_string(),
                    },
                })?;
                // Running: the plant and the sensor terms take the value from the next step
                // on, their state kept (Plant::retune).
                if let Some(run) = self.running.as_mut() {
                    let mut plant = run.plant.clone();
                    let mut terms = run.terms.clone();
                    plant
                        .retune(&m)
                        .and_then(|_| terms.retune(&m.custom))
                        .map_err(|cause| CoSimError::Retune {
                            name: name.clone(),
                            cause,
                        })?;
                    run.plant = plant;
                    run.terms = terms;
                }
                self.model = m;
                Ok(())
            }
        }
    }

    fn model_param(&self, r: u32) -> Result<ParamRef, CoSimError> {
        r.checked_sub(vr::MODEL0)
            .and_then(|i| self.params.get(i as usize).copied())
            .ok_or(CoSimError::UnknownVariable {
                ty: VarType::Real,
                vr: r,
            })
    }

    /// Gets a Real variable.
    pub fn get_real(&self, r: u32) -> Result<f64, CoSimError> {
        let i = &self.inputs;
        Ok(match r {
            vr::HEAVE => i.heave_m,
            vr::HEAVE_VEL => i.heave_vel_mps,
            vr::HEAVE_ACC => i.heave_acc_mps2,
            vr::RACK => i.rack_force_n,
            vr::TORQUE_SP => i.torque_sp_nm,
            vr::INTERNAL_STEP => self.config.internal_step_s,
            vr::AIR_PRESSURE => self.config.air_pressure_pa,
            vr::STROKE => self.config.stroke_m,
            vr::DRIVE_INERTIA => self.config.drive_inertia_kg,
            _ if (vr::CHANNEL0..vr::CHANNEL0 + 7).contains(&r) => self.outputs().0[(r - vr::CHANNEL0) as usize],
            _ if (vr::TRUTH0..vr::TRUTH0 + TRUTH_FIELDS.len() as u32).contains(&r) => {
                self.outputs().1[(r - vr::TRUTH0) as usize]
            }
            _ => self.model.get(self.model_param(r)?).unwrap_or(f64::NAN),
        })
    }

    /// The outputs at the present communication point (channels, truth); before the plant
    /// runs, those of the set-up's equilibrium.
    pub fn outputs(&self) -> ([f64; 7], [f64; TRUTH_FIELDS.len()]) {
        match &self.running {
            Some(r) => (r.channels, r.truth),
            None => {
                let p = Plant::new(
                    &self.model,
                    &setup_of(&self.config, &self.inputs),
                    self.config.internal_step_s,
                );
                let o = p.outputs();
                (channel_values(o), truth_values(o, o.rack_force_n))
            }
        }
    }

    /// Sets an Integer variable (`input_mode`).
    pub fn set_integer(&mut self, r: u32, v: i32) -> Result<(), CoSimError> {
        if r != vr::INPUT_MODE {
            return Err(CoSimError::UnknownVariable {
                ty: VarType::Integer,
                vr: r,
            });
        }
        self.settable("input_mode")?;
        self.config.mode = match v {
            0 => InputMode::RackForce,
            1 => InputMode::TorqueSetpoint,
            _ => {
                return Err(CoSimError::BadValue {
                    name: "input_mode".into(),
                    message: format!("value {v}: 0 (rack force) or 1 (torque setpoint)"),
                });
            }
        };
        Ok(())
    }

    /// Gets an Integer variable.
    pub fn get_integer(&self, r: u32) -> Result<i32, CoSimError> {
        if r != vr::INPUT_MODE {
            return Err(CoSimError::UnknownVariable {
                ty: VarType::Integer,
                vr: r,
            });
        }
        Ok(match self.config.mode {
            InputMode::RackForce => 0,
            InputMode::TorqueSetpoint => 1,
        })
    }

    /// Sets a Boolean variable (`hold_inputs`).
    pub fn set_boolean(&mut self, r: u32, v: bool) -> Result<(), CoSimError> {
        if r != vr::HOLD_INPUTS {
            return Err(CoSimError::UnknownVariable {
                ty: VarType::Boolean,
                vr: r,
            });
        }
        self.settable("hold_inputs")?;
        self.config.hold_inputs = v;
        Ok(())
    }

    /// Gets a Boolean variable.
    pub fn get_boolean(&self, r: u32) -> Result<bool, CoSimError> {
        if r != vr::HOLD_INPUTS {
            return Err(CoSimError::UnknownVariable {
                ty: VarType::Boolean,
                vr: r,
            });
        }
        Ok(self.config.hold_inputs)
    }

    /// Name of a variable (for messages).
    pub fn name_of(&self, ty: VarType, r: u32) -> String {
        Self::variables(&self.model)
            .into_iter()
            .find(|v| v.ty == ty && v.vr == r)
            .map_or_else(|| format!("{ty:?} #{r}"), |v| v.name)
    }

    /// Ends initialisation at time `t0`: the plant at rest in the set-up with the inputs as set.
    pub fn initialize(&mut self, t0: f64) -> Result<(), CoSimError> {
        if self.running.is_some() {
            return Err(CoSimError::State("already initialised (reset first)".into()));
        }
        if !t0.is_finite() {
            return Err(CoSimError::BadValue {
                name: "start time".into(),
                message: format!("{t0} is not finite"),
            });
        }
        let h = self.config.internal_step_s;
        let setup = setup_of(&self.config, &self.inputs);
        let plant = Plant::new(&self.model, &setup, h);
        plant.check().map_err(CoSimError::Diverged)?;
        let o = *plant.outputs();
        let drive = (self.config.mode == InputMode::TorqueSetpoint).then(cosim_drive);
        let mut r = Running {
            plant,
            drive,
            terms: SensorTerms::of(&self.model.custom),
            h,
            t0,
            k: 0,
            t: t0,
            prev: o,
            cur: o,
            drive_prev: setup.rack_force_n,
            drive_cur: setup.rack_force_n,
            channels: [0.0; 7],
            truth: [0.0; TRUTH_FIELDS.len()],
            failed: None,
        };
        r.evaluate(1.0, self.inputs.heave_vel_mps)?;
        self.running = Some(r);
        Ok(())
    }

    /// Advances from communication point `t` by `step` s with the inputs as set.
    pub fn do_step(&mut self, t: f64, step: f64) -> Result<(), CoSimError> {
        let inputs = self.inputs;
        let config = self.config;
        let r = self
            .running
            .as_mut()
            .ok_or_else(|| CoSimError::State("do_step before initialisation ended".into()))?;
        if let Some(e) = &r.failed {
            return Err(e.clone());
        }
        if !(step.is_finite() && step > 0.0) {
            return Err(CoSimError::BadValue {
                name: "communication step".into(),
                message: format!("{step} s: must be positive and finite"),
            });
        }
        if !t.is_finite() || (t - r.t).abs() > 1e-9 * r.h.max(r.t.abs() * 1e-3) {
            return Err(CoSimError::State(format!(
                "do_step from t = {t} s, but the instance is at t = {} s",
                r.t
            )));
        }
        let res = r.advance(&config, &inputs, t + step);
        if let Err(e) = &res {
            r.failed = Some(e.clone());
        }
        res
    }

    /// Back to the state after construction: the model file's parameter values, the default
    /// set-up, zero inputs, no plant.
    pub fn reset(&mut self) {
        *self = CoSim::new(&self.base);
    }
}

impl Running {
    fn plant_time(&self, k: u64) -> f64 {
        self.t0 + k as f64 * self.h
    }

    /// Steps the plant to the communication point `t_end` (its grid's first point at or after
    /// it) and evaluates the outputs there.
    fn advance(&mut self, c: &Config, inp: &InputValues, t_end: f64) -> Result<(), CoSimError> {
        let tol = 1e-9 * self.h;
        while self.plant_time(self.k) < t_end - tol {
            let tau = self.plant_time(self.k + 1);
            let dt = tau - self.t;
            let (z, zd) = if c.hold_inputs {
                (inp.heave_m, inp.heave_vel_mps)
            } else {
                (
                    inp.heave_m + inp.heave_vel_mps * dt + 0.5 * inp.heave_acc_mps2 * dt * dt,
                    inp.heave_vel_mps + inp.heave_acc_mps2 * dt,
                )
            };
            let rack = match &mut self.drive {
                Some(d) => {
                    let out: DriveOutput = d.step_setpoint(inp.torque_sp_nm, self.cur.stroke_rate_mps, tau, self.h);
                    out.force_n
                }
                None => inp.rack_force_n,
            };
            self.plant.step(&Inputs {
                heave_m: z,
                heave_vel_mps: zd,
                rack_force_n: rack,
            });
            self.k += 1;
            self.prev = self.cur;
            self.cur = *self.plant.outputs();
            self.drive_prev = self.drive_cur;
            self.drive_cur = rack;
            self.plant.check().map_err(CoSimError::Diverged)?;
        }
        let t_start = self.t;
        let (ta, tb) = (self.plant_time(self.k.saturating_sub(1)), self.plant_time(self.k));
        let w = if (tb - t_end).abs() <= tol || tb <= ta {
            1.0
        } else {
            ((t_end - ta) / (tb - ta)).clamp(0.0, 1.0)
        };
        self.t = t_end;
        let vel = if c.hold_inputs {
            inp.heave_vel_mps
        } else {
            inp.heave_vel_mps + inp.heave_acc_mps2 * (t_end - t_start)
        };
        self.evaluate(w, vel)
    }

    /// Outputs a fraction `w` of the way from the previous plant step to the last.
    fn evaluate(&mut self, w: f64, heave_vel: f64) -> Result<(), CoSimError> {
        let o = if w >= 1.0 {
            self.cur
        } else {
            lerp_outputs(&self.prev, &self.cur, w)
        };
        let drive = if w >= 1.0 {
            self.drive_cur
        } else {
            self.drive_prev + w * (self.drive_cur - self.drive_prev)
        };
        let mut ch = channel_values(&o);
        apply_sensor_terms(&mut self.terms, &o, self.t, heave_vel, &mut ch).map_err(CoSimError::Sensor)?;
        if let Some(k) = ch.iter().position(|x| !x.is_finite()) {
            return Err(CoSimError::Reading {
                channel: CHANNELS[OUTPUT_CHANNELS[k]].name,
                value: ch[k],
                t: self.t,
            });
        }
        self.channels = ch;
        self.truth = truth_values(&o, drive);
        Ok(())
    }
}

/// Outputs linear between `a` and `b` (flags from the nearer).
fn lerp_outputs(a: &Outputs, b: &Outputs, w: f64) -> Outputs {
    let l = |x: f64, y: f64| x + w * (y - x);
    let n = if w < 0.5 { a } else { b };
    Outputs {
        t_s: l(a.t_s, b.t_s),
        hook_n: l(a.hook_n, b.hook_n),
        wob_n: l(a.wob_n, b.wob_n),
        p_air_pa: l(a.p_air_pa, b.p_air_pa),
        p_fluid_pa: l(a.p_fluid_pa, b.p_fluid_pa),
        p_acc_pa: l(a.p_acc_pa, b.p_acc_pa),
        stroke_m: l(a.stroke_m, b.stroke_m),
        stroke_rate_mps: l(a.stroke_rate_mps, b.stroke_rate_mps),
        crown_m: l(a.crown_m, b.crown_m),
        crown_vel_mps: l(a.crown_vel_mps, b.crown_vel_mps),
        heave_m: l(a.heave_m, b.heave_m),
        friction_n: l(a.friction_n, b.friction_n),
        lift_n: l(a.lift_n, b.lift_n),
        eq_force_n: l(a.eq_force_n, b.eq_force_n),
        rack_force_n: l(a.rack_force_n, b.rack_force_n),
        gas_volume_m3: l(a.gas_volume_m3, b.gas_volume_m3),
        gas_temp_k: l(a.gas_temp_k, b.gas_temp_k),
        bristle_m: l(a.bristle_m, b.bristle_m),
        stuck: n.stuck,
        end_stop: n.end_stop,
    }
}

/// Whether a model parameter may change between communication steps: an effect's (but the
/// equalizer's area, which with the core fixes the cylinder volume) or a custom term's. The
/// core's define the equilibrium the plant starts from ([`Plant::retune`]).
pub fn tunable(p: ParamRef) -> bool {
    match p.section {
        Section::Core => false,
        Section::Effect(e) => e != crate::sim::effects::EffectId::Equalizer,
        Section::Custom(_) => true,
    }
}

fn check_step(h: f64) -> Result<(), ValueError> {
    let (lo, hi) = INTERNAL_STEP_RANGE;
    if !h.is_finite() {
        Err(ValueError::NotFinite { value: h })
    } else if (lo..=hi).contains(&h) {
        Ok(())
    } else {
        Err(ValueError::OutOfRange {
            value: h,
            min: lo,
            max: hi,
            unit: "s".into(),
        })
    }
}

/// The unit as FMI tools spell it (`Nm` → `N.m`, `m^3` → `m3`; Modelica's unit syntax).
pub fn fmi_unit(u: &str) -> &str {
    match u {
        "Nm" => "N.m",
        "m^3" => "m3",
        "m^2" => "m2",
        "m^3/s" => "m3/s",
        "N*s/m" => "N.s/m",
        "m^3/(s*Pa^0.5)" => "m3/(s.Pa0.5)",
        other => other,
    }
}

fn truth_description(field: &str) -> &'static str {
    match field {
        "hook_true_N" => "hook tension, true (WT002 without sensor terms)",
        "friction_N" => "seal friction, opposing the stroke rate",
        "lift_N" => "lift of the main and equalizing cylinders",
        "eq_force_N" => "equalizer share of the lift",
        "stroke_rate_mps" => "stroke rate (extending +)",
        "crown_m" => "crown block displacement from its start",
        "p_acc_bar" => "accumulator fluid-side pressure (gauge)",
        "gas_volume_m3" => "air volume",
        "gas_temp_K" => "air temperature",
        "bristle_m" => "LuGre bristle deflection (0 without LuGre)",
        "stuck" => "1 while the seals stick, else 0",
        "rack_drive_N" => "rack force applied: the input, or the drive's force in input_mode 1",
        _ => "",
    }
}

#[cfg(test)]
mod tests;
