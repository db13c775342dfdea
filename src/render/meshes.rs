//! Procedural meshes for the mesh pipeline, in unit space.

use bytemuck::{Pod, Zeroable};
use glam::Vec3;

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct Vertex {
    pub pos: [f32; 3],
    pub normal: [f32; 3],
}

/// Blender's octahedral bone along +Y from 0 to 1, widest (radius 1 in XZ) at 0.2.
/// Flat-shaded: every face has its own vertices.
pub fn bone() -> Vec<Vertex> {
    let head = Vec3::ZERO;
    let tail = Vec3::Y;
    let ring = [Vec3::new(1.0, 0.2, 0.0), Vec3::new(0.0, 0.2, -1.0), Vec3::new(-1.0, 0.2, 0.0), Vec3::new(0.0, 0.2, 1.0)];
    let mut out = Vec::with_capacity(24);
    for i in 0..4 {
        let a = ring[i];
        let b = ring[(i + 1) % 4];
        for tri in [[head, b, a], [tail, a, b]] {
            let n = (tri[1] - tri[0]).cross(tri[2] - tri[0]).normalize();
            for p in tri {
                out.push(Vertex { pos: p.into(), normal: n.into() });
            }
        }
    }
    out
}

/// A unit UV sphere with smooth normals, as a triangle list.
pub fn sphere(stacks: usize, slices: usize) -> Vec<Vertex> {
    let point = |i: usize, j: usize| {
        let theta = std::f32::consts::PI * i as f32 / stacks as f32;
        let phi = std::f32::consts::TAU * j as f32 / slices as f32;
        Vec3::new(theta.sin() * phi.cos(), theta.cos(), theta.sin() * phi.sin())
    };
    let mut out = Vec::with_capacity(stacks * slices * 6);
    for i in 0..stacks {
        for j in 0..slices {
            let (a, b, c, d) = (point(i, j), point(i + 1, j), point(i + 1, j + 1), point(i, j + 1));
            for p in [a, c, b, a, d, c] {
                out.push(Vertex { pos: p.into(), normal: p.into() });
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bone_faces_point_outwards() {
        let v = bone();
        assert_eq!(v.len(), 24);
        for tri in v.chunks(3) {
            let c = (Vec3::from(tri[0].pos) + Vec3::from(tri[1].pos) + Vec3::from(tri[2].pos)) / 3.0;
            let axis = Vec3::new(0.0, c.y, 0.0);
            assert!(Vec3::from(tri[0].normal).dot(c - axis) > 0.0);
        }
    }

    #[test]
    fn sphere_winding_is_counter_clockwise_from_outside() {
        for tri in sphere(8, 12).chunks(3) {
            let (a, b, c) = (Vec3::from(tri[0].pos), Vec3::from(tri[1].pos), Vec3::from(tri[2].pos));
            let n = (b - a).cross(c - a);
            if n.length() > 1e-6 {
                assert!(n.dot(a + b + c) > 0.0);
            }
        }
    }
}
