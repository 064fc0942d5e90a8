//! The rig's kinematics, written once: every body the stroke moves, posed from the main stroke
//! s (m, 0 at the bottom end stop, extending +, docs/rig.md §3). The multibody twin drives its
//! followers with these laws, and the renderer, the runtime's views and the trends pose the
//! rig with them, so the 3D view shows what the twin computes.
//!
//! - Eccentric hubs (§2.1, §3.3): each pair is a large hub (radius r1, chain to the crown
//!   block) and a small hub (radius r2, chain to an equalizing cylinder) on one shaft. The
//!   crown block pays out the large hub's chain as it rises, so θ grows with the stroke:
//!
//!   dθ/ds = 1 / r1(θ)                                                     (eq. 3.40, θ̇ = v / r1)
//!   r1(θ) = 0.0003θ² − 0.0137θ + 0.3143                                     (eq. 2.1, large hub)
//!   r2(θ) = −0.0003θ⁵ + 0.0036θ⁴ − 0.017θ³ + 0.0362θ² + 0.0131θ + 0.0673     (eq. 2.2, small hub)
//!
//!   θ in rad, r in m; θ0 = 1.65 rad (Fig. 3.10, Appendix B) at stroke 0.
//! - Equalizing cylinders: their travel x_eq(s) = 0.0005 + ∫₀ˢ k dσ with the stroke polynomial
//!   k(s) of eq. 3.16, as the plant integrates it ([`crate::sim::effects::equalizer`]). The
//!   thesis's two fits do not agree (eq. 2.1–2.2 give r2/r1 ≈ 0.46–0.9 over the stroke from
//!   θ0, eq. 3.16 gives k ≈ 0.14–0.55, and eq. 3.14's separate fit of x_eq differs from the
//!   integral by up to ≈ 6 %); the stroke polynomial is the one fitted to the measured lift,
//!   so the hub geometry poses the hubs and the equalizer law moves the cylinders.
//! - Pinion: the rack moves with the crown block, so the pinion turns by s / r_pinion (pitch
//!   radius 25 mm, docs/rig.md §1), counted from stroke 0, rack up +.
//! - Crown block: its underside stands [`CROWN_BASE_Z_M`] + s above the top plate along the CMC
//!   axis; in the lab frame (z_c of docs/rig.md §3, platform level) z_c = heave + that.

use crate::sim::effects::equalizer;
use crate::sim::rig::{PINION_RADIUS_M, STROKE_M};

/// Hub angle at stroke 0, rad (Fig. 3.10).
pub const THETA0_RAD: f64 = 1.65;
/// Height of the crown block's underside above the top plate at zero stroke, m (the drawn
/// rig's frame; the platform's top plate at 0).
pub const CROWN_BASE_Z_M: f64 = 2.12;
/// Stroke range over which a pose is taken, m: the stroke clamped a little beyond the end
/// stops (a damaged log's value must not pose the hubs at any angle, nor cost unbounded work).
pub const POSE_STROKE_RANGE_M: (f64, f64) = (-0.5, STROKE_M + 0.53);

/// Large hub radius r1(θ), m (eq. 2.1).
#[inline]
pub fn r1(theta: f64) -> f64 {
    (0.0003 * theta - 0.0137) * theta + 0.3143
}

/// Small hub radius r2(θ), m (eq. 2.2).
#[inline]
pub fn r2(theta: f64) -> f64 {
    ((((-0.0003 * theta + 0.0036) * theta - 0.017) * theta + 0.0362) * theta + 0.0131) * theta + 0.0673
}

/// The hub geometry's gearing r2(θ)/r1(θ) (eq. 2.1, 2.2).
#[inline]
pub fn hub_gearing(theta: f64) -> f64 {
    r2(theta) / r1(theta)
}

/// dθ/ds = 1/r1(θ) (eq. 3.40 with v = ṡ).
#[inline]
fn slope(theta: f64) -> f64 {
    1.0 / r1(theta)
}

/// The hub angle after the stroke changes by `ds` from angle `theta`: one classical RK4 step
/// of dθ/ds = 1/r1(θ) (r1 is smooth and ≈ 0.3 m, so one step per millimetre-scale ds is exact
/// to rounding).
#[inline]
pub fn advance_hub(theta: f64, ds: f64) -> f64 {
    let k1 = slope(theta);
    let k2 = slope(theta + 0.5 * ds * k1);
    let k3 = slope(theta + 0.5 * ds * k2);
    let k4 = slope(theta + ds * k3);
    theta + ds / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
}

/// The hub angle at stroke `s`, integrated from θ0 at stroke 0 in steps of at most 1 mm, rad;
/// the stroke is clamped to [`POSE_STROKE_RANGE_M`] (NaN gives θ0).
pub fn hub_angle(s: f64) -> f64 {
    if s.is_nan() {
        return THETA0_RAD;
    }
    let s = s.clamp(POSE_STROKE_RANGE_M.0, POSE_STROKE_RANGE_M.1);
    let n = (s.abs() / 1e-3).ceil().max(1.0) as usize;
    let ds = s / n as f64;
    (0..n).fold(THETA0_RAD, |th, _| advance_hub(th, ds))
}

/// Equalizing cylinder travel x_eq(s), m (eq. 3.16 integrated, as the plant does).
#[inline]
pub fn equalizer_travel(s: f64) -> f64 {
    equalizer::stroke(s)
}

/// Pinion angle at stroke `s`, rad, from stroke 0 (rack up +).
#[inline]
pub fn pinion_angle(s: f64) -> f64 {
    s / PINION_RADIUS_M
}

/// Height of the crown block's underside in the lab frame for a platform heave and a stroke,
/// m (platform level; [`CROWN_BASE_Z_M`] above the top plate at zero stroke).
#[inline]
pub fn crown_height(heave_m: f64, stroke_m: f64) -> f64 {
    CROWN_BASE_Z_M + heave_m + stroke_m
}

/// The pose of every body the stroke moves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Main stroke, m.
    pub stroke_m: f64,
    /// Hub angle θ, rad.
    pub hub_angle_rad: f64,
    /// Large and small hub radii at θ, m.
    pub hub_radii_m: (f64, f64),
    /// Equalizing cylinder travel x_eq, m.
    pub equalizer_travel_m: f64,
    /// Pinion angle, rad.
    pub pinion_angle_rad: f64,
}

impl Pose {
    /// The rig posed at stroke `s`.
    pub fn at(s: f64) -> Pose {
        let theta = hub_angle(s);
        Pose {
            stroke_m: s,
            hub_angle_rad: theta,
            hub_radii_m: (r1(theta), r2(theta)),
            equalizer_travel_m: equalizer_travel(s),
            pinion_angle_rad: pinion_angle(s),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_hub_angle_integrates_the_large_hub_radius() {
        // Chain paid out = ∫ r1 dθ must equal the stroke (eq. 3.40 integrated).
        let s = 0.8;
        let th = hub_angle(s);
        let n = 10_000;
        let dth = (th - THETA0_RAD) / n as f64;
        let chain: f64 = (0..n).map(|i| r1(THETA0_RAD + (i as f64 + 0.5) * dth) * dth).sum();
        assert!((chain - s).abs() < 1e-6, "chain {chain} vs stroke {s}");
        // Stepping along the stroke agrees with the one-shot integral.
        let stepped = (0..800).fold(THETA0_RAD, |t, _| advance_hub(t, 1e-3));
        assert!((stepped - th).abs() < 1e-9);
        assert_eq!(hub_angle(0.0), THETA0_RAD);
    }

    #[test]
    fn the_hub_radii_are_the_thesis_fits() {
        // r1(1.65) and r2(1.65) from eq. 2.1/2.2 evaluated by hand.
        assert!((r1(1.65) - 0.29251).abs() < 1e-4, "{}", r1(1.65));
        assert!((r2(1.65) - 0.13412).abs() < 1e-4, "{}", r2(1.65));
    }

    #[test]
    fn a_damaged_stroke_poses_the_rig_within_its_range() {
        for s in [f64::NAN, 1e300, -1e300, f64::INFINITY] {
            let p = Pose::at(s);
            assert!(p.hub_angle_rad.is_finite(), "{s}");
        }
        assert_eq!(hub_angle(1e300), hub_angle(POSE_STROKE_RANGE_M.1));
    }

    #[test]
    fn the_equalizer_travel_is_the_integral_of_the_plants_gearing() {
        // dx_eq/ds = k(s) (eq. 3.41) across the stroke.
        for s in [0.1, 0.4, 0.7, 1.1] {
            let d = 1e-6;
            let slope = (equalizer_travel(s + d) - equalizer_travel(s - d)) / (2.0 * d);
            assert!((slope - equalizer::gearing(s)).abs() < 1e-6, "{s}: {slope}");
        }
        assert!((equalizer_travel(0.0) - 0.0005).abs() < 1e-15);
    }
}
