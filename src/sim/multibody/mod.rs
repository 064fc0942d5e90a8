//! The multibody twin: a rapier3d 0.36 model of the rig, coupled every step to the reduced
//! plant's hydraulics and seal laws ([`Plant::step_coupled`]), so the physics of the fluid,
//! the gas and the friction is written once.
//!
//! # Bodies and joints (docs/rig.md §1)
//! - **Stewart platform**: a kinematic body posed from the heave input (plus optional roll and
//!   pitch); its six **legs** are kinematic bodies posed by inverse kinematics ([`stewart`]).
//! - **CMC frame**: fixed on the platform (a kinematic body with the platform's motion).
//! - **Crown block**: dynamic, on a prismatic impulse joint along the frame's guides (z), with
//!   the stroke limits 0–1.27 m as joint limits (the end stops). The stroke s is the joint's
//!   coordinate. The two **main cylinder rods**, the **rack** and the **travelling block**
//!   (wires taken rigid; their stretch is in the string's ks, §7.2) are fixed to it: they move
//!   with the stroke, and the rack's prismatic motion along its guide is the crown block's.
//! - **Pinion** (pitch diameter 50 mm, §5.3): on a revolute joint on the frame, turned by a
//!   joint motor to θ_p = (s − s_start)/r_p (rack up → θ_p +, [`kinematics::pinion_angle`]).
//! - **Eccentric hubs**, two pairs (large r1, small r2): on revolute joints on the frame, turned
//!   by joint motors to θ with θ̇ = v/r1(θ) (eq. 3.40, [`kinematics`]).
//! - **Equalizing cylinder rods**: on prismatic joints on the frame, moved by joint motors to
//!   x_eq(s) (eq. 3.41–3.43, the same law as the reduced model's fluid volume,
//!   [`kinematics::equalizer_travel`]).
//! - **Drill string**: a spring-damper T = T_pre + ks·z_h + kd·ż_h (eq. 3.47) from the
//!   travelling block to the floor, z_h the hook's vertical displacement from its start (up +).
//!
//! Rapier has no gear or chain joint: the pinion, hubs and equalizer rods follow the stroke
//! through joint motors and carry no load. The drive's reflected inertia (§3.3, ≈ 100 kg with
//! gear 50 and the 25 mm pitch radius) is added to the rack body's mass without weight (its
//! gravity scale removes it), and its reaction to the platform's acceleration is a force, as in
//! the reduced model.
//!
//! # Coupling, every step h (sign convention of docs/rig.md §3: up +, stroke extending +)
//! 1. Platform, frame and legs are posed kinematically at the step's end.
//! 2. Forces on the bodies, from the plant's state at the start of the step
//!    ([`Plant::stroke_forces`]), along the frame's guide axis a:
//!    main rods +(p2·A1 − F_fric)/2 each (eq. 3.36, 3.37; the seals are on the rods, F_fric
//!    opposes v), crown block +p2·A2·k(s) (eq. 3.42), rack +F_rack + m_d·z̈_p (eq. 3.56 with
//!    the drive's inertia m_d), travelling block −T·ẑ (eq. 3.47), weights by rapier's gravity.
//!    Together: m_e·z̈_c = p2·A1 + f_eq − F_fric − m·g − T + F_rack (eq. 3.56).
//! 3. rapier steps (symplectic Euler, as the reduced model's mechanics).
//! 4. The stroke s and rate v = (ẋ_c − ẋ_frame)·a come back from the joint; the plant
//!    advances friction, fluid and gas for them (implicit Euler on the fluid nodes, exact
//!    LuGre bristle update), and the followers' targets advance.
//!
//! Limits: the seal law must be LuGre or none (a static Coulomb/Stribeck map is set-valued at
//! v = 0 and cannot be an explicit force), and the string must be compliant (the hook tension
//! is the string's spring). Rapier is single precision (f32); positions near 1 m carry
//! ≈ 0.1 µm, i.e. ≈ 0.1 N of string force on steel.

pub mod stewart;

use crate::sim::effects::EffectId;
use crate::sim::kinematics;
use crate::sim::model::{GRAVITY, Model};
use crate::sim::plant::{Inputs, Mechanics, Outputs, Plant, RigSetup};
use glam::{DQuat, Quat, Vec3};
use rapier3d::prelude::*;
use stewart::PlatformPose;

/// Pinion pitch radius, m (pitch diameter 50 mm, §5.3).
pub const PINION_RADIUS_M: f64 = crate::sim::rig::PINION_RADIUS_M;
/// Stroke range, m (the main cylinders' stroke, §2.1).
pub const STROKE_MAX_M: f64 = crate::sim::rig::STROKE_M;

/// Height of the CMC frame's base above the platform's top plate, m.
const FRAME_OFFSET_Z: f32 = 0.05;
/// Crown block height above the frame base at stroke 0, m (collapsed cylinders).
const CROWN_Z0: f32 = 1.5;
/// Shares of the moving mass m (the model gives only the total, §3.3).
const SHARE_CROWN: f64 = 0.6;
const SHARE_ROD: f64 = 0.1; // each of two
const SHARE_RACK: f64 = 0.05;
const SHARE_HOOK: f64 = 0.15;
/// Body offsets from the crown block, m (frame axes).
const ROD_OFFSETS: [Vec3; 2] = [Vec3::new(-0.35, 0.0, -0.65), Vec3::new(0.35, 0.0, -0.65)];
const RACK_OFFSET: Vec3 = Vec3::new(0.0, 0.3, -0.6);
const HOOK_OFFSET: Vec3 = Vec3::new(0.0, 0.0, -0.9);
/// Pinion axle on the frame, m; axis x.
const PINION_AT: Vec3 = Vec3::new(0.0, 0.34, 1.2);
/// Hub shafts on the frame (large hub, small hub of each pair), m; axis y.
const HUBS_AT: [Vec3; 4] = [
    Vec3::new(-0.5, 0.0, 2.95),
    Vec3::new(-0.5, 0.15, 2.95),
    Vec3::new(0.5, 0.0, 2.95),
    Vec3::new(0.5, 0.15, 2.95),
];
/// Equalizing cylinder rods at stroke 0, m; they retract downward (−z) as x_eq grows.
const EQ_RODS_AT: [Vec3; 2] = [Vec3::new(-0.6, 0.15, 1.6), Vec3::new(0.6, 0.15, 1.6)];
/// Mass and inertia of the follower bodies (pinion, hubs, equalizer rods): they carry no
/// load, the values only make them well-conditioned for the solver.
const FOLLOWER_MASS: f32 = 2.0;
const FOLLOWER_INERTIA: f32 = 0.02;
/// Follower motors' velocity gain, 1/s.
const FOLLOWER_GAIN: f32 = 1e4;
/// Tolerance of the end-stop contact on the joint limits, m.
const END_STOP_TOL: f64 = 1e-4;

/// Why a multibody twin cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MultibodyError {
    /// The model's string is rigid.
    #[error("the multibody twin needs the `string_compliance` effect (the hook tension is the drill string's spring)")]
    RigidString,
    /// The model's seal friction is a static map only.
    #[error(
        "the multibody twin applies seal friction as a force: use `lugre` (or no seal friction), not a static Coulomb/Stribeck map"
    )]
    StaticFriction,
    /// A set-up value out of range.
    #[error("{what} = {value} is out of range ({range})")]
    Setup {
        /// The value's name.
        what: &'static str,
        /// The value.
        value: f64,
        /// The valid range.
        range: &'static str,
    },
}

/// Which plant a run steps: the reduced model or the multibody twin.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum PlantKind {
    /// The reduced model ([`Plant`]).
    #[default]
    Reduced,
    /// The rapier multibody twin coupled to the reduced model's hydraulics ([`Multibody`]).
    Multibody,
}

impl PlantKind {
    /// The name `--plant` takes and the summary reports.
    pub fn as_str(self) -> &'static str {
        match self {
            PlantKind::Reduced => "reduced",
            PlantKind::Multibody => "multibody",
        }
    }
}

/// A plant name that is neither `reduced` nor `multibody`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown plant '{name}' (known: reduced, multibody)")]
pub struct UnknownPlant {
    /// The name as given.
    pub name: String,
}

impl std::str::FromStr for PlantKind {
    type Err = UnknownPlant;
    fn from_str(s: &str) -> Result<Self, UnknownPlant> {
        match s {
            "reduced" => Ok(PlantKind::Reduced),
            "multibody" => Ok(PlantKind::Multibody),
            other => Err(UnknownPlant {
                name: other.to_string(),
            }),
        }
    }
}

/// The plant a run steps. (One per run, never in a collection: the reduced plant stays unboxed.)
#[allow(clippy::large_enum_variant)]
pub enum Twin {
    /// The reduced model.
    Reduced(Plant),
    /// The multibody twin.
    Multibody(Box<Multibody>),
}

impl Twin {
    /// The plant `kind` for a model and set-up, stepped by `h`; says why the multibody twin
    /// cannot be built for them.
    pub fn new(kind: PlantKind, model: &Model, setup: &RigSetup, h: f64) -> Result<Twin, MultibodyError> {
        Ok(match kind {
            PlantKind::Reduced => Twin::Reduced(Plant::new(model, setup, h)),
            PlantKind::Multibody => Twin::Multibody(Box::new(Multibody::new(model, setup, h)?)),
        })
    }

    /// One step with the inputs held over it.
    pub fn step(&mut self, inp: &Inputs) {
        match self {
            Twin::Reduced(p) => p.step(inp),
            Twin::Multibody(m) => m.step(inp),
        }
    }

    /// The outputs at the end of the last step.
    pub fn outputs(&self) -> &Outputs {
        match self {
            Twin::Reduced(p) => p.outputs(),
            Twin::Multibody(m) => m.outputs(),
        }
    }

    /// Which plant this is.
    pub fn kind(&self) -> PlantKind {
        match self {
            Twin::Reduced(_) => PlantKind::Reduced,
            Twin::Multibody(_) => PlantKind::Multibody,
        }
    }
}

/// Roll and pitch of the platform, rad (zero for the thesis's heave-only waves).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Tilt {
    /// Roll about x, rad.
    pub roll_rad: f64,
    /// Pitch about y, rad.
    pub pitch_rad: f64,
}

/// The multibody state beyond the plant's outputs.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct MultibodyState {
    /// Stewart leg lengths from inverse kinematics, m.
    pub leg_lengths_m: [f64; 6],
    /// Hub angle θ (the reference the hubs follow), rad.
    pub hub_angle_rad: f64,
    /// Hub angles the rapier joints show (large, small, large, small), rad.
    pub hub_joint_angles_rad: [f64; 4],
    /// Gearing of the hub geometry r2(θ)/r1(θ) (eq. 2.1, 2.2).
    pub hub_gearing: f64,
    /// Pinion angle the rapier joint shows, rad (rack up +).
    pub pinion_angle_rad: f64,
    /// Equalizing cylinder stroke x_eq(s), m (eq. 3.43).
    pub eq_stroke_m: f64,
}

/// A body's pose for drawing: position (m) and rotation (unit quaternion x, y, z, w) in the lab
/// frame (z up, floor at 0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyPose {
    /// Which body.
    pub name: &'static str,
    /// Position, m.
    pub position: [f32; 3],
    /// Rotation quaternion (x, y, z, w).
    pub rotation: [f32; 4],
}

/// A follower: a joint whose motor makes it track a reference angle or travel.
struct Follower {
    joint: ImpulseJointHandle,
    body: RigidBodyHandle,
    axis: JointAxis,
    kind: FollowerKind,
    /// Its coordinate at the start (angle or travel), from which the motion is counted.
    start: f64,
    /// Unwrapped measured angle (revolute) or travel (prismatic) from the start.
    measured: f64,
    last_wrapped: f64,
}

/// How a follower's coordinate is read (frame axes).
enum FollowerKind {
    /// Angle about `axis`.
    Revolute { axis: Vec3 },
    /// Travel along `dir` from `origin`.
    Prismatic { origin: Vec3, dir: Vec3 },
}

/// Longest substep of the multibody twin, s: its rapier joints and its explicit coupling to the
/// hydraulics are first order, and `tests/multibody.rs` validates them against the reduced
/// model at 1 ms.
pub const MAX_SUBSTEP_S: f64 = 1e-3;

/// The multibody twin of the rig.
pub struct Multibody {
    world: PhysicsWorld,
    plant: Plant,
    /// The caller's step, s.
    step_s: f64,
    /// Substeps per step and their length `h`, s (see [`MAX_SUBSTEP_S`]).
    substeps: usize,
    h: f64,
    /// Inputs and tilt at the end of the last step (the substeps interpolate from them).
    last_inp: Inputs,
    last_tilt: Tilt,
    platform: RigidBodyHandle,
    frame: RigidBodyHandle,
    legs: [RigidBodyHandle; 6],
    crown: RigidBodyHandle,
    rods: [RigidBodyHandle; 2],
    rack: RigidBodyHandle,
    hook: RigidBodyHandle,
    pinion: Follower,
    hubs: Vec<Follower>,
    eq_rods: Vec<Follower>,
    drive_inertia: f64,
    hook_z0: f64,
    s_start: f64,
    theta: f64,
    heave_vel_prev: f64,
    pose: PlatformPose,
    state: MultibodyState,
}

impl std::fmt::Debug for Multibody {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Multibody")
            .field("h", &self.h)
            .field("state", &self.state)
            .field("outputs", self.plant.outputs())
            .finish_non_exhaustive()
    }
}

fn platform_iso(pose: &PlatformPose) -> Pose {
    let r = DQuat::from_mat3(&pose.rotation()).as_quat();
    Pose::from_parts(pose.centre().as_vec3(), r)
}

fn frame_iso(platform: &Pose) -> Pose {
    *platform * Pose::from_translation(Vec3::new(0.0, 0.0, FRAME_OFFSET_Z))
}

/// Pose of a leg between its base joint and its top joint: centred, z along the leg.
fn leg_iso(i: usize, pose: &PlatformPose) -> Pose {
    let (b, _) = stewart::joints(i);
    let l = stewart::leg_vectors(pose)[i];
    let mid = (b + 0.5 * l).as_vec3();
    Pose::from_parts(mid, Quat::from_rotation_arc(Vec3::Z, l.normalize().as_vec3()))
}

fn dynamic_body(world: &mut PhysicsWorld, at: Pose, mass: f64, gravity_scale: f32) -> RigidBodyHandle {
    let m = mass as f32;
    let rb = RigidBodyBuilder::dynamic()
        .pose(at)
        .can_sleep(false)
        .gravity_scale(gravity_scale)
        .additional_mass_properties(MassProperties::new(Vec3::ZERO, m, Vec3::splat(0.05 * m)))
        .build();
    world.bodies.insert(rb)
}

fn kinematic_body(world: &mut PhysicsWorld, at: Pose) -> RigidBodyHandle {
    world
        .bodies
        .insert(RigidBodyBuilder::kinematic_position_based().pose(at).build())
}

/// Wraps an angle to (−π, π].
fn wrap(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    a - t * ((a + std::f64::consts::PI) / t).floor()
}

impl Multibody {
    /// Builds the twin of a model for a rig set-up, at rest in equilibrium, with step `h` s.
    pub fn new(model: &Model, setup: &RigSetup, h: f64) -> Result<Multibody, MultibodyError> {
        if !model.has(EffectId::StringCompliance) {
            return Err(MultibodyError::RigidString);
        }
        let check = |what, value: f64, ok: bool, range| {
            if ok && value.is_finite() {
                Ok(())
            } else {
                Err(MultibodyError::Setup { what, value, range })
            }
        };
        check("step h (s)", h, h > 0.0 && h <= 0.01, "0 < h ≤ 0.01")?;
        check(
            "stroke (m)",
            setup.stroke_m,
            (0.0..=STROKE_MAX_M).contains(&setup.stroke_m),
            "0–1.27",
        )?;
        check(
            "air pressure (Pa)",
            setup.air_pressure_pa,
            setup.air_pressure_pa > 0.0,
            "> 0",
        )?;
        check("heave (m)", setup.heave_m, setup.heave_m.abs() < 1.0, "|z| < 1")?;
        check(
            "drive inertia (kg)",
            setup.drive_inertia_kg,
            setup.drive_inertia_kg >= 0.0,
            "≥ 0",
        )?;
        // The joints and the explicit coupling of rapier's bodies to the hydraulics are first
        // order: substeps keep them at ≤ 1 ms, the step they were validated at, whatever step
        // the caller takes (the runtime's default is the PLC's 2 ms).
        let step_s = h;
        let substeps = (step_s / MAX_SUBSTEP_S - 1e-9).ceil().max(1.0) as usize;
        let h = step_s / substeps as f64;
        let plant = Plant::new(model, setup, h);
        if plant.has_static_friction_map() {
            return Err(MultibodyError::StaticFriction);
        }
        let mass = plant.mass_kg();
        let drive_inertia = plant.drive_inertia_kg();

        let mut world = PhysicsWorld::new();
        world.gravity = Vec3::new(0.0, 0.0, -GRAVITY as f32);
        world.integration_parameters.dt = h as f32;

        let pose = PlatformPose {
            heave_m: setup.heave_m,
            ..Default::default()
        };
        let p_iso = platform_iso(&pose);
        let f_iso = frame_iso(&p_iso);
        let platform = kinematic_body(&mut world, p_iso);
        let frame = kinematic_body(&mut world, f_iso);
        let legs = std::array::from_fn(|i| kinematic_body(&mut world, leg_iso(i, &pose)));

        // Crown block and what is fixed to it.
        let crown_local = Vec3::new(0.0, 0.0, CROWN_Z0 + setup.stroke_m as f32);
        let crown_iso = f_iso * Pose::from_translation(crown_local);
        let crown = dynamic_body(&mut world, crown_iso, SHARE_CROWN * mass, 1.0);
        let guide = PrismaticJointBuilder::new(Vec3::Z)
            .local_anchor1(Vec3::new(0.0, 0.0, CROWN_Z0))
            .local_anchor2(Vec3::ZERO)
            .limits([0.0, STROKE_MAX_M as f32]);
        world.impulse_joints.insert(frame, crown, guide, true);
        let fixed_to_crown = |world: &mut PhysicsWorld, offset: Vec3, m: f64, g: f32| {
            let b = dynamic_body(world, crown_iso * Pose::from_translation(offset), m, g);
            let j = FixedJointBuilder::new().local_anchor1(offset).local_anchor2(Vec3::ZERO);
            world.impulse_joints.insert(crown, b, j, true);
            b
        };
        let rods = ROD_OFFSETS.map(|o| fixed_to_crown(&mut world, o, SHARE_ROD * mass, 1.0));
        // The drive's reflected inertia rides on the rack without weight.
        let rack_mass = SHARE_RACK * mass;
        let rack = fixed_to_crown(
            &mut world,
            RACK_OFFSET,
            rack_mass + drive_inertia,
            (rack_mass / (rack_mass + drive_inertia)) as f32,
        );
        let hook = fixed_to_crown(&mut world, HOOK_OFFSET, SHARE_HOOK * mass, 1.0);
        let hook_z0 = world.bodies[hook].translation().z as f64;

        let follower = |world: &mut PhysicsWorld, at: Vec3, axis: Vec3, revolute: bool| {
            let body = world.bodies.insert(
                RigidBodyBuilder::dynamic()
                    .pose(f_iso * Pose::from_translation(at))
                    .can_sleep(false)
                    .gravity_scale(0.0)
                    .additional_mass_properties(MassProperties::new(
                        Vec3::ZERO,
                        FOLLOWER_MASS,
                        Vec3::splat(FOLLOWER_INERTIA),
                    ))
                    .build(),
            );
            let (joint, jaxis) = if revolute {
                let j = RevoluteJointBuilder::new(axis)
                    .local_anchor1(at)
                    .local_anchor2(Vec3::ZERO)
                    .motor_velocity(0.0, FOLLOWER_GAIN);
                (world.impulse_joints.insert(frame, body, j, true), JointAxis::AngX)
            } else {
                let j = PrismaticJointBuilder::new(axis)
                    .local_anchor1(at)
                    .local_anchor2(Vec3::ZERO)
                    .motor_velocity(0.0, FOLLOWER_GAIN);
                (world.impulse_joints.insert(frame, body, j, true), JointAxis::LinX)
            };
            Follower {
                joint,
                body,
                axis: jaxis,
                kind: if revolute {
                    FollowerKind::Revolute { axis }
                } else {
                    FollowerKind::Prismatic { origin: at, dir: axis }
                },
                start: 0.0,
                measured: 0.0,
                last_wrapped: 0.0,
            }
        };
        let pinion = follower(&mut world, PINION_AT, Vec3::X, true);
        let theta = kinematics::hub_angle(setup.stroke_m);
        let hubs_f: Vec<Follower> = HUBS_AT
            .iter()
            .map(|&at| {
                let mut f = follower(&mut world, at, Vec3::Y, true);
                f.start = theta;
                f
            })
            .collect();
        let x_eq0 = kinematics::equalizer_travel(setup.stroke_m);
        let eq_rods: Vec<Follower> = EQ_RODS_AT
            .iter()
            .map(|&at| {
                let at = at - Vec3::new(0.0, 0.0, x_eq0 as f32);
                let mut f = follower(&mut world, at, -Vec3::Z, false);
                f.start = x_eq0;
                f
            })
            .collect();

        let mut mb = Multibody {
            world,
            plant,
            step_s,
            substeps,
            h,
            last_inp: Inputs {
                heave_m: setup.heave_m,
                heave_vel_mps: 0.0,
                rack_force_n: setup.rack_force_n,
            },
            last_tilt: Tilt::default(),
            platform,
            frame,
            legs,
            crown,
            rods,
            rack,
            hook,
            pinion,
            hubs: hubs_f,
            eq_rods,
            drive_inertia,
            hook_z0,
            s_start: setup.stroke_m,
            theta,
            heave_vel_prev: 0.0,
            pose,
            state: MultibodyState::default(),
        };
        mb.update_state();
        Ok(mb)
    }

    /// Integration step, s (the caller's; the twin substeps it, see [`MAX_SUBSTEP_S`]).
    pub fn step_size(&self) -> f64 {
        self.step_s
    }

    /// The plant's outputs (hookload, pressures, stroke, ...), as the reduced plant reports them.
    pub fn outputs(&self) -> &Outputs {
        self.plant.outputs()
    }

    /// The multibody state: leg lengths, hub and pinion angles.
    pub fn state(&self) -> &MultibodyState {
        &self.state
    }

    /// The coupled plant (hydraulics and seals).
    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// Present platform pose.
    pub fn platform_pose(&self) -> PlatformPose {
        self.pose
    }

    /// Advances one step to the inputs `inp` (at the step's end) with the platform level.
    pub fn step(&mut self, inp: &Inputs) {
        self.step_tilted(inp, Tilt::default());
    }

    /// Advances one step to the inputs `inp` and the platform tilt `tilt` (at the step's end):
    /// [`Multibody::substeps`] substeps, the heave, its velocity and the tilt linear from the
    /// last step's to these, the rack force held (as the reduced plant holds it over a step).
    pub fn step_tilted(&mut self, inp: &Inputs, tilt: Tilt) {
        let (a, at) = (self.last_inp, self.last_tilt);
        let n = self.substeps;
        for k in 1..=n {
            let w = k as f64 / n as f64;
            let lerp = |x: f64, y: f64| if k == n { y } else { x + w * (y - x) };
            let sub = Inputs {
                heave_m: lerp(a.heave_m, inp.heave_m),
                heave_vel_mps: lerp(a.heave_vel_mps, inp.heave_vel_mps),
                rack_force_n: inp.rack_force_n,
            };
            let sub_tilt = Tilt {
                roll_rad: lerp(at.roll_rad, tilt.roll_rad),
                pitch_rad: lerp(at.pitch_rad, tilt.pitch_rad),
            };
            self.substep(&sub, sub_tilt);
        }
        self.last_inp = *inp;
        self.last_tilt = tilt;
    }

    /// Substeps per [`Multibody::step`].
    pub fn substeps(&self) -> usize {
        self.substeps
    }

    /// One substep of length `h` to `inp` and `tilt`.
    fn substep(&mut self, inp: &Inputs, tilt: Tilt) {
        let h = self.h;
        // ---- 1. kinematic platform, frame and legs ----
        self.pose = PlatformPose {
            heave_m: inp.heave_m,
            roll_rad: tilt.roll_rad,
            pitch_rad: tilt.pitch_rad,
            ..Default::default()
        };
        let p_iso = platform_iso(&self.pose);
        let f_iso = frame_iso(&p_iso);
        self.world.bodies[self.platform].set_next_kinematic_position(p_iso);
        self.world.bodies[self.frame].set_next_kinematic_position(f_iso);
        for (i, &leg) in self.legs.iter().enumerate() {
            let iso = leg_iso(i, &self.pose);
            self.world.bodies[leg].set_next_kinematic_position(iso);
        }

        // ---- 2. forces from the plant's state at the start of the step ----
        let axis = (*self.world.bodies[self.frame].rotation() * Vec3::Z).as_dvec3();
        let f = self.plant.stroke_forces();
        let hook_z = self.world.bodies[self.hook].translation().z as f64 - self.hook_z0;
        let hook_vz = self.world.bodies[self.hook].linvel().z as f64;
        // T = T_pre + ks·z_h + kd·ż_h (eq. 3.47), on the hook, down (−z).
        let tension = self.plant.string_tension(hook_z, hook_vz).unwrap_or(0.0);
        // The drive's inertia reacts to z̈_p along the guides (eq. 3.56 with m_d, as the plant).
        let f_drive_platform = self.drive_inertia * (inp.heave_vel_mps - self.heave_vel_prev) / h * axis.z;
        let along = |x: f64| (axis * x).as_vec3();
        let forces = [
            (self.rods[0], along(0.5 * (f.main_n - f.friction_n))),
            (self.rods[1], along(0.5 * (f.main_n - f.friction_n))),
            // The equalizer lift and the model's custom force terms (up +, docs/rig.md §6) act on
            // the crown block.
            (self.crown, along(f.eq_n + f.custom_n)),
            (self.rack, along(inp.rack_force_n + f_drive_platform)),
            (self.hook, Vec3::new(0.0, 0.0, -tension as f32)),
        ];
        for (b, force) in forces {
            let rb = &mut self.world.bodies[b];
            rb.reset_forces(false);
            rb.add_force(force, true);
        }

        // ---- followers' motors toward their references at the step's end ----
        let out = *self.plant.outputs();
        let (s0, v0) = (out.stroke_m, out.stroke_rate_mps);
        let s_pred = s0 + h * v0;
        let theta_pred = kinematics::advance_hub(self.theta, s_pred - s0);
        let pin_ref = kinematics::pinion_angle(s_pred - self.s_start);
        let eq_ref = kinematics::equalizer_travel(s_pred);
        Self::drive_follower(&mut self.world, &self.pinion, pin_ref, h);
        for f in &self.hubs {
            Self::drive_follower(&mut self.world, f, theta_pred - f.start, h);
        }
        for f in &self.eq_rods {
            Self::drive_follower(&mut self.world, f, eq_ref - f.start, h);
        }

        // ---- 3. rapier ----
        self.world.step();

        // ---- 4. joint state back into the hydraulics ----
        let frame = &self.world.bodies[self.frame];
        let crown = &self.world.bodies[self.crown];
        let anchor = frame.position().transform_point(Vec3::new(0.0, 0.0, CROWN_Z0));
        let axis = (*frame.rotation() * Vec3::Z).as_dvec3();
        let s = (crown.translation() - anchor).as_dvec3().dot(axis);
        let v = (crown.linvel() - frame.velocity_at_point(crown.translation()))
            .as_dvec3()
            .dot(axis);
        let hook = &self.world.bodies[self.hook];
        let m = Mechanics {
            stroke_m: s,
            stroke_rate_mps: v,
            crown_m: hook.translation().z as f64 - self.hook_z0,
            crown_vel_mps: hook.linvel().z as f64,
            end_stop: s <= END_STOP_TOL || s >= STROKE_MAX_M - END_STOP_TOL,
        };
        self.plant.step_coupled(&m, inp);
        self.theta = kinematics::advance_hub(self.theta, s - s0);
        self.heave_vel_prev = inp.heave_vel_mps;
        self.update_state();
    }

    /// Sets a follower's motor velocity to reach `reference` (from its start) at the step's end.
    fn drive_follower(world: &mut PhysicsWorld, f: &Follower, reference: f64, h: f64) {
        // Reach the reference at the end of this step (deadbeat on the measured coordinate).
        let rate = (reference - f.measured) / h;
        if let Some(j) = world.impulse_joints.get_mut(f.joint, false) {
            j.data.set_motor_velocity(f.axis, rate as f32, FOLLOWER_GAIN);
        }
    }

    /// Reads the followers' joint coordinates and the leg lengths.
    fn update_state(&mut self) {
        let frame_pose = *self.world.bodies[self.frame].position();
        let read = |world: &PhysicsWorld, f: &mut Follower| {
            let b = &world.bodies[f.body];
            match f.kind {
                FollowerKind::Revolute { axis } => {
                    let q = frame_pose.rotation.inverse() * *b.rotation();
                    let wrapped = 2.0 * (q.xyz().dot(axis) as f64).atan2(q.w as f64);
                    f.measured += wrap(wrapped - f.last_wrapped);
                    f.last_wrapped = wrapped;
                }
                FollowerKind::Prismatic { origin, dir } => {
                    let local = frame_pose.inverse_transform_point(b.translation());
                    f.measured = (local - origin).dot(dir) as f64;
                }
            }
        };
        read(&self.world, &mut self.pinion);
        for f in self.hubs.iter_mut() {
            read(&self.world, f);
        }
        for f in self.eq_rods.iter_mut() {
            read(&self.world, f);
        }
        self.state = MultibodyState {
            leg_lengths_m: stewart::leg_lengths(&self.pose),
            hub_angle_rad: self.theta,
            hub_joint_angles_rad: std::array::from_fn(|i| self.hubs[i].start + self.hubs[i].measured),
            hub_gearing: kinematics::hub_gearing(self.theta),
            pinion_angle_rad: self.pinion.measured,
            eq_stroke_m: self.eq_rods[0].start + self.eq_rods[0].measured,
        };
    }

    /// Every body's pose, for drawing (platform, frame, legs, crown block, rods, rack,
    /// travelling block, pinion, hubs, equalizer rods).
    pub fn body_poses(&self) -> Vec<BodyPose> {
        let pose = |name: &'static str, h: RigidBodyHandle| {
            let p = self.world.bodies[h].position();
            BodyPose {
                name,
                position: p.translation.to_array(),
                rotation: p.rotation.to_array(),
            }
        };
        const LEGS: [&str; 6] = ["leg1", "leg2", "leg3", "leg4", "leg5", "leg6"];
        const HUBS: [&str; 4] = ["hub_large_1", "hub_small_1", "hub_large_2", "hub_small_2"];
        let mut v = vec![pose("platform", self.platform), pose("cmc_frame", self.frame)];
        v.extend(self.legs.iter().zip(LEGS).map(|(&h, n)| pose(n, h)));
        v.push(pose("crown_block", self.crown));
        v.push(pose("main_rod_1", self.rods[0]));
        v.push(pose("main_rod_2", self.rods[1]));
        v.push(pose("rack", self.rack));
        v.push(pose("travelling_block", self.hook));
        v.push(pose("pinion", self.pinion.body));
        v.extend(self.hubs.iter().zip(HUBS).map(|(f, n)| pose(n, f.body)));
        v.push(pose("eq_rod_1", self.eq_rods[0].body));
        v.push(pose("eq_rod_2", self.eq_rods[1].body));
        v
    }
}
