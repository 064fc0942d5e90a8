//! The eccentric hubs of the equalizing system (§2.1, §3.3): each pair is a large hub (radius
//! r1, chain to the crown block) and a small hub (radius r2, chain to an equalizing cylinder)
//! on one shaft. Their angle follows the stroke:
//!
//!   θ̇ = v / r1(θ)                                                         (eq. 3.40)
//!   r1(θ) = 0.0003θ² − 0.0137θ + 0.3143                                     (eq. 2.1, large hub)
//!   r2(θ) = −0.0003θ⁵ + 0.0036θ⁴ − 0.017θ³ + 0.0362θ² + 0.0131θ + 0.0673     (eq. 2.2, small hub)
//!
//! θ in rad, r in m, v = stroke rate (extending +, docs/rig.md §3): the crown block pays out the
//! large hub's chain as it rises, so θ grows with the stroke. θ0 = 1.65 rad (Fig. 3.10,
//! Appendix B) is taken at stroke 0.
//!
//! The lift the hydraulics apply uses the stroke polynomial k(s) (eq. 3.16, as the reduced
//! model does) so that both plants share one equalizer law; the hub geometry here poses the
//! hubs and reports its own gearing r2/r1. The thesis's two fits do not agree (eq. 2.1–2.2
//! give r2/r1 ≈ 0.46–0.9 over the stroke from θ0, eq. 3.16 gives k ≈ 0.14–0.55), so one of
//! them had to be chosen; the stroke polynomial is the one fitted to the measured lift.

/// Hub angle at stroke 0, rad (Fig. 3.10).
pub const THETA0_RAD: f64 = 1.65;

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

/// dθ/ds = 1/r1(θ) (eq. 3.40 with v = ṡ).
#[inline]
fn slope(theta: f64) -> f64 {
    1.0 / r1(theta)
}

/// The hub angle after the stroke changes by `ds` from angle `theta`: one classical RK4 step
/// of dθ/ds = 1/r1(θ) (r1 is smooth and ≈ 0.3 m, so one step per millimetre-scale ds is exact
/// to rounding).
#[inline]
pub fn advance(theta: f64, ds: f64) -> f64 {
    let k1 = slope(theta);
    let k2 = slope(theta + 0.5 * ds * k1);
    let k3 = slope(theta + 0.5 * ds * k2);
    let k4 = slope(theta + ds * k3);
    theta + ds / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
}

/// The hub angle at stroke `s`, integrated from θ0 at stroke 0 in 1 mm steps, rad.
pub fn angle_at(s: f64) -> f64 {
    let n = (s.abs() / 1e-3).ceil().max(1.0) as usize;
    let ds = s / n as f64;
    (0..n).fold(THETA0_RAD, |th, _| advance(th, ds))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn angle_integrates_the_large_hub_radius() {
        // Chain paid out = ∫ r1 dθ must equal the stroke (eq. 3.40 integrated).
        let s = 0.8;
        let th = angle_at(s);
        let n = 10_000;
        let dth = (th - THETA0_RAD) / n as f64;
        let chain: f64 = (0..n).map(|i| r1(THETA0_RAD + (i as f64 + 0.5) * dth) * dth).sum();
        assert!((chain - s).abs() < 1e-6, "chain {chain} vs stroke {s}");
        // Stepping along the stroke agrees with the one-shot integral.
        let stepped = (0..800).fold(THETA0_RAD, |t, _| advance(t, 1e-3));
        assert!((stepped - th).abs() < 1e-9);
    }
}
