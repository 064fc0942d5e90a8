//! The Stewart platform (§2.2, §6.1): a 6-6 hexapod whose six legs make the rig heave, roll and
//! pitch. Inverse kinematics (pose → leg lengths) is closed form; forward kinematics (leg
//! lengths → pose) is a Newton solve on the inverse, used to check it.
//!
//! Frames: the base (floor) frame has z up (+), the platform frame rides on the platform's top
//! plate, at height [`NEUTRAL_HEIGHT_M`] above the base when the heave is zero. Pose: heave
//! z_p (up +, docs/rig.md §3), roll about x, pitch about y (right-handed), applied as
//! R = R_y(pitch)·R_x(roll); surge, sway and yaw are held at zero by the rig's controller but
//! the forward solve recovers all six.
//!
//! The thesis gives no hexapod dimensions; the ones here are a 1:7 rig's plausible size
//! (base circle 1.0 m, top circle 0.7 m, neutral height 1.2 m) and only pose the legs.

use glam::{DMat3, DVec3};

/// Radius of the base joints' circle, m.
pub const BASE_RADIUS_M: f64 = 1.0;
/// Radius of the platform joints' circle, m.
pub const TOP_RADIUS_M: f64 = 0.7;
/// Height of the top plate above the base at zero heave, m.
pub const NEUTRAL_HEIGHT_M: f64 = 1.2;
/// Half the angle between the two joints of a pair, rad (base pairs; the top pairs are offset
/// by 60° so the legs cross over into the classic zig-zag).
const PAIR_HALF_ANGLE: f64 = 0.2;

/// A platform pose: translation (m) and roll/pitch/yaw (rad) of the top plate relative to its
/// neutral pose.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PlatformPose {
    /// Surge x, m.
    pub x_m: f64,
    /// Sway y, m.
    pub y_m: f64,
    /// Heave z_p, m (up +).
    pub heave_m: f64,
    /// Roll about x, rad.
    pub roll_rad: f64,
    /// Pitch about y, rad.
    pub pitch_rad: f64,
    /// Yaw about z, rad.
    pub yaw_rad: f64,
}

impl PlatformPose {
    /// The pose as a 6-vector (x, y, z, roll, pitch, yaw).
    fn to_array(self) -> [f64; 6] {
        [
            self.x_m,
            self.y_m,
            self.heave_m,
            self.roll_rad,
            self.pitch_rad,
            self.yaw_rad,
        ]
    }

    fn from_array(a: [f64; 6]) -> PlatformPose {
        PlatformPose {
            x_m: a[0],
            y_m: a[1],
            heave_m: a[2],
            roll_rad: a[3],
            pitch_rad: a[4],
            yaw_rad: a[5],
        }
    }

    /// Rotation of the top plate: R = R_z(yaw)·R_y(pitch)·R_x(roll).
    pub fn rotation(&self) -> DMat3 {
        DMat3::from_rotation_z(self.yaw_rad)
            * DMat3::from_rotation_y(self.pitch_rad)
            * DMat3::from_rotation_x(self.roll_rad)
    }

    /// Position of the top plate's centre in the base frame, m.
    pub fn centre(&self) -> DVec3 {
        DVec3::new(self.x_m, self.y_m, NEUTRAL_HEIGHT_M + self.heave_m)
    }
}

/// Leg i's joints: (base joint in the base frame, top joint in the platform frame), m.
pub fn joints(i: usize) -> (DVec3, DVec3) {
    let pair = (i / 2) as f64;
    let side = if i.is_multiple_of(2) { -1.0 } else { 1.0 };
    let a_base = pair * std::f64::consts::TAU / 3.0 + side * PAIR_HALF_ANGLE;
    // The top joint of leg i sits next to the neighbouring base pair.
    let a_top = pair * std::f64::consts::TAU / 3.0 + side * (std::f64::consts::FRAC_PI_3 - PAIR_HALF_ANGLE);
    (
        DVec3::new(BASE_RADIUS_M * a_base.cos(), BASE_RADIUS_M * a_base.sin(), 0.0),
        DVec3::new(TOP_RADIUS_M * a_top.cos(), TOP_RADIUS_M * a_top.sin(), 0.0),
    )
}

/// Inverse kinematics: the six leg vectors (top joint − base joint, base frame) of a pose:
/// l_i = c + R·p_i − b_i.
pub fn leg_vectors(pose: &PlatformPose) -> [DVec3; 6] {
    let r = pose.rotation();
    let c = pose.centre();
    std::array::from_fn(|i| {
        let (b, p) = joints(i);
        c + r * p - b
    })
}

/// Inverse kinematics: the six leg lengths |l_i| of a pose, m.
pub fn leg_lengths(pose: &PlatformPose) -> [f64; 6] {
    leg_vectors(pose).map(|l| l.length())
}

/// Forward kinematics failed to converge.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("forward kinematics did not converge (leg length residual {residual_m:e} m)")]
pub struct ForwardError {
    /// Largest leg length residual at the last iterate, m.
    pub residual_m: f64,
}

/// Forward kinematics: the pose whose legs have `lengths`, by Newton's method on the inverse
/// from `guess` (a numerical Jacobian; the hexapod is far from singular near neutral).
pub fn forward(lengths: &[f64; 6], guess: PlatformPose) -> Result<PlatformPose, ForwardError> {
    let residual = |x: [f64; 6]| -> [f64; 6] {
        let l = leg_lengths(&PlatformPose::from_array(x));
        std::array::from_fn(|i| l[i] - lengths[i])
    };
    let mut x = guess.to_array();
    let mut r = residual(x);
    for _ in 0..50 {
        let norm = r.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        if norm < 1e-12 {
            return Ok(PlatformPose::from_array(x));
        }
        let mut jac = [[0.0; 6]; 6];
        for j in 0..6 {
            let d = 1e-7;
            let mut xp = x;
            xp[j] += d;
            let rp = residual(xp);
            for i in 0..6 {
                jac[i][j] = (rp[i] - r[i]) / d;
            }
        }
        let Some(step) = solve6(jac, r) else {
            return Err(ForwardError { residual_m: norm });
        };
        for j in 0..6 {
            x[j] -= step[j];
        }
        r = residual(x);
    }
    let norm = r.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if norm < 1e-9 {
        Ok(PlatformPose::from_array(x))
    } else {
        Err(ForwardError { residual_m: norm })
    }
}

/// Solves a 6×6 system by Gaussian elimination with partial pivoting; None if singular.
fn solve6(mut a: [[f64; 6]; 6], mut b: [f64; 6]) -> Option<[f64; 6]> {
    for k in 0..6 {
        let p = (k..6).max_by(|&i, &j| a[i][k].abs().total_cmp(&a[j][k].abs()))?;
        if a[p][k].abs() < 1e-14 {
            return None;
        }
        a.swap(k, p);
        b.swap(k, p);
        for i in k + 1..6 {
            let f = a[i][k] / a[k][k];
            for j in k..6 {
                a[i][j] -= f * a[k][j];
            }
            b[i] -= f * b[k];
        }
    }
    let mut x = [0.0; 6];
    for k in (0..6).rev() {
        let s: f64 = (k + 1..6).map(|j| a[k][j] * x[j]).sum();
        x[k] = (b[k] - s) / a[k][k];
    }
    Some(x)
}
