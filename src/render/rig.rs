//! The rig as a list of coloured, transformed unit meshes: pure CPU geometry, no GPU.
//!
//! [`build_scene`] turns a [`RigView`] into [`Part`]s. The dimensions below are those of the 1:7
//! model where docs/rig.md gives them (stroke 1.27 m, rod radius 30 mm, hub radii r1(θ), r2(θ),
//! pinion pitch diameter 50 mm) and plausible drawing sizes elsewhere. The view's angles and
//! travels come posed ([`crate::sim::kinematics`]); nothing here computes them. All heights
//! marked "platform frame" are above the top plate surface, before the platform pose.

use super::RigView;
use super::mesh::MeshKind;
use crate::sim::kinematics;
use glam::{Mat3, Mat4, Quat, Vec3};

/// Lab floor ("seabed") height, m.
pub const FLOOR_Z: f32 = -1.3;
/// Full main stroke, m (docs/rig.md §1).
pub const STROKE_MAX: f32 = crate::sim::rig::STROKE_M as f32;
/// Height of the crown block's underside above the top plate at zero stroke, m (platform frame;
/// the rig's kinematics, [`crate::sim::kinematics::CROWN_BASE_Z_M`]).
pub const CROWN_BASE_Z: f32 = crate::sim::kinematics::CROWN_BASE_Z_M as f32;
/// Height of the crown block body, m.
pub const CROWN_HEIGHT: f32 = 0.26;
/// Half extents of the crown block body (x, y), m.
pub const CROWN_HALF: (f32, f32) = (0.40, 0.20);
/// Main cylinder axis offset from the rig centre line along x, m.
pub const MAIN_CYL_X: f32 = 0.30;
/// Main cylinder barrel radius, m.
pub const BARREL_R: f32 = 0.075;
/// Main piston rod radius, m (docs/rig.md §1: 30 mm).
pub const ROD_R: f32 = 0.03;
/// Top of the deck the CMC stands on, m (platform frame).
pub const DECK_TOP: f32 = 0.12;
/// Top of the main cylinder barrels (1.9 m tall), m (platform frame).
pub const BARREL_TOP: f32 = DECK_TOP + 1.9;
/// Height of the rod seal (gland) ring on top of each barrel, m.
pub const GLAND_H: f32 = 0.05;
/// Underside of the top frame, m (platform frame).
pub const TOP_FRAME_Z: f32 = 3.72;
/// Height of the eccentric hub shafts, m (platform frame).
pub const HUB_Z: f32 = 4.22;
/// Hub shaft offset from the centre line along x, m.
pub const HUB_X: f32 = 0.68;
/// Pinion centre height, m (platform frame).
pub const PINION_Z: f32 = 4.0;
/// Drawn pinion radius, m (the real pitch radius is 25 mm; drawn larger to be seen).
pub const PINION_R: f32 = 0.045;
/// Rack length above the crown block, m.
pub const RACK_LEN: f32 = 1.9;
/// Distance from the crown block's underside down to the travelling block's top, m.
pub const TB_HANG: f32 = 0.75;
/// Travelling block body height, m.
pub const TB_HEIGHT: f32 = 0.25;
/// Stewart platform top plate radius and thickness, m.
pub const TOP_PLATE: (f32, f32) = (0.95, 0.08);
/// Stewart platform base plate radius and thickness, m.
pub const BASE_PLATE: (f32, f32) = (1.2, 0.06);
/// Radius of the leg joints on the base and under the top plate, m.
pub const JOINT_RADII: (f32, f32) = (1.05, 0.80);
/// Height of the base joints (lab frame) and of the top joints (platform frame), m.
pub const JOINT_Z: (f32, f32) = (FLOOR_Z + BASE_PLATE.1 + 0.06, -TOP_PLATE.1 - 0.06);
/// Force arrow scale for lift and hookload, m per N (1 m per 5 kN).
pub const BIG_FORCE_M_PER_N: f32 = 1.0 / 5000.0;
/// Force arrow scale for friction and rack force, m per N (1 m per 1 kN).
pub const SMALL_FORCE_M_PER_N: f32 = 1.0 / 1000.0;

/// How a part is shaded.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Material {
    /// Lambert + Blinn-Phong with the given specular strength and emissive fraction.
    Lit {
        /// Specular strength, 0..1.
        specular: f32,
        /// Fraction of the base colour added regardless of light, 0..1.
        emissive: f32,
    },
    /// The floor: base colour with a procedural metre grid.
    FloorGrid,
}

/// One drawn unit mesh.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Part {
    /// Which unit mesh.
    pub mesh: MeshKind,
    /// Mesh → lab transform.
    pub model: Mat4,
    /// Base colour, linear RGB.
    pub color: Vec3,
    /// Shading.
    pub material: Material,
    /// What the part is (for tests, picking and debugging).
    pub role: Role,
}

/// What a part represents. Tests use it to find parts without knowing the layout.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Role {
    /// Lab floor and things fixed to it.
    Floor,
    /// Stewart platform plates, legs and joints.
    Platform,
    /// CMC structure: deck, barrels, guides, top frame, pedestals, piping, vessels.
    Frame,
    /// Main piston rods.
    Rod,
    /// Rod seals (tinted by the friction state).
    Seal,
    /// The crown block body.
    CrownBlock,
    /// Eccentric hubs, shafts, chains.
    Equalizer,
    /// Equalizing cylinders and their rods.
    EqualizingCylinder,
    /// Rack, its teeth, the pinion and the motor.
    Drive,
    /// Travelling block, hook and load cell.
    TravellingBlock,
    /// The drill string.
    String,
    /// Lift arrow.
    LiftArrow,
    /// Friction arrow.
    FrictionArrow,
    /// Rack force arrow.
    RackArrow,
    /// Hookload arrow.
    HookArrow,
}

/// Colour palette (linear RGB, converted from sRGB hex values).
pub mod palette {
    use glam::Vec3;

    /// sRGB 0xRRGGBB → linear RGB.
    pub fn srgb(hex: u32) -> Vec3 {
        let c = |v: u32| v as f32 / 255.0;
        srgb_to_linear(Vec3::new(c((hex >> 16) & 0xff), c((hex >> 8) & 0xff), c(hex & 0xff)))
    }

    /// sRGB-encoded 0..1 components → linear.
    pub fn srgb_to_linear(c: Vec3) -> Vec3 {
        let f = |x: f32| {
            if x <= 0.04045 {
                x / 12.92
            } else {
                ((x + 0.055) / 1.055).powf(2.4)
            }
        };
        Vec3::new(f(c.x), f(c.y), f(c.z))
    }

    /// The crown block's colour (unique in the scene: tests look for it).
    pub const CROWN_BLOCK: u32 = 0xf2b705;
    /// Lift arrow colour.
    pub const LIFT: u32 = 0x2fd35a;
    /// Friction arrow colour.
    pub const FRICTION: u32 = 0xff3b30;
    /// Rack force arrow colour.
    pub const RACK: u32 = 0x19c3e6;
    /// Hookload arrow colour (unique in the 3D scene: tests look for it).
    pub const HOOK: u32 = 0xe040fb;
    /// Seal tint while stuck.
    pub const SEAL_STUCK: u32 = 0xe02020;
    /// Seal tint while sliding.
    pub const SEAL_SLIDING: u32 = 0x20c040;
    /// Floor.
    pub const FLOOR: u32 = 0x565c64;
    /// Stewart base plate and dark fittings.
    pub const DARK: u32 = 0x3a3f46;
    /// Stewart top plate.
    pub const TOP_PLATE: u32 = 0x8a96a6;
    /// Leg actuator bodies.
    pub const LEG_BODY: u32 = 0x3e4a5c;
    /// Chrome: piston rods.
    pub const CHROME: u32 = 0xdfe2e6;
    /// Structural steel: deck, guides, top frame.
    pub const STEEL: u32 = 0x55606d;
    /// Cylinder barrels and pressure vessels.
    pub const BARREL: u32 = 0xc9cdd2;
    /// Hubs, pinion, load cells.
    pub const MACHINED: u32 = 0x9aa3ad;
    /// Chains, guide shoes, hub marks.
    pub const BLACK: u32 = 0x24272b;
    /// Drive motor.
    pub const MOTOR: u32 = 0x2f5d8a;
    /// Drill string (steel rod).
    pub const STRING: u32 = 0xb8bec6;
}

/// Platform pose: `translate(0, 0, heave) · Rx(roll) · Ry(pitch)` (module docs of `render`).
pub fn platform_pose(view: &RigView) -> Mat4 {
    Mat4::from_translation(Vec3::new(0.0, 0.0, view.heave_m as f32))
        * Mat4::from_rotation_x(view.roll_rad as f32)
        * Mat4::from_rotation_y(view.pitch_rad as f32)
}

/// The six leg attachment points of the Stewart platform: (base joint in the lab frame, top joint
/// in the platform frame). Base joints come in pairs at 0°, 120°, 240° ± 15°, top joints in pairs
/// at 60°, 180°, 300° ± 15°; each base joint connects to the nearer joint of the neighbouring
/// top pair (the usual 6-6 layout).
pub fn leg_anchors() -> [(Vec3, Vec3); 6] {
    let (rb, rt) = JOINT_RADII;
    let (zb, zt) = JOINT_Z;
    let at = |r: f32, deg: f32, z: f32| {
        let a = deg.to_radians();
        Vec3::new(r * a.cos(), r * a.sin(), z)
    };
    let mut legs = [(Vec3::ZERO, Vec3::ZERO); 6];
    for k in 0..3 {
        let c = 120.0 * k as f32;
        legs[2 * k] = (at(rb, c - 15.0, zb), at(rt, c - 45.0, zt));
        legs[2 * k + 1] = (at(rb, c + 15.0, zb), at(rt, c + 45.0, zt));
    }
    legs
}

/// Inverse kinematics of the Stewart platform: the lab-frame end points (base, top) of the six
/// legs for the pose of `view`. Leg lengths are `(top − base).length()`.
pub fn leg_endpoints(view: &RigView) -> [(Vec3, Vec3); 6] {
    let pose = platform_pose(view);
    leg_anchors().map(|(b, t)| (b, pose.transform_point3(t)))
}

/// Crown block centre in the platform frame for a stroke (see the module docs of `render`).
pub fn crown_block_centre_local(stroke_m: f32) -> Vec3 {
    Vec3::new(0.0, 0.0, CROWN_BASE_Z + stroke_m + 0.5 * CROWN_HEIGHT)
}

/// Crown block centre in the lab frame.
pub fn crown_block_centre(view: &RigView) -> Vec3 {
    platform_pose(view).transform_point3(crown_block_centre_local(view.stroke_m as f32))
}

/// Bottom of the hook load cell (where the drill string starts), platform frame.
pub fn hook_point_local(stroke_m: f32) -> Vec3 {
    Vec3::new(0.0, 0.0, CROWN_BASE_Z + stroke_m - TB_HANG - TB_HEIGHT - 0.22)
}

/// Drill string anchor on the lab floor.
pub fn anchor_point() -> Vec3 {
    Vec3::new(0.0, 0.0, FLOOR_Z + 0.16)
}

/// Collects parts, transformed by a current frame (lab or platform).
struct Builder {
    parts: Vec<Part>,
    frame: Mat4,
}

const fn lit(specular: f32) -> Material {
    Material::Lit {
        specular,
        emissive: 0.0,
    }
}

/// Rotation taking +z to `dir` (unit), choosing a stable twist.
fn rot_z_to(dir: Vec3) -> Quat {
    Quat::from_rotation_arc(Vec3::Z, dir.normalize_or(Vec3::Z))
}

impl Builder {
    fn add(&mut self, mesh: MeshKind, local: Mat4, hex: u32, material: Material, role: Role) {
        self.add_linear(mesh, local, palette::srgb(hex), material, role);
    }

    fn add_linear(&mut self, mesh: MeshKind, local: Mat4, color: Vec3, material: Material, role: Role) {
        self.parts.push(Part {
            mesh,
            model: self.frame * local,
            color,
            material,
            role,
        });
    }

    /// Box centred at `c` with full size `size`, rotated by `rot` about its centre.
    fn cuboid(&mut self, c: Vec3, size: Vec3, rot: Quat, hex: u32, role: Role) {
        self.add(
            MeshKind::Cube,
            Mat4::from_scale_rotation_translation(size, rot, c),
            hex,
            lit(0.15),
            role,
        );
    }

    /// Axis-aligned box from corner `lo` to corner `hi`.
    fn aabb(&mut self, lo: Vec3, hi: Vec3, hex: u32, role: Role) {
        self.cuboid(0.5 * (lo + hi), hi - lo, Quat::IDENTITY, hex, role);
    }

    /// Cylinder of radius `r` from `a` to `b`.
    fn rod(&mut self, a: Vec3, b: Vec3, r: f32, hex: u32, material: Material, role: Role) {
        let d = b - a;
        let len = d.length();
        if len < 1e-6 {
            return;
        }
        let m = Mat4::from_scale_rotation_translation(Vec3::new(r, r, len), rot_z_to(d / len), a);
        self.add(MeshKind::Cylinder, m, hex, material, role);
    }

    /// Disc of radius `r` and thickness `t` centred at `c` with axis `axis`, turned by `angle`
    /// about its axis.
    #[allow(clippy::too_many_arguments)]
    fn disc(&mut self, c: Vec3, axis: Vec3, r: f32, t: f32, angle: f32, hex: u32, role: Role) {
        let q = rot_z_to(axis) * Quat::from_rotation_z(angle);
        let m = Mat4::from_scale_rotation_translation(Vec3::new(r, r, t), q, c - 0.5 * t * axis.normalize_or(Vec3::Z));
        self.add(MeshKind::Cylinder, m, hex, lit(0.3), role);
    }

    fn sphere(&mut self, c: Vec3, r: f32, hex: u32, role: Role) {
        self.add(
            MeshKind::Sphere,
            Mat4::from_scale_rotation_translation(Vec3::splat(r), Quat::IDENTITY, c),
            hex,
            lit(0.4),
            role,
        );
    }

    /// Force arrow from `tail` along `dir` (unit) of length `len` (shaft + cone).
    fn arrow(&mut self, tail: Vec3, dir: Vec3, len: f32, hex: u32, role: Role) {
        if len < 1e-3 {
            return;
        }
        let dir = dir.normalize_or(Vec3::Z);
        let head = (0.4 * len).min(0.14);
        let shaft = len - head;
        let mat = Material::Lit {
            specular: 0.35,
            emissive: 0.35,
        };
        if shaft > 0.0 {
            let m = Mat4::from_scale_rotation_translation(Vec3::new(0.022, 0.022, shaft), rot_z_to(dir), tail);
            self.add(MeshKind::Cylinder, m, hex, mat, role);
        }
        let m = Mat4::from_scale_rotation_translation(Vec3::new(0.06, 0.06, head), rot_z_to(dir), tail + shaft * dir);
        self.add(MeshKind::Cone, m, hex, mat, role);
    }
}

/// Builds every part of the rig for one frame.
pub fn build_scene(view: &RigView) -> Vec<Part> {
    let s = (view.stroke_m as f32).clamp(0.0, STROKE_MAX + 0.05);
    let mut b = Builder {
        parts: Vec::with_capacity(256),
        frame: Mat4::IDENTITY,
    };
    let pose = platform_pose(view);

    // ---- Lab frame: floor, base plate, legs, string anchor --------------------------------
    b.add(
        MeshKind::Plane,
        Mat4::from_scale_rotation_translation(Vec3::new(40.0, 40.0, 1.0), Quat::IDENTITY, Vec3::new(0.0, 0.0, FLOOR_Z)),
        palette::FLOOR,
        Material::FloorGrid,
        Role::Floor,
    );
    let (rb, tb) = BASE_PLATE;
    b.disc(
        Vec3::new(0.0, 0.0, FLOOR_Z + 0.5 * tb),
        Vec3::Z,
        rb,
        tb,
        0.0,
        palette::DARK,
        Role::Platform,
    );
    for (base, top) in leg_endpoints(view) {
        let d = (top - base).normalize_or(Vec3::Z);
        // Clevis blocks under the base joints.
        b.sphere(base, 0.05, palette::BLACK, Role::Platform);
        b.sphere(top, 0.045, palette::BLACK, Role::Platform);
        // Actuator: fixed-length body from the base joint, rod out to the top joint.
        let body_len = 0.55f32.min((top - base).length() * 0.75);
        b.rod(
            base,
            base + body_len * d,
            0.048,
            palette::LEG_BODY,
            lit(0.35),
            Role::Platform,
        );
        b.rod(
            base + body_len * d,
            top,
            0.024,
            palette::CHROME,
            lit(0.8),
            Role::Platform,
        );
    }
    // Anchor block and WT003 load cell on the floor.
    let anchor = anchor_point();
    b.aabb(
        Vec3::new(-0.12, -0.12, FLOOR_Z),
        Vec3::new(0.12, 0.12, FLOOR_Z + 0.08),
        palette::DARK,
        Role::Floor,
    );
    b.rod(
        Vec3::new(0.0, 0.0, FLOOR_Z + 0.08),
        anchor,
        0.035,
        palette::MACHINED,
        lit(0.4),
        Role::Floor,
    );
    // Drill string: hook (on the platform) to anchor (lab).
    let hook = pose.transform_point3(hook_point_local(s));
    b.rod(hook, anchor, 0.012, palette::STRING, lit(0.6), Role::String);
    // Hookload arrow: force of the string on the hook, along the string towards the anchor.
    let to_anchor = (anchor - hook).normalize_or(-Vec3::Z);
    let hook_n = view.hook_n as f32;
    b.arrow(
        hook,
        to_anchor * hook_n.signum(),
        hook_n.abs() * BIG_FORCE_M_PER_N,
        palette::HOOK,
        Role::HookArrow,
    );

    // ---- Platform frame: everything on the top plate ----------------------------------------
    b.frame = pose;
    let (rt, tt) = TOP_PLATE;
    b.disc(
        Vec3::new(0.0, 0.0, -0.5 * tt),
        Vec3::Z,
        rt,
        tt,
        0.0,
        palette::TOP_PLATE,
        Role::Platform,
    );
    // Deck.
    b.aabb(
        Vec3::new(-0.88, -0.30, 0.0),
        Vec3::new(0.88, 0.30, DECK_TOP),
        palette::STEEL,
        Role::Frame,
    );

    let crown_bottom = CROWN_BASE_Z + s;
    let crown_top = crown_bottom + CROWN_HEIGHT;
    for sx in [-1.0f32, 1.0] {
        let x = sx * MAIN_CYL_X;
        // Main plunger cylinder: barrel, gland (seal), rod.
        b.rod(
            Vec3::new(x, 0.0, DECK_TOP),
            Vec3::new(x, 0.0, BARREL_TOP),
            BARREL_R,
            palette::BARREL,
            lit(0.3),
            Role::Frame,
        );
        b.disc(
            Vec3::new(x, 0.0, DECK_TOP + 0.03),
            Vec3::Z,
            BARREL_R + 0.02,
            0.06,
            0.0,
            palette::STEEL,
            Role::Frame,
        );
        let seal = if view.stuck {
            palette::SEAL_STUCK
        } else {
            palette::SEAL_SLIDING
        };
        b.add(
            MeshKind::Cylinder,
            Mat4::from_scale_rotation_translation(
                Vec3::new(BARREL_R + 0.015, BARREL_R + 0.015, GLAND_H),
                Quat::IDENTITY,
                Vec3::new(x, 0.0, BARREL_TOP),
            ),
            seal,
            Material::Lit {
                specular: 0.3,
                emissive: 0.25,
            },
            Role::Seal,
        );
        b.rod(
            Vec3::new(x, 0.0, BARREL_TOP + GLAND_H),
            Vec3::new(x, 0.0, crown_bottom),
            ROD_R,
            palette::CHROME,
            lit(0.9),
            Role::Rod,
        );

        // Guide posts (the crown block rides between them) and guide shoes on the block.
        let gx = sx * 0.50;
        b.aabb(
            Vec3::new(gx - 0.03, -0.06, DECK_TOP),
            Vec3::new(gx + 0.03, 0.06, TOP_FRAME_Z),
            palette::STEEL,
            Role::Frame,
        );
        b.aabb(
            Vec3::new(sx * 0.40 - 0.03 * (1.0 - sx), -0.09, crown_bottom + 0.03),
            Vec3::new(sx * 0.40 + 0.03 * (1.0 + sx), 0.09, crown_top - 0.03),
            palette::BLACK,
            Role::Frame,
        );

        // Equalizer: hub shaft on two pedestals, large hub (chain down to the crown block, inner
        // tangent) and small hub (chain down to the equalizing cylinder, outer tangent).
        let hx = sx * HUB_X;
        let theta = view.hub_angle_rad;
        let (r1, r2) = (kinematics::r1(theta) as f32, kinematics::r2(theta) as f32);
        // Both hub pairs turn the same way as the crown block rises (chains wind on the inner side).
        let angle = -sx * view.hub_angle_rad as f32;
        for py in [-0.28f32, 0.28] {
            b.aabb(
                Vec3::new(hx - 0.05, py - 0.04, TOP_FRAME_Z + 0.12),
                Vec3::new(hx + 0.05, py + 0.04, HUB_Z + 0.05),
                palette::STEEL,
                Role::Frame,
            );
        }
        b.rod(
            Vec3::new(hx, -0.33, HUB_Z),
            Vec3::new(hx, 0.33, HUB_Z),
            0.025,
            palette::MACHINED,
            lit(0.5),
            Role::Equalizer,
        );
        let large_y = -0.05;
        let small_y = 0.15;
        b.disc(
            Vec3::new(hx, large_y, HUB_Z),
            Vec3::Y,
            r1,
            0.05,
            angle,
            palette::MACHINED,
            Role::Equalizer,
        );
        b.disc(
            Vec3::new(hx, small_y, HUB_Z),
            Vec3::Y,
            r2,
            0.05,
            angle,
            palette::MACHINED,
            Role::Equalizer,
        );
        // Marks on the hub faces (radial bars) so the rotation shows.
        for (y, r) in [(large_y - 0.028, r1), (small_y - 0.028, r2)] {
            let rot = Quat::from_rotation_y(angle);
            let c = Vec3::new(hx, y, HUB_Z) + rot * Vec3::new(0.5 * r, 0.0, 0.0);
            b.cuboid(c, Vec3::new(0.9 * r, 0.01, 0.03), rot, palette::BLACK, Role::Equalizer);
        }
        // Chain from the large hub's inner tangent to the crown block.
        let cx = hx - sx * r1;
        b.aabb(
            Vec3::new(cx - 0.012, large_y - 0.012, crown_top),
            Vec3::new(cx + 0.012, large_y + 0.012, HUB_Z),
            palette::BLACK,
            Role::Equalizer,
        );
        // Equalizing cylinder (pull cylinder standing on the deck): its rod retracts by x_eq
        // (the view's equalizer travel) while the chain from the small hub's outer tangent pays out.
        let ex = hx + sx * r2;
        let eq_barrel_top = DECK_TOP + 1.6;
        let eq_rod_top = DECK_TOP + 2.4 - view.equalizer_travel_m as f32;
        b.rod(
            Vec3::new(ex, small_y, DECK_TOP),
            Vec3::new(ex, small_y, eq_barrel_top),
            0.045,
            palette::BARREL,
            lit(0.3),
            Role::EqualizingCylinder,
        );
        b.rod(
            Vec3::new(ex, small_y, eq_barrel_top),
            Vec3::new(ex, small_y, eq_rod_top),
            0.018,
            palette::CHROME,
            lit(0.9),
            Role::EqualizingCylinder,
        );
        b.aabb(
            Vec3::new(ex - 0.012, small_y - 0.012, eq_rod_top),
            Vec3::new(ex + 0.012, small_y + 0.012, HUB_Z),
            palette::BLACK,
            Role::Equalizer,
        );
        // Bracket tying the equalizing cylinder to the guide post.
        b.aabb(
            Vec3::new(gx.min(ex), 0.0, eq_barrel_top - 0.1),
            Vec3::new(gx.max(ex), small_y, eq_barrel_top - 0.05),
            palette::STEEL,
            Role::Frame,
        );
    }

    // Top frame: two long beams along x and two cross beams over the guide posts.
    for y in [-0.28f32, 0.28] {
        b.aabb(
            Vec3::new(-0.95, y - 0.04, TOP_FRAME_Z),
            Vec3::new(0.95, y + 0.04, TOP_FRAME_Z + 0.12),
            palette::STEEL,
            Role::Frame,
        );
    }
    for x in [-0.50f32, 0.50] {
        b.aabb(
            Vec3::new(x - 0.04, -0.24, TOP_FRAME_Z),
            Vec3::new(x + 0.04, 0.24, TOP_FRAME_Z + 0.12),
            palette::STEEL,
            Role::Frame,
        );
    }

    // Crown block (its unique colour marks where the stroke puts it).
    let (hx_c, hy_c) = CROWN_HALF;
    b.add(
        MeshKind::Cube,
        Mat4::from_scale_rotation_translation(
            Vec3::new(2.0 * hx_c, 2.0 * hy_c, CROWN_HEIGHT),
            Quat::IDENTITY,
            crown_block_centre_local(s),
        ),
        palette::CROWN_BLOCK,
        lit(0.25),
        Role::CrownBlock,
    );

    // Rack on top of the crown block (moves with it), teeth on its +x face, pinion and motor on
    // a bracket on the top frame.
    b.aabb(
        Vec3::new(-0.025, -0.025, crown_top),
        Vec3::new(0.025, 0.025, crown_top + RACK_LEN),
        palette::MACHINED,
        Role::Drive,
    );
    let pitch = 0.04;
    let n_teeth = (RACK_LEN / pitch) as usize;
    for i in 0..n_teeth {
        let z = crown_top + 0.03 + i as f32 * pitch;
        b.aabb(
            Vec3::new(0.025, -0.02, z),
            Vec3::new(0.038, 0.02, z + 0.5 * pitch),
            palette::STEEL,
            Role::Drive,
        );
    }
    let px = 0.038 + PINION_R;
    let pa = view.pinion_angle_rad as f32;
    b.disc(
        Vec3::new(px, 0.0, PINION_Z),
        Vec3::Y,
        PINION_R,
        0.04,
        pa,
        palette::MACHINED,
        Role::Drive,
    );
    for k in 0..10 {
        let a = pa + k as f32 * std::f32::consts::TAU / 10.0;
        let rot = Quat::from_rotation_y(-a);
        let c = Vec3::new(px, 0.0, PINION_Z) + rot * Vec3::new(PINION_R + 0.006, 0.0, 0.0);
        b.cuboid(c, Vec3::new(0.014, 0.038, 0.014), rot, palette::STEEL, Role::Drive);
    }
    b.cuboid(
        Vec3::new(px, -0.03, PINION_Z) + Quat::from_rotation_y(-pa) * Vec3::new(0.5 * PINION_R, 0.0, 0.0),
        Vec3::new(0.8 * PINION_R, 0.01, 0.012),
        Quat::from_rotation_y(-pa),
        palette::BLACK,
        Role::Drive,
    );
    b.rod(
        Vec3::new(px, 0.02, PINION_Z),
        Vec3::new(px, 0.12, PINION_Z),
        0.04,
        palette::DARK,
        lit(0.3),
        Role::Drive,
    );
    b.rod(
        Vec3::new(px, 0.12, PINION_Z),
        Vec3::new(px, 0.32, PINION_Z),
        0.06,
        palette::MOTOR,
        lit(0.4),
        Role::Drive,
    );
    b.aabb(
        Vec3::new(px - 0.07, 0.10, TOP_FRAME_Z + 0.12),
        Vec3::new(px + 0.07, 0.32, PINION_Z - 0.06),
        palette::STEEL,
        Role::Frame,
    );
    b.aabb(
        Vec3::new(px - 0.05, 0.22, TOP_FRAME_Z + 0.12),
        Vec3::new(px + 0.05, 0.32, PINION_Z),
        palette::STEEL,
        Role::Frame,
    );

    // Travelling block on four wire falls, hook and WT002 load cell.
    let tb_top = crown_bottom - TB_HANG;
    for (wx, wy) in [(-0.07f32, -0.05f32), (0.07, -0.05), (-0.07, 0.05), (0.07, 0.05)] {
        b.rod(
            Vec3::new(wx, wy, tb_top),
            Vec3::new(wx, wy, crown_bottom),
            0.006,
            palette::BLACK,
            lit(0.2),
            Role::TravellingBlock,
        );
    }
    b.aabb(
        Vec3::new(-0.12, -0.09, tb_top - TB_HEIGHT),
        Vec3::new(0.12, 0.09, tb_top),
        palette::DARK,
        Role::TravellingBlock,
    );
    for y in [-0.095f32, 0.095] {
        b.disc(
            Vec3::new(0.0, y, tb_top - 0.5 * TB_HEIGHT),
            Vec3::Y,
            0.1,
            0.015,
            0.0,
            palette::MACHINED,
            Role::TravellingBlock,
        );
    }
    let tb_bottom = tb_top - TB_HEIGHT;
    b.rod(
        Vec3::new(0.0, 0.0, tb_bottom - 0.12),
        Vec3::new(0.0, 0.0, tb_bottom),
        0.03,
        palette::DARK,
        lit(0.3),
        Role::TravellingBlock,
    );
    b.rod(
        hook_point_local(s),
        Vec3::new(0.0, 0.0, tb_bottom - 0.12),
        0.035,
        palette::MACHINED,
        lit(0.4),
        Role::TravellingBlock,
    );

    // Accumulator, air pressure vessels and the hard pipe to the cylinders, behind the deck.
    b.rod(
        Vec3::new(0.0, 0.55, 0.0),
        Vec3::new(0.0, 0.55, 1.0),
        0.06,
        palette::BARREL,
        lit(0.4),
        Role::Frame,
    );
    for x in [-0.22f32, 0.22] {
        b.rod(
            Vec3::new(x, 0.55, 0.08),
            Vec3::new(x, 0.55, 0.78),
            0.09,
            palette::BARREL,
            lit(0.4),
            Role::Frame,
        );
        b.sphere(Vec3::new(x, 0.55, 0.78), 0.09, palette::BARREL, Role::Frame);
        b.sphere(Vec3::new(x, 0.55, 0.08), 0.09, palette::BARREL, Role::Frame);
        b.rod(
            Vec3::new(x, 0.55, 0.85),
            Vec3::new(0.0, 0.55, 0.95),
            0.012,
            palette::STEEL,
            lit(0.3),
            Role::Frame,
        );
    }
    for x in [-MAIN_CYL_X, MAIN_CYL_X] {
        b.rod(
            Vec3::new(0.0, 0.55, 0.06),
            Vec3::new(x, 0.0, DECK_TOP + 0.09),
            0.018,
            palette::STEEL,
            lit(0.3),
            Role::Frame,
        );
    }

    // ---- Force arrows on the crown block and at the seals -----------------------------------
    let lift = view.lift_n as f32;
    b.arrow(
        Vec3::new(0.22, -0.1, crown_top),
        Vec3::Z * lift.signum(),
        lift.abs() * BIG_FORCE_M_PER_N,
        palette::LIFT,
        Role::LiftArrow,
    );
    let rack = view.rack_n as f32;
    b.arrow(
        Vec3::new(-0.14, -0.1, crown_top),
        Vec3::Z * rack.signum(),
        rack.abs() * SMALL_FORCE_M_PER_N,
        palette::RACK,
        Role::RackArrow,
    );
    // Friction on the rods is −F_fric along the stroke axis.
    let fric = view.friction_n as f32;
    b.arrow(
        Vec3::new(-MAIN_CYL_X, -BARREL_R - 0.06, BARREL_TOP + 0.5 * GLAND_H),
        -Vec3::Z * fric.signum(),
        fric.abs() * SMALL_FORCE_M_PER_N,
        palette::FRICTION,
        Role::FrictionArrow,
    );
    b.parts
}

/// The normal matrix (inverse transpose of the upper 3×3) of a model matrix.
pub fn normal_matrix(model: &Mat4) -> Mat3 {
    let m = Mat3::from_mat4(*model);
    if m.determinant().abs() < 1e-12 {
        m
    } else {
        m.inverse().transpose()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parts_of(parts: &[Part], role: Role) -> Vec<Part> {
        parts.iter().copied().filter(|p| p.role == role).collect()
    }

    #[test]
    fn crown_block_sits_at_base_plus_stroke_above_the_platform() {
        for (heave, s) in [(0.0, 0.5), (0.2, 0.3), (-0.15, 1.0)] {
            let view = RigView {
                heave_m: heave,
                stroke_m: s,
                ..RigView::default()
            };
            let cb = parts_of(&build_scene(&view), Role::CrownBlock);
            assert_eq!(cb.len(), 1);
            let c = cb[0].model.transform_point3(Vec3::ZERO);
            let bottom = cb[0].model.transform_point3(Vec3::new(0.0, 0.0, -0.5));
            assert!((bottom.z - (heave as f32 + CROWN_BASE_Z + s as f32)).abs() < 1e-5);
            assert!((c - crown_block_centre(&view)).length() < 1e-5);
        }
    }

    /// Heave alone lengthens all six legs equally; a roll lengthens the legs on one side and
    /// shortens those on the other, and the top joints keep their distance from each other
    /// (rigid top plate).
    #[test]
    fn stewart_inverse_kinematics() {
        let len = |v: &RigView| leg_endpoints(v).map(|(b, t)| (t - b).length());
        let rest = len(&RigView::default());
        let up = len(&RigView {
            heave_m: 0.1,
            ..RigView::default()
        });
        for i in 0..6 {
            assert!((rest[i] - rest[0]).abs() < 1e-5, "symmetric at rest");
            assert!(up[i] > rest[i]);
        }
        // Vertical leg extent grows by exactly the heave.
        let e0 = leg_endpoints(&RigView::default());
        let e1 = leg_endpoints(&RigView {
            heave_m: 0.1,
            ..RigView::default()
        });
        for i in 0..6 {
            assert!(((e1[i].1.z - e0[i].1.z) - 0.1).abs() < 1e-5);
        }
        let rolled = RigView {
            roll_rad: 0.05,
            ..RigView::default()
        };
        let lr = len(&rolled);
        let ends = leg_endpoints(&rolled);
        for i in 0..6 {
            // Roll about x raises the +y side.
            let side = ends[i].1.y.signum();
            if ends[i].1.y.abs() > 0.1 {
                assert_eq!((lr[i] - rest[i]).signum(), side, "leg {i}");
            }
            for j in 0..6 {
                let d0 = (e0[i].1 - e0[j].1).length();
                let d1 = (ends[i].1 - ends[j].1).length();
                assert!((d0 - d1).abs() < 1e-5);
            }
        }
    }

    #[test]
    fn arrows_scale_with_force_and_flip_with_sign() {
        let arrow_tip = |parts: &[Part], role: Role| {
            let p = parts_of(parts, role);
            // The cone's apex is the arrow's tip.
            p.iter()
                .find(|p| p.mesh == MeshKind::Cone)
                .map(|c| c.model.transform_point3(Vec3::Z))
        };
        let v1 = RigView {
            hook_n: 2000.0,
            lift_n: 3000.0,
            ..RigView::default()
        };
        let v2 = RigView {
            hook_n: 4000.0,
            lift_n: -3000.0,
            ..RigView::default()
        };
        let hook = hook_point_local(0.5);
        let t1 = arrow_tip(&build_scene(&v1), Role::HookArrow).unwrap_or(Vec3::NAN);
        let t2 = arrow_tip(&build_scene(&v2), Role::HookArrow).unwrap_or(Vec3::NAN);
        assert!(((hook - t1).length() - 2000.0 * BIG_FORCE_M_PER_N).abs() < 1e-4);
        assert!(((hook - t2).length() - 4000.0 * BIG_FORCE_M_PER_N).abs() < 1e-4);
        assert!(t1.z < hook.z, "tension points down the string");
        let top = CROWN_BASE_Z + 0.5 + CROWN_HEIGHT;
        let l1 = arrow_tip(&build_scene(&v1), Role::LiftArrow).unwrap_or(Vec3::NAN);
        let l2 = arrow_tip(&build_scene(&v2), Role::LiftArrow).unwrap_or(Vec3::NAN);
        assert!((l1.z - (top + 0.6)).abs() < 1e-4 && (l2.z - (top - 0.6)).abs() < 1e-4);
        // Friction opposing an upward stroke rate (F_fric > 0) pushes the rods down.
        let vf = RigView {
            friction_n: 400.0,
            ..RigView::default()
        };
        let f = arrow_tip(&build_scene(&vf), Role::FrictionArrow).unwrap_or(Vec3::NAN);
        assert!((f.z - (BARREL_TOP + 0.5 * GLAND_H - 0.4)).abs() < 1e-4);
        // No force, no arrow.
        let v0 = RigView {
            rack_n: 0.0,
            ..RigView::default()
        };
        assert!(parts_of(&build_scene(&v0), Role::RackArrow).is_empty());
    }

    /// Whatever a log or a diverging simulation hands the renderer, building a frame must not
    /// panic.
    #[test]
    fn non_finite_input_does_not_panic() {
        for x in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 1e30, -1e30] {
            let v = RigView {
                heave_m: x,
                roll_rad: x,
                pitch_rad: x,
                stroke_m: x,
                crown_m: x,
                hub_angle_rad: x,
                pinion_angle_rad: x,
                equalizer_travel_m: x,
                lift_n: x,
                friction_n: x,
                rack_n: x,
                hook_n: x,
                p_air_pa: x,
                p_fluid_pa: x,
                stuck: true,
                time_s: x,
            };
            assert!(!build_scene(&v).is_empty());
            assert!(!crate::render::hud::build_hud(&v, 640, 480).is_empty());
        }
    }

    #[test]
    fn seals_show_the_friction_state() {
        let stuck = parts_of(
            &build_scene(&RigView {
                stuck: true,
                ..RigView::default()
            }),
            Role::Seal,
        );
        let slide = parts_of(
            &build_scene(&RigView {
                stuck: false,
                ..RigView::default()
            }),
            Role::Seal,
        );
        assert_eq!(stuck.len(), 2);
        assert!(stuck[0].color.x > stuck[0].color.y && slide[0].color.y > slide[0].color.x);
    }
}
