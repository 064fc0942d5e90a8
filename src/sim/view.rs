//! What a view of the rig shows at one time ([`RigView`]): the pose of the platform and of the
//! bodies the stroke moves, the forces and pressures, the seal state. Plain data in SI units,
//! made by the runtime's sources (the live twin, a replayed log, the live mirror) and by a run's
//! playback, and drawn by the renderer, which computes no physics of its own.
//!
//! Geometry and signs (docs/rig.md §3): lab frame, z up; the platform's top plate at `heave_m`; the
//! main stroke s from the fully retracted crown block (0 to 1.27 m); forces with the signs of
//! the crown-block equation m·z̈_c = p2·A1 + f_eq − F_fric − m·g − T + F_rack (`lift_n` =
//! p2·A1 + f_eq up +, `friction_n` = F_fric opposing a positive stroke rate, `rack_n` up +,
//! `hook_n` = T tension +).

use crate::sim::kinematics;

/// The stroke a view shows when it has none (the operating point), m.
pub const OPERATING_STROKE_M: f64 = 0.5;

/// Everything the renderer needs to know about the rig for one frame: plain data, SI units.
///
/// See the module docs for the geometry and sign conventions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigView {
    /// Platform heave: height of the Stewart platform's top plate surface in the lab frame, m.
    pub heave_m: f64,
    /// Platform roll about the lab x axis, rad.
    pub roll_rad: f64,
    /// Platform pitch about the lab y axis, rad.
    pub pitch_rad: f64,
    /// Main stroke s (GT001): crown block position above its fully retracted position, m.
    pub stroke_m: f64,
    /// Crown block height in the lab frame (z_c), m. Readout only.
    pub crown_m: f64,
    /// Rotation angle θ of the eccentric hubs of the equalizing system, rad (docs/rig.md §3, θ0 = 1.65
    /// at stroke 0; [`kinematics::hub_angle`]).
    pub hub_angle_rad: f64,
    /// Rotation angle of the drive pinion from stroke 0, rad ([`kinematics::pinion_angle`]).
    pub pinion_angle_rad: f64,
    /// Equalizing cylinder travel x_eq, m ([`kinematics::equalizer_travel`]).
    pub equalizer_travel_m: f64,
    /// Lift on the crown block, p2·A1 + f_eq, N (positive up).
    pub lift_n: f64,
    /// Seal friction F_fric, N (positive opposes a positive stroke rate: force on the crown block
    /// is −`friction_n` along the stroke axis).
    pub friction_n: f64,
    /// Rack force F_rack on the crown block (WT001), N (positive up).
    pub rack_n: f64,
    /// Hookload T (WT002), N (positive = tension in the drill string).
    pub hook_n: f64,
    /// Air pressure at the top of the accumulator (PT001), gauge, Pa.
    pub p_air_pa: f64,
    /// Fluid pressure at the cylinders (PT002), gauge, Pa.
    pub p_fluid_pa: f64,
    /// Whether the seals are stuck (presliding) rather than sliding.
    pub stuck: bool,
    /// Simulation or log time, s.
    pub time_s: f64,
}

impl Default for RigView {
    /// The rig at rest at the operating point: heave 0, stroke 0.5 m, 7.07 bar (docs/rig.md §3 initial
    /// oil pressure), hook tension balancing a plausible lift, no friction, no rack force.
    fn default() -> Self {
        let p_fluid_pa = 7.07e5;
        // Lift of the two plungers alone (A1 = 0.0056549 m², docs/rig.md §1).
        let lift_n = p_fluid_pa * 0.005_654_9;
        Self {
            heave_m: 0.0,
            roll_rad: 0.0,
            pitch_rad: 0.0,
            stroke_m: 0.0,
            crown_m: 0.0,
            hub_angle_rad: 0.0,
            pinion_angle_rad: 0.0,
            equalizer_travel_m: 0.0,
            lift_n,
            friction_n: 0.0,
            rack_n: 0.0,
            hook_n: 2600.0,
            p_air_pa: p_fluid_pa,
            p_fluid_pa,
            stuck: false,
            time_s: 0.0,
        }
        .posed(0.0, OPERATING_STROKE_M)
    }
}

impl RigView {
    /// This view with the rig posed for a platform heave and a main stroke: the crown block's
    /// height, the hub angle, the pinion angle and the equalizer travel from
    /// [`kinematics`] (the laws the multibody twin follows).
    pub fn posed(self, heave_m: f64, stroke_m: f64) -> RigView {
        let pose = kinematics::Pose::at(stroke_m);
        RigView {
            heave_m,
            stroke_m,
            crown_m: kinematics::crown_height(heave_m, stroke_m),
            hub_angle_rad: pose.hub_angle_rad,
            pinion_angle_rad: pose.pinion_angle_rad,
            equalizer_travel_m: pose.equalizer_travel_m,
            ..self
        }
    }
}
