//! The optimiser's coordinates: log-scaled for a positive parameter whose bounds span more
//! than a factor 20, scaled by its value or typical size otherwise, clamped to the bounds.

/// Parameter map between SI values and the optimiser's coordinates.
#[derive(Debug, Clone, Copy)]
pub(super) struct Coord {
    pub(super) log: bool,
    pub(super) scale: f64,
    pub(super) lo: f64,
    pub(super) hi: f64,
}

impl Coord {
    pub(super) fn new(s: &crate::sim::model::ParamInfo, x0: f64) -> Coord {
        let log = s.min > 0.0 && s.max.is_finite() && s.max / s.min > 20.0;
        if log {
            Coord {
                log,
                scale: 1.0,
                lo: s.min.ln(),
                hi: s.max.ln(),
            }
        } else {
            let scale = (x0.abs()).max(s.typical).max(1e-12);
            Coord {
                log,
                scale,
                lo: s.min / scale,
                hi: s.max / scale,
            }
        }
    }
    pub(super) fn to_theta(self, x: f64) -> f64 {
        if self.log { x.max(1e-300).ln() } else { x / self.scale }
    }
    pub(super) fn to_x(self, th: f64) -> f64 {
        let th = th.clamp(self.lo, self.hi);
        if self.log { th.exp() } else { th * self.scale }
    }
    pub(super) fn dx_dtheta(self, x: f64) -> f64 {
        if self.log { x } else { self.scale }
    }
}
