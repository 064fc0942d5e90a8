//! The feedback controller FB3041 (thesis §4.2 eq. 4.1, §6.4): a discrete PI in the ideal form
//!
//!   C(z) = P·(1 + (Ts/Ti)·z/(z − 1))                                        (eq. 4.1)
//!
//! i.e. u_k = P·e_k + I_k with I_k = I_{k−1} + P·(Ts/Ti)·e_k: the integrator accumulates the
//! present sample (the z/(z − 1) of eq. 4.1 is backward-Euler, no delay). The integral is kept
//! in output units (N), so a change of P (gain scheduling) does not bump the output.
//! Sign convention: e = setpoint − hookload (N); u = rack force (N, up +); a rack force up
//! stretches the string, so the loop gain is positive.
//!
//! Ts is the rate the controller runs at (OB34, 2 ms), not the filter's 20 ms: the thesis kept
//! the PI in OB34 and re-tuned Ti for it (Fig. 6.19: the integrator winds up at the rate it
//! runs, on a value held for 20 ms).
//!
//! Anti-windup against the drive's limits (the output range left after the feed-forward):
//! - clamping (conditional integration): the integrator does not move in the direction that
//!   would push a saturated output further;
//! - back-calculation: I_k += (Ts/Tt)·(u_sat − u), pulling the integrator back with the
//!   tracking time Tt while saturated.

use serde::{Deserialize, Serialize};

/// Anti-windup scheme.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum AntiWindup {
    /// No protection (the integrator winds up while saturated).
    None,
    /// Conditional integration.
    #[default]
    Clamping,
    /// Back-calculation with the tracking time `tt_s`.
    BackCalculation,
}

/// The PI controller.
#[derive(Debug, Clone, PartialEq)]
pub struct Pi {
    p: f64,
    ti_s: f64,
    ts_s: f64,
    tt_s: f64,
    aw: AntiWindup,
    integral: f64,
    saturated: bool,
}

impl Pi {
    /// A PI at rest. `ti_s` ≤ 0 or infinite disables the integral action; `tt_s` is the
    /// back-calculation tracking time (unused by the other schemes).
    pub fn new(p: f64, ti_s: f64, ts_s: f64, aw: AntiWindup, tt_s: f64) -> Pi {
        Pi {
            p,
            ti_s,
            ts_s,
            tt_s,
            aw,
            integral: 0.0,
            saturated: false,
        }
    }

    /// Proportional gain P.
    pub fn gain(&self) -> f64 {
        self.p
    }

    /// Integral time Ti, s.
    pub fn ti_s(&self) -> f64 {
        self.ti_s
    }

    /// Changes the gains without a bump in the output (the integral is held in output units).
    pub fn set_gains(&mut self, p: f64, ti_s: f64) {
        self.p = p;
        self.ti_s = ti_s;
    }

    /// Present integral term, output units.
    pub fn integral(&self) -> f64 {
        self.integral
    }

    /// Sets the integral term (bumpless transfer), output units.
    pub fn set_integral(&mut self, i: f64) {
        self.integral = i;
    }

    /// Whether the last output was clipped.
    pub fn saturated(&self) -> bool {
        self.saturated
    }

    fn integral_gain(&self) -> f64 {
        if self.ti_s > 0.0 && self.ti_s.is_finite() {
            self.p * self.ts_s / self.ti_s
        } else {
            0.0
        }
    }

    /// One controller cycle with error `e`, the output clipped to [lo, hi]. Returns the clipped
    /// output.
    pub fn update(&mut self, e: f64, lo: f64, hi: f64) -> f64 {
        let ki = self.integral_gain();
        let prop = self.p * e;
        let (lo, hi) = if lo <= hi { (lo, hi) } else { (hi, lo) };
        let out = match self.aw {
            AntiWindup::None => {
                self.integral += ki * e;
                (prop + self.integral).clamp(lo, hi)
            }
            AntiWindup::Clamping => {
                let cand = self.integral + ki * e;
                let u = prop + cand;
                let pushing_up = u > hi && ki * e > 0.0;
                let pushing_down = u < lo && ki * e < 0.0;
                if !(pushing_up || pushing_down) {
                    self.integral = cand;
                }
                (prop + self.integral).clamp(lo, hi)
            }
            AntiWindup::BackCalculation => {
                self.integral += ki * e;
                let u = prop + self.integral;
                let us = u.clamp(lo, hi);
                if self.tt_s > 0.0 {
                    self.integral += (self.ts_s / self.tt_s).min(1.0) * (us - u);
                }
                us
            }
        };
        self.saturated = out <= lo || out >= hi;
        out
    }
}
