//! What to draw in one frame, independent of the GPU.

use bytemuck::{Pod, Zeroable};
use glam::{Mat4, Vec2, Vec3};

use super::camera::CameraMatrices;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Shape {
    Bone,
    Sphere,
}

#[derive(Clone, Copy, Debug)]
pub struct MeshInstance {
    pub shape: Shape,
    pub model: Mat4,
    /// Linear RGBA; alpha < 1 is drawn in the translucent pass (onion skins).
    pub color: [f32; 4],
}

/// A character's skinned mesh in one pose.
#[derive(Clone, Debug)]
pub struct Body {
    pub mesh: std::sync::Arc<crate::motion::mesh::SkinnedMesh>,
    /// Skin matrices (joint world × inverse bind), one per skeleton joint.
    pub skin: Vec<Mat4>,
    /// Multiplies the material's colour; alpha < 1 is drawn with the ghosts.
    pub tint: [f32; 4],
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct ShadowInstance {
    /// Centre on the floor (xyz) and radius (w).
    pub disc: [f32; 4],
    /// x: opacity at the centre.
    pub params: [f32; 4],
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct LineInstance {
    /// Start (xyz) and width in pixels (w).
    pub a: [f32; 4],
    pub b: [f32; 4],
    pub color: [f32; 4],
}

#[derive(Clone, Copy, Debug)]
pub struct Floor {
    pub center: Vec2,
    pub half_extent: f32,
    pub cell: f32,
    pub major_every: f32,
    pub fade_radius: f32,
    pub height: f32,
}

#[derive(Clone, Debug)]
pub struct Scene {
    pub camera: CameraMatrices,
    pub background: [f32; 4],
    pub floor: Option<Floor>,
    pub meshes: Vec<MeshInstance>,
    /// Drawn over everything (bones seen through the body).
    pub xray: Vec<MeshInstance>,
    pub bodies: Vec<Body>,
    pub shadows: Vec<ShadowInstance>,
    pub lines: Vec<LineInstance>,
}

impl Scene {
    pub fn new(camera: CameraMatrices) -> Scene {
        Scene {
            camera,
            background: [0.055, 0.06, 0.07, 1.0],
            floor: None,
            meshes: Vec::new(),
            xray: Vec::new(),
            bodies: Vec::new(),
            shadows: Vec::new(),
            lines: Vec::new(),
        }
    }

    /// A floor around `center` sized for a character `height` units tall
    /// (cells of 10 cm when the units are centimetres).
    pub fn with_floor(mut self, center: Vec2, height: f32) -> Scene {
        let cell = height / 17.0;
        self.floor = Some(Floor { center, half_extent: height * 12.0, cell, major_every: 10.0, fade_radius: height * 8.0, height: 0.0 });
        self
    }

    /// A polyline of constant pixel width.
    pub fn polyline(&mut self, points: &[Vec3], width_px: f32, color: [f32; 4]) {
        for w in points.windows(2) {
            self.lines.push(LineInstance { a: [w[0].x, w[0].y, w[0].z, width_px], b: [w[1].x, w[1].y, w[1].z, 0.0], color });
        }
    }
}

/// Colours used across the studio and the CLI (linear RGB).
pub mod palette {
    pub const BODY: [f32; 4] = [0.62, 0.66, 0.72, 1.0];
    pub const JOINT: [f32; 4] = [0.85, 0.86, 0.9, 1.0];
    pub const RESULT: [f32; 4] = [0.9, 0.38, 0.12, 1.0];
    pub const REFERENCE: [f32; 4] = [0.16, 0.42, 0.85, 1.0];
    pub const SELECTED: [f32; 4] = [1.0, 0.62, 0.05, 1.0];
    pub const KEY_GHOST: [f32; 4] = [0.3, 0.75, 0.95, 0.28];
    pub const PATH: [f32; 4] = [0.95, 0.8, 0.25, 1.0];
    pub const SKETCH: [f32; 4] = [0.2, 0.9, 0.45, 1.0];
}

/// Model matrix that maps the unit bone (0→+Y) onto `a → b` with the given radius.
pub fn bone_matrix(a: Vec3, b: Vec3, radius: f32) -> Mat4 {
    let d = b - a;
    let len = d.length();
    let rot = if len > 1e-9 { glam::Quat::from_rotation_arc(Vec3::Y, d / len) } else { glam::Quat::IDENTITY };
    Mat4::from_scale_rotation_translation(Vec3::new(radius, len.max(1e-6), radius), rot, a)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bone_matrix_maps_unit_bone_onto_segment() {
        let (a, b) = (Vec3::new(1.0, 2.0, 3.0), Vec3::new(-4.0, 5.0, 9.0));
        let m = bone_matrix(a, b, 0.5);
        assert!((m.transform_point3(Vec3::ZERO) - a).length() < 1e-5);
        assert!((m.transform_point3(Vec3::Y) - b).length() < 1e-4);
        // The widest ring is `radius` away from the axis.
        let side = m.transform_point3(Vec3::new(1.0, 0.0, 0.0)) - a;
        assert!((side.length() - 0.5).abs() < 1e-5 && side.dot(b - a).abs() < 1e-4);
    }
}
