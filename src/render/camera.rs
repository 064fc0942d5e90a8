//! Orbit / pan / zoom camera: only the math, so any GUI can feed it mouse deltas.

use glam::{Mat4, Vec2, Vec3};

/// A camera that orbits a target point (z up).
///
/// The eye sits at `target + distance · (cos p · sin y, −cos p · cos y, sin p)` with y = `yaw_rad`
/// and p = `pitch_rad`: yaw 0 and pitch 0 look along +y from the −y side, so the image shows the
/// x–z plane with x to the right and z up (the "side view" of the rig). Positive yaw turns the eye
/// towards +x; positive pitch raises it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrbitCamera {
    /// Azimuth of the eye around the target, rad.
    pub yaw_rad: f32,
    /// Elevation of the eye above the target's horizontal plane, rad (clamped to ±[`Self::MAX_PITCH`]).
    pub pitch_rad: f32,
    /// Distance from the eye to the target, m.
    pub distance_m: f32,
    /// The point the camera looks at and orbits around, lab frame, m.
    pub target: Vec3,
    /// Vertical field of view, rad.
    pub fov_y_rad: f32,
    /// Near clip distance, m.
    pub near_m: f32,
    /// Far clip distance, m.
    pub far_m: f32,
}

impl Default for OrbitCamera {
    /// A three-quarter view of the whole rig from the front left, slightly above.
    fn default() -> Self {
        Self {
            yaw_rad: -0.6,
            pitch_rad: 0.22,
            distance_m: 10.5,
            target: Vec3::new(0.0, 0.0, 1.75),
            fov_y_rad: 40f32.to_radians(),
            near_m: 0.05,
            far_m: 100.0,
        }
    }
}

impl OrbitCamera {
    /// Largest |pitch|, rad (just short of straight up/down, where the view matrix degenerates).
    pub const MAX_PITCH: f32 = 1.55;
    /// Orbit speed, rad per pixel of drag.
    pub const ORBIT_RAD_PER_PX: f32 = 0.008;
    /// Zoom factor per unit of scroll (distance is multiplied by `ZOOM_BASE^-scroll`).
    pub const ZOOM_BASE: f32 = 1.0015;
    /// Smallest and largest distance, m.
    pub const DISTANCE_RANGE: (f32, f32) = (0.3, 60.0);

    /// A side view (yaw 0, pitch 0) looking along +y at `target` from `distance_m`.
    pub fn side_view(target: Vec3, distance_m: f32) -> Self {
        Self {
            yaw_rad: 0.0,
            pitch_rad: 0.0,
            distance_m,
            target,
            ..Self::default()
        }
    }

    /// Unit vector from the target towards the eye.
    pub fn back_dir(&self) -> Vec3 {
        let (sy, cy) = self.yaw_rad.sin_cos();
        let (sp, cp) = self.pitch_rad.sin_cos();
        Vec3::new(cp * sy, -cp * cy, sp)
    }

    /// Eye position in the lab frame, m.
    pub fn eye(&self) -> Vec3 {
        self.target + self.distance_m * self.back_dir()
    }

    /// Camera right vector (screen +x) in the lab frame.
    pub fn right(&self) -> Vec3 {
        let (sy, cy) = self.yaw_rad.sin_cos();
        Vec3::new(cy, sy, 0.0)
    }

    /// Camera up vector (screen +y) in the lab frame.
    pub fn up(&self) -> Vec3 {
        self.back_dir().cross(self.right()).normalize_or(Vec3::Z)
    }

    /// Orbit by a mouse drag of `(dx, dy)` pixels (drag right turns the scene right, drag down
    /// tilts the view down).
    pub fn orbit(&mut self, delta_px: Vec2) {
        self.yaw_rad -= delta_px.x * Self::ORBIT_RAD_PER_PX;
        self.yaw_rad = self.yaw_rad.rem_euclid(std::f32::consts::TAU);
        if self.yaw_rad > std::f32::consts::PI {
            self.yaw_rad -= std::f32::consts::TAU;
        }
        self.pitch_rad =
            (self.pitch_rad + delta_px.y * Self::ORBIT_RAD_PER_PX).clamp(-Self::MAX_PITCH, Self::MAX_PITCH);
    }

    /// Pan by a mouse drag of `(dx, dy)` pixels in a viewport `viewport_height_px` tall: the point
    /// under the cursor (at the target's depth) stays under the cursor.
    pub fn pan(&mut self, delta_px: Vec2, viewport_height_px: f32) {
        let h = viewport_height_px.max(1.0);
        let m_per_px = 2.0 * self.distance_m * (0.5 * self.fov_y_rad).tan() / h;
        self.target += (-delta_px.x * self.right() + delta_px.y * self.up()) * m_per_px;
    }

    /// Zoom by a scroll amount (positive = closer), in the units of egui's `smooth_scroll_delta.y`
    /// (points); the distance changes by `ZOOM_BASE^-scroll`.
    pub fn zoom(&mut self, scroll: f32) {
        let (lo, hi) = Self::DISTANCE_RANGE;
        self.distance_m = (self.distance_m * Self::ZOOM_BASE.powf(-scroll)).clamp(lo, hi);
    }

    /// World → view matrix (right-handed, looking down −z of view space).
    pub fn view_matrix(&self) -> Mat4 {
        glam::camera::rh::view::look_at_mat4(self.eye(), self.target, Vec3::Z)
    }

    /// Perspective projection for a viewport aspect ratio (width / height), depth 0..1 as wgpu
    /// expects.
    pub fn projection_matrix(&self, aspect: f32) -> Mat4 {
        let aspect = if aspect.is_finite() && aspect > 0.0 {
            aspect
        } else {
            1.0
        };
        let fov = if self.fov_y_rad.is_finite() {
            self.fov_y_rad.clamp(0.01, 3.0)
        } else {
            0.7
        };
        let near = if self.near_m.is_finite() {
            self.near_m.max(1e-4)
        } else {
            0.05
        };
        let far = if self.far_m.is_finite() && self.far_m > near * 1.001 {
            self.far_m
        } else {
            near * 1e4
        };
        glam::camera::rh::proj::directx::perspective(fov, aspect, near, far)
    }

    /// Projection × view for a viewport aspect ratio (width / height).
    pub fn view_proj(&self, aspect: f32) -> Mat4 {
        self.projection_matrix(aspect) * self.view_matrix()
    }

    /// Pixel position (x right, y down, origin at the top-left corner) of a lab-frame point in a
    /// `width × height` image, or `None` if the point is behind the eye.
    pub fn project(&self, point: Vec3, width: u32, height: u32) -> Option<Vec2> {
        let (w, h) = (width.max(1) as f32, height.max(1) as f32);
        let clip = self.view_proj(w / h) * point.extend(1.0);
        if clip.w <= 1e-6 {
            return None;
        }
        let ndc = clip.truncate() / clip.w;
        Some(Vec2::new((ndc.x + 1.0) * 0.5 * w, (1.0 - ndc.y) * 0.5 * h))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn side_view_looks_along_plus_y_with_z_up() {
        let cam = OrbitCamera::side_view(Vec3::new(0.0, 0.0, 1.0), 5.0);
        assert!((cam.eye() - Vec3::new(0.0, -5.0, 1.0)).length() < 1e-5);
        // The target projects to the image centre; +x goes right, +z goes up (smaller row).
        let c = cam.project(cam.target, 200, 100).unwrap_or(Vec2::NAN);
        assert!((c - Vec2::new(100.0, 50.0)).length() < 1e-3);
        let r = cam.project(cam.target + Vec3::X, 200, 100).unwrap_or(Vec2::NAN);
        assert!(r.x > c.x && (r.y - c.y).abs() < 1e-3);
        let u = cam.project(cam.target + Vec3::Z, 200, 100).unwrap_or(Vec2::NAN);
        assert!(u.y < c.y);
        // Pinhole: 1 m at 5 m distance spans (h/2)/tan(fov/2)/5 pixels.
        let expect = 50.0 / (0.5 * cam.fov_y_rad).tan() / 5.0;
        assert!(((c.y - u.y) - expect).abs() < 1e-2);
    }

    #[test]
    fn pan_keeps_the_dragged_point_under_the_cursor() {
        let mut cam = OrbitCamera::default();
        let p = cam.target;
        let before = cam.project(p, 640, 480).unwrap_or(Vec2::NAN);
        cam.pan(Vec2::new(30.0, -12.0), 480.0);
        let after = cam.project(p, 640, 480).unwrap_or(Vec2::NAN);
        assert!(
            (after - before - Vec2::new(30.0, -12.0)).length() < 0.05,
            "{before} {after}"
        );
    }

    #[test]
    fn orbit_clamps_pitch_and_zoom_clamps_distance() {
        let mut cam = OrbitCamera::default();
        cam.orbit(Vec2::new(0.0, 1e6));
        assert!(cam.pitch_rad <= OrbitCamera::MAX_PITCH);
        assert!(cam.view_matrix().is_finite());
        cam.zoom(1e6);
        assert_eq!(cam.distance_m, OrbitCamera::DISTANCE_RANGE.0);
        cam.zoom(-1e6);
        assert_eq!(cam.distance_m, OrbitCamera::DISTANCE_RANGE.1);
        let d = cam.distance_m;
        cam.zoom(100.0);
        cam.zoom(-100.0);
        assert!((cam.distance_m - d).abs() / d < 1e-4);
    }
}
