//! Procedural unit meshes (box, cylinder, cone, sphere, plane) that every part of the rig is
//! built from by scaling, rotating and translating instances.

use bytemuck::{Pod, Zeroable};
use std::ops::Range;

/// One vertex of a unit mesh: position and outward normal in the mesh's own frame.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct Vertex {
    /// Position, m (before the instance transform).
    pub pos: [f32; 3],
    /// Unit outward normal.
    pub normal: [f32; 3],
}

/// The unit meshes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum MeshKind {
    /// Axis-aligned box with side 1 centred on the origin.
    Cube,
    /// Cylinder of radius 1 along +z from z = 0 to z = 1, with caps.
    Cylinder,
    /// Cone of base radius 1 at z = 0 with its apex at z = 1, with a base cap.
    Cone,
    /// Sphere of radius 1 centred on the origin.
    Sphere,
    /// Square of side 1 in the x–y plane centred on the origin, normal +z.
    Plane,
}

impl MeshKind {
    /// All kinds, in the order their index ranges are laid out.
    pub const ALL: [MeshKind; 5] = [
        MeshKind::Cube,
        MeshKind::Cylinder,
        MeshKind::Cone,
        MeshKind::Sphere,
        MeshKind::Plane,
    ];

    /// Position of the kind in [`Self::ALL`].
    pub fn index(self) -> usize {
        match self {
            MeshKind::Cube => 0,
            MeshKind::Cylinder => 1,
            MeshKind::Cone => 2,
            MeshKind::Sphere => 3,
            MeshKind::Plane => 4,
        }
    }
}

/// All unit meshes in one vertex and one index buffer.
#[derive(Debug, Clone, Default)]
pub struct MeshSet {
    /// Vertices of all meshes.
    pub vertices: Vec<Vertex>,
    /// Triangle list indices (counter-clockwise seen from outside), absolute into `vertices`.
    pub indices: Vec<u32>,
    /// Index range of each kind, in the order of [`MeshKind::ALL`].
    pub ranges: [Range<u32>; 5],
}

/// Segments around the circumference of round meshes.
const SEGMENTS: u32 = 32;

impl MeshSet {
    /// Builds all unit meshes.
    pub fn build() -> Self {
        let mut m = MeshSet::default();
        for kind in MeshKind::ALL {
            let start = m.indices.len() as u32;
            match kind {
                MeshKind::Cube => m.cube(),
                MeshKind::Cylinder => m.cylinder(),
                MeshKind::Cone => m.cone(),
                MeshKind::Sphere => m.sphere(),
                MeshKind::Plane => m.quad(
                    [[-0.5, -0.5, 0.0], [0.5, -0.5, 0.0], [0.5, 0.5, 0.0], [-0.5, 0.5, 0.0]],
                    [0.0, 0.0, 1.0],
                ),
            }
            m.ranges[kind.index()] = start..m.indices.len() as u32;
        }
        m
    }

    /// Index range of a mesh kind.
    pub fn range(&self, kind: MeshKind) -> Range<u32> {
        self.ranges[kind.index()].clone()
    }

    fn push(&mut self, pos: [f32; 3], normal: [f32; 3]) -> u32 {
        self.vertices.push(Vertex { pos, normal });
        self.vertices.len() as u32 - 1
    }

    /// A quad from four corners in counter-clockwise order seen from the side `normal` points to.
    fn quad(&mut self, c: [[f32; 3]; 4], normal: [f32; 3]) {
        let i: Vec<u32> = c.iter().map(|p| self.push(*p, normal)).collect();
        self.indices.extend_from_slice(&[i[0], i[1], i[2], i[0], i[2], i[3]]);
    }

    fn cube(&mut self) {
        let h = 0.5;
        // +x, −x, +y, −y, +z, −z faces; corners counter-clockwise seen from outside.
        self.quad([[h, -h, -h], [h, h, -h], [h, h, h], [h, -h, h]], [1.0, 0.0, 0.0]);
        self.quad([[-h, h, -h], [-h, -h, -h], [-h, -h, h], [-h, h, h]], [-1.0, 0.0, 0.0]);
        self.quad([[h, h, -h], [-h, h, -h], [-h, h, h], [h, h, h]], [0.0, 1.0, 0.0]);
        self.quad([[-h, -h, -h], [h, -h, -h], [h, -h, h], [-h, -h, h]], [0.0, -1.0, 0.0]);
        self.quad([[-h, -h, h], [h, -h, h], [h, h, h], [-h, h, h]], [0.0, 0.0, 1.0]);
        self.quad([[-h, h, -h], [h, h, -h], [h, -h, -h], [-h, -h, -h]], [0.0, 0.0, -1.0]);
    }

    fn ring(i: u32) -> (f32, f32) {
        let a = i as f32 / SEGMENTS as f32 * std::f32::consts::TAU;
        (a.cos(), a.sin())
    }

    /// A flat cap disc at height z with normal ±z.
    fn cap(&mut self, z: f32, up: bool) {
        let n = [0.0, 0.0, if up { 1.0 } else { -1.0 }];
        let centre = self.push([0.0, 0.0, z], n);
        let first = self.vertices.len() as u32;
        for i in 0..SEGMENTS {
            let (c, s) = Self::ring(i);
            self.push([c, s, z], n);
        }
        for i in 0..SEGMENTS {
            let a = first + i;
            let b = first + (i + 1) % SEGMENTS;
            if up {
                self.indices.extend_from_slice(&[centre, a, b]);
            } else {
                self.indices.extend_from_slice(&[centre, b, a]);
            }
        }
    }

    fn cylinder(&mut self) {
        let first = self.vertices.len() as u32;
        for i in 0..=SEGMENTS {
            let (c, s) = Self::ring(i);
            self.push([c, s, 0.0], [c, s, 0.0]);
            self.push([c, s, 1.0], [c, s, 0.0]);
        }
        for i in 0..SEGMENTS {
            let b0 = first + 2 * i;
            let t0 = b0 + 1;
            let b1 = b0 + 2;
            let t1 = b0 + 3;
            self.indices.extend_from_slice(&[b0, b1, t1, b0, t1, t0]);
        }
        self.cap(0.0, false);
        self.cap(1.0, true);
    }

    fn cone(&mut self) {
        // Side normals tilt up by 45° for a cone of radius 1 and height 1.
        let k = std::f32::consts::FRAC_1_SQRT_2;
        let first = self.vertices.len() as u32;
        for i in 0..=SEGMENTS {
            let (c, s) = Self::ring(i);
            self.push([c, s, 0.0], [c * k, s * k, k]);
            // One apex vertex per segment so each side facet gets its own normal direction.
            let (cm, sm) = {
                let a = (i as f32 + 0.5) / SEGMENTS as f32 * std::f32::consts::TAU;
                (a.cos(), a.sin())
            };
            self.push([0.0, 0.0, 1.0], [cm * k, sm * k, k]);
        }
        for i in 0..SEGMENTS {
            let b0 = first + 2 * i;
            let apex = b0 + 1;
            let b1 = b0 + 2;
            self.indices.extend_from_slice(&[b0, b1, apex]);
        }
        self.cap(0.0, false);
    }

    fn sphere(&mut self) {
        // Spheres are small (joints, vessel ends): a coarser tessellation is enough.
        let segs = SEGMENTS / 2;
        let rings = segs / 2;
        let first = self.vertices.len() as u32;
        for r in 0..=rings {
            let phi = r as f32 / rings as f32 * std::f32::consts::PI;
            let (sp, cp) = phi.sin_cos();
            for i in 0..=segs {
                let a = i as f32 / segs as f32 * std::f32::consts::TAU;
                let (s, c) = a.sin_cos();
                let p = [sp * c, sp * s, -cp];
                self.push(p, p);
            }
        }
        let row = segs + 1;
        for r in 0..rings {
            for i in 0..segs {
                let a = first + r * row + i;
                let b = a + 1;
                let c = a + row;
                let d = c + 1;
                // Skip the zero-area triangles at the poles.
                if r > 0 {
                    self.indices.extend_from_slice(&[a, b, d]);
                }
                if r + 1 < rings {
                    self.indices.extend_from_slice(&[a, d, c]);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    /// Every triangle's winding must agree with its vertices' normals (counter-clockwise seen from
    /// outside), or back-face culling would hide it.
    #[test]
    fn triangles_face_outwards() {
        let m = MeshSet::build();
        for kind in MeshKind::ALL {
            let r = m.range(kind);
            assert!(!r.is_empty(), "{kind:?} is empty");
            for t in m.indices[r.start as usize..r.end as usize].chunks(3) {
                let p: Vec<Vec3> = t.iter().map(|&i| Vec3::from(m.vertices[i as usize].pos)).collect();
                let n: Vec3 = t.iter().map(|&i| Vec3::from(m.vertices[i as usize].normal)).sum();
                let face = (p[1] - p[0]).cross(p[2] - p[0]);
                if face.length() > 1e-9 {
                    assert!(face.dot(n) > 0.0, "{kind:?} triangle {t:?} faces inwards");
                }
            }
        }
    }

    #[test]
    fn unit_sizes() {
        let m = MeshSet::build();
        let extent = |kind: MeshKind| {
            let r = m.range(kind);
            let mut lo = Vec3::splat(f32::MAX);
            let mut hi = Vec3::splat(f32::MIN);
            for &i in &m.indices[r.start as usize..r.end as usize] {
                let p = Vec3::from(m.vertices[i as usize].pos);
                lo = lo.min(p);
                hi = hi.max(p);
            }
            (lo, hi)
        };
        let (lo, hi) = extent(MeshKind::Cube);
        assert!((lo + Vec3::splat(0.5)).length() < 1e-6 && (hi - Vec3::splat(0.5)).length() < 1e-6);
        let (lo, hi) = extent(MeshKind::Cylinder);
        assert!((lo - Vec3::new(-1.0, -1.0, 0.0)).length() < 1e-5 && (hi - Vec3::ONE).length() < 1e-5);
        let (lo, hi) = extent(MeshKind::Sphere);
        assert!((lo + Vec3::ONE).length() < 1e-5 && (hi - Vec3::ONE).length() < 1e-5);
    }
}
