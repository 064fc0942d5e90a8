//! The rig's constants, defined once (docs/rig.md §1, thesis §2.1, §5.3 and Table 5.1); the plant,
//! the drive, the multibody twin, the renderer and the HMI derive what they need from these.

/// Full main stroke, m (the main cylinders' stroke, §2.1).
pub const STROKE_M: f64 = 1.27;
/// Pinion pitch radius, m (module 2, 25 teeth: pitch diameter 50 mm, §5.3).
pub const PINION_RADIUS_M: f64 = 0.025;
/// Gear ratio of the servo's gearbox (Table 5.1).
pub const GEAR_RATIO: f64 = 50.0;
/// Maximum output torque of the gearbox, Nm (Table 5.1; eq. 5.3: 40 Nm / 25 mm = 1600 N).
pub const MAX_GEAR_TORQUE_NM: f64 = 40.0;
/// Maximum rack force, N: the gearbox's maximum torque on the pinion radius (eq. 5.3).
pub const MAX_RACK_FORCE_N: f64 = MAX_GEAR_TORQUE_NM / PINION_RADIUS_M;
