//! FB3041, the PI of eq. 4.1 in its ideal discrete form C(z) = P·(1 + (Ts/Ti)·z/(z − 1)), and
//! its anti-windup.

use crowntwin::control::pi::{AntiWindup, Pi};

/// Step response: E(z) = z/(z − 1) gives U(z) = P·(z/(z − 1) + (Ts/Ti)·z²/(z − 1)²), whose
/// inverse z-transform is u_k = P·(1 + (Ts/Ti)·(k + 1)) (the z/(z − 1) integrator includes the
/// present sample).
#[test]
fn step_response_of_the_ideal_discrete_form() {
    let (p, ti, ts) = (0.4, 0.1, 0.002);
    let mut pi = Pi::new(p, ti, ts, AntiWindup::None, 0.0);
    for k in 0..500 {
        let u = pi.update(1.0, -1e9, 1e9);
        let expected = p * (1.0 + ts / ti * (k + 1) as f64);
        assert!((u - expected).abs() < 1e-12, "k = {k}: {u} vs {expected}");
    }
}

/// With Ti = 0 the controller is a pure gain.
#[test]
fn no_integral_without_ti() {
    let mut pi = Pi::new(0.7, 0.0, 0.002, AntiWindup::Clamping, 0.0);
    for _ in 0..100 {
        assert!((pi.update(10.0, -1e9, 1e9) - 7.0).abs() < 1e-12);
    }
}

/// Clamping keeps the integrator where it was when the output saturated, so the output leaves
/// the limit as soon as the error reverses; without anti-windup the integrator has wound up and
/// the output stays on the limit for as long as it took to wind up.
#[test]
fn anti_windup_leaves_saturation_at_once() {
    let (p, ti, ts, lim) = (0.4, 0.1, 0.002, 100.0);
    let mut leave = Vec::new();
    for aw in [AntiWindup::None, AntiWindup::Clamping, AntiWindup::BackCalculation] {
        let mut pi = Pi::new(p, ti, ts, aw, 0.01);
        // 2 s of a large positive error: saturated.
        for _ in 0..1000 {
            pi.update(500.0, -lim, lim);
        }
        assert!(pi.saturated());
        // Then a negative error: count cycles until the output leaves +lim.
        let mut n = 0;
        while pi.update(-50.0, -lim, lim) >= lim - 1e-9 && n < 100_000 {
            n += 1;
        }
        leave.push(n);
    }
    assert!(leave[0] > 1000, "no anti-windup: {} cycles on the limit", leave[0]);
    assert!(leave[1] <= 2, "clamping: {} cycles", leave[1]);
    assert!(leave[2] <= 10, "back-calculation: {} cycles", leave[2]);
}

/// A gain change does not bump the output (the integral is kept in output units).
#[test]
fn gain_change_is_bumpless() {
    let mut pi = Pi::new(0.4, 0.1, 0.002, AntiWindup::Clamping, 0.0);
    for _ in 0..200 {
        pi.update(20.0, -1e9, 1e9);
    }
    let before = pi.update(0.0, -1e9, 1e9);
    pi.set_gains(0.05, 0.3);
    let after = pi.update(0.0, -1e9, 1e9);
    assert!((before - after).abs() < 1e-12);
}
