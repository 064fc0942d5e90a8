//! The rig of a scene, stepped by its caller: heave input (a wave or a measured motion), drive,
//! plant (reduced or multibody), sensors, and the scene's PLC program at its cycle.
//!
//! Rates (docs/rig.md §4): the plant and the drive step at the scene's step (1 ms); the PLC cycle
//! (OB34, `controller.cycle_s`, 2 ms on the rig) reads the *measured* channels and commands
//! the drive with a zero-order hold on its torque setpoint. The torque setpoint the rig logs
//! is the controller's plus the drive's gear-friction compensation (docs/rig.md §4: the drive
//! cancels its own friction in every mode), as the PLC sends it.
//!
//! This is the one place a plant is stepped with a controller: `crowntwin run`
//! ([`super::run_scene`]), the app's live twin ([`super::thread`]) and the rig simulator's plant
//! source (`runtime::plant_source`) all step a [`Rig`].

use crate::control::{self, Measurements, Plc, PlcOutput};
use crate::data::channels::{Sample, ix};
use crate::scene::Scene;
use crate::sim::drive::{Drive, DriveOutput, DriveParams};
use crate::sim::effects::custom::SensorTerms;
use crate::sim::multibody::{MultibodyError, PlantKind, Twin};
use crate::sim::plant::{Diverged, Inputs, Outputs, RigSetup};
use crate::sim::sensors::{Sensors, Truth};
use crate::sim::waves::WaveSampler;

/// Problems building the rig of a scene or running it.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The controller cannot be built from the scene's `[controller]` section.
    #[error("{scene}: {cause}")]
    Controller {
        /// Scene name.
        scene: String,
        /// The cause (printed, not returned as the source).
        cause: control::ControlError,
    },
    /// The multibody twin cannot be built for the scene's model or set-up.
    #[error("{scene}: {cause}")]
    Multibody {
        /// Scene name.
        scene: String,
        /// The cause (printed, not returned as the source).
        cause: MultibodyError,
    },
    /// The run stopped: the plant's state stopped being finite or a sensor term read a
    /// non-finite value ([`Fault`]).
    #[error("{scene}: {cause}")]
    Fault {
        /// Scene name.
        scene: String,
        /// What went non-finite, when and where.
        cause: Fault,
    },
    /// A run that keeps every row in memory is longer than it may be.
    #[error(
        "{scene}: scene.duration_s = {duration_s} s is longer than a run that keeps every row may be ({limit_s:e} s); `crowntwin run` without --plots/--frames streams its rows"
    )]
    TooLongToKeep {
        /// Scene name.
        scene: String,
        /// The scene's duration, s.
        duration_s: f64,
        /// The limit, s.
        limit_s: f64,
    },
    /// The run's outputs could not be written while it ran (streamed outputs).
    #[error("{scene}: at t = {t_s:.4} s: {cause}")]
    Output {
        /// Scene name.
        scene: String,
        /// Simulated time of the row that could not be written, s.
        t_s: f64,
        /// The cause (the writer's own error) (printed, not returned as the source).
        cause: Box<dyn std::error::Error + Send + Sync>,
    },
}

/// Why a rig cannot go on: a state or a reading that is no longer a number. The PLC's safety
/// layer trips on a non-finite measurement and the drive goes safe, but a run that goes on
/// from there only writes NaNs: callers stop it ([`Rig::fault`]).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Fault {
    /// The plant's state went non-finite (a model or input the scheme cannot carry, or a
    /// custom force/flow term whose value went non-finite: named in [`Diverged::term`]).
    #[error(transparent)]
    Diverged(#[from] Diverged),
    /// A sensor term (a custom effect of kind sensor) read a non-finite value.
    #[error("sensor term failed at t = {t_s:.4} s: {message}")]
    Sensor {
        /// Simulated time of the PLC cycle whose reading failed, s.
        t_s: f64,
        /// The term, its expression and the true value it read.
        message: String,
    },
}

/// The drive of every rig (the thesis's servo, gear and pinion, docs/rig.md §1).
pub fn drive_params() -> DriveParams {
    DriveParams::default()
}

/// What the scene's controller is designed with: the scene's `design_model` (the plant's model
/// unless `controller.design_model` names another), the drive, the drill-string preset.
pub fn design(scene: &Scene) -> control::Design {
    control::Design {
        model: scene.design_model.clone(),
        drive: drive_params(),
        scene_string: scene.file.rig.drill_string.params(),
    }
}

/// Builds the PLC program of `section` for `scene` (its design model, drive and string).
pub fn build_plc_with(scene: &Scene, section: &control::ControllerSection) -> Result<Plc, RunError> {
    Plc::new(section, &design(scene)).map_err(|source| RunError::Controller {
        scene: scene.file.scene.name.clone(),
        cause: source,
    })
}

/// Builds the scene's PLC program (its `[controller]` section with its design model).
pub fn build_plc(scene: &Scene) -> Result<Plc, RunError> {
    build_plc_with(scene, &scene.file.controller)
}

/// The rig's set-up at the start of a scene: at rest at the scene's pressure and stroke, on the
/// platform's start position, with the drive's reflected inertia on the rack.
pub fn rig_setup(scene: &Scene, drive: &DriveParams) -> RigSetup {
    let f = &scene.file;
    RigSetup {
        air_pressure_pa: f.rig.air_pressure_bar * 1e5,
        stroke_m: f.rig.stroke_m,
        heave_m: scene.wave.at(0.0, scene.ramp_s).0,
        rack_force_n: 0.0,
        drive_inertia_kg: drive.reflected_inertia_kg(),
    }
}

/// What one PLC cycle of a [`Rig`] saw and did.
#[derive(Debug, Clone, Copy)]
pub struct PlcCycle {
    /// Time of the cycle, s.
    pub t_s: f64,
    /// The measured channels (the torque setpoint as the PLC sends it: the controller's plus
    /// the gear-friction compensation, as in the rig logs).
    pub sample: Sample,
    /// The plant's outputs (truth).
    pub outputs: Outputs,
    /// The drive's output of the last plant step.
    pub drive: DriveOutput,
    /// The PLC program's output.
    pub control: PlcOutput,
}

/// The simulated rig of a scene, stepped by the caller: plant, drive and sensors at the
/// scene's step, the PLC program every PLC cycle (zero-order hold on its torque setpoint).
pub struct Rig {
    h: f64,
    k: u64,
    plc_every: u64,
    /// The heave input at the plant's steps (the scene's wave and ramp).
    wave: WaveSampler,
    ramp_s: f64,
    plant: Twin,
    drive: Drive,
    sensors: Sensors,
    plc: Plc,
    torque_sp: f64,
    measured_rpm: f64,
    last_drive: DriveOutput,
    /// The first PLC cycle time at which a sensor term failed.
    sensor_fault_t: Option<f64>,
}

impl Rig {
    /// The scene's rig at rest at t = 0 on the plant `kind`, run by the scene's own PLC
    /// program; says why when the controller or the multibody twin cannot be built.
    pub fn new(scene: &Scene, kind: PlantKind) -> Result<Rig, RunError> {
        Rig::with_plc(scene, build_plc(scene)?, kind)
    }

    /// The scene's rig on the plant `kind`, run by `plc`.
    pub fn with_plc(scene: &Scene, plc: Plc, kind: PlantKind) -> Result<Rig, RunError> {
        let f = &scene.file;
        let h = f.scene.step_s;
        let plant =
            Twin::new(kind, &scene.model, &rig_setup(scene, plc.drive()), h).map_err(|source| RunError::Multibody {
                scene: f.scene.name.clone(),
                cause: source,
            })?;
        Ok(Rig {
            h,
            k: 0,
            plc_every: plc_every(&plc, h),
            wave: WaveSampler::new(scene.wave.clone(), scene.ramp_s, h),
            ramp_s: scene.ramp_s,
            plant,
            drive: Drive::new(
                *plc.drive(),
                // The gear's friction ripple starts at a phase of the seed (docs/rig.md §4).
                (f.sensors.seed as f64 * 0.618_034).fract() * std::f64::consts::TAU,
            ),
            // The model's sensor terms (custom effects, docs/rig.md §6) sit between truth and reading.
            sensors: Sensors::with_terms(f.sensors, SensorTerms::of(&scene.model.custom)),
            plc,
            torque_sp: 0.0,
            measured_rpm: 0.0,
            last_drive: DriveOutput::default(),
            sensor_fault_t: None,
        })
    }

    /// Which plant it steps.
    pub fn plant_kind(&self) -> PlantKind {
        self.plant.kind()
    }

    /// The PLC program.
    pub fn plc(&self) -> &Plc {
        &self.plc
    }

    /// Swaps the PLC program (the operator retuned it): the new one takes over at the next
    /// cycle with the torque setpoint held until then, on the new program's cycle.
    pub fn set_plc(&mut self, plc: Plc) {
        self.plc_every = plc_every(&plc, self.h);
        self.plc = plc;
    }

    /// Plant step, s.
    pub fn step_s(&self) -> f64 {
        self.h
    }

    /// Plant steps taken.
    pub fn steps(&self) -> u64 {
        self.k
    }

    /// Simulated time, s.
    pub fn time(&self) -> f64 {
        self.k as f64 * self.h
    }

    /// The start-up ramp of the heave input, s.
    pub fn ramp_s(&self) -> f64 {
        self.ramp_s
    }

    /// The plant's outputs after the last step.
    pub fn outputs(&self) -> &Outputs {
        self.plant.outputs()
    }

    /// The drive's output of the last step.
    pub fn drive_output(&self) -> &DriveOutput {
        &self.last_drive
    }

    /// The drive's parameters.
    pub fn drive_params(&self) -> &DriveParams {
        self.plc.drive()
    }

    /// One plant step; at the end of a PLC cycle the program runs (through `cycle`, so a
    /// caller can time it) and the cycle comes back.
    pub fn step_with(&mut self, cycle: impl FnOnce(&mut Plc, &Measurements) -> PlcOutput) -> Option<PlcCycle> {
        self.k += 1;
        let (h, t) = (self.h, self.k as f64 * self.h);
        let (z, zd) = self.wave.at_step(self.k);
        let drive_out = self.drive.step(
            self.torque_sp,
            self.measured_rpm,
            self.plant.outputs().stroke_rate_mps,
            t,
            h,
        );
        self.plant.step(&Inputs {
            heave_m: z,
            heave_vel_mps: zd,
            rack_force_n: drive_out.force_n,
        });
        self.last_drive = drive_out;
        if !self.k.is_multiple_of(self.plc_every) {
            return None;
        }
        let o = *self.plant.outputs();
        let mut sample = self
            .sensors
            .read(&Truth::of_plant(t, (z, zd), &o, drive_out.speed_rpm, self.torque_sp));
        if self.sensor_fault_t.is_none() && self.sensors.fault().is_some() {
            self.sensor_fault_t = Some(t);
        }
        self.measured_rpm = sample.v[ix::SPEED];
        // OB34: the PLC reads the measured channels only.
        let out = cycle(&mut self.plc, &Measurements::from_sample(&sample));
        self.torque_sp = out.torque_sp_nm;
        sample.v[ix::TORQUE_SP] = self.torque_sp + self.drive.compensation_nm(self.measured_rpm);
        Some(PlcCycle {
            t_s: t,
            sample,
            outputs: o,
            drive: drive_out,
            control: out,
        })
    }

    /// Why the rig cannot go on, once it cannot: the plant diverged (checked after every
    /// plant step: one flag) or a sensor term read a non-finite value (at a PLC cycle). The
    /// first fault stays.
    pub fn fault(&self) -> Option<Fault> {
        let plant = match &self.plant {
            Twin::Reduced(p) => p.check(),
            Twin::Multibody(m) => m.plant().check(),
        };
        if let Err(d) = plant {
            // A sensor term that failed earlier is the first fault.
            if self.sensor_fault_t.is_none_or(|t| t > d.t_s) {
                return Some(Fault::Diverged(d));
            }
        }
        match (self.sensor_fault_t, self.sensors.fault()) {
            (Some(t_s), Some(m)) => Some(Fault::Sensor {
                t_s,
                message: m.to_string(),
            }),
            _ => None,
        }
    }

    /// [`Rig::step_with`] running the program as it is.
    pub fn step(&mut self) -> Option<PlcCycle> {
        self.step_with(|plc, m| plc.cycle(m))
    }

    /// Steps to the end of the next PLC cycle.
    pub fn next_cycle(&mut self) -> PlcCycle {
        loop {
            if let Some(c) = self.step() {
                return c;
            }
        }
    }
}

/// Plant steps per PLC cycle (at least one).
fn plc_every(plc: &Plc, h: f64) -> u64 {
    ((plc.cycle_s() / h).round() as u64).max(1)
}
