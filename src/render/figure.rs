//! Turns a posed skeleton into scene primitives: bones, joints, the
//! character's skinned body, shadows, paths.

use std::sync::Arc;

use glam::{Mat4, Vec3};

use super::scene::{Body, MeshInstance, Scene, ShadowInstance, Shape, bone_matrix, palette};
use crate::motion::mesh::{SkinnedMesh, joint_matrices};
use crate::motion::skeleton::{Motion, Skeleton, WorldPose};

/// What of a character is drawn (View → Mesh / Bones / Both).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Show {
    /// The skinned body (the selected joint still marked).
    #[default]
    Mesh,
    Bones,
    /// The body with the bones drawn over it (x-ray).
    Both,
}

#[derive(Clone, Copy, Debug)]
pub struct FigureStyle {
    pub body: [f32; 4],
    pub joint: [f32; 4],
    pub selected: Option<usize>,
    pub shadows: bool,
}

impl Default for FigureStyle {
    fn default() -> Self {
        FigureStyle { body: palette::BODY, joint: palette::JOINT, selected: None, shadows: true }
    }
}

impl FigureStyle {
    pub fn tinted(color: [f32; 4]) -> FigureStyle {
        let joint = [color[0] * 0.6 + 0.4, color[1] * 0.6 + 0.4, color[2] * 0.6 + 0.4, color[3]];
        FigureStyle { body: color, joint, ..FigureStyle::default() }
    }

    pub fn ghost(color: [f32; 4]) -> FigureStyle {
        FigureStyle { body: color, joint: color, selected: None, shadows: false }
    }
}

/// Height of the character in its own units (vertical extent of the first frame).
pub fn character_height(m: &Motion) -> f32 {
    if m.frames() == 0 {
        return 170.0;
    }
    // Forward kinematics of the first frame only: this runs every viewport frame.
    let w = m.slice(0, 1).fk();
    let ys = w.frame_positions(0).iter().map(|p| p.y);
    let (lo, hi) = ys.fold((f32::MAX, f32::MIN), |(lo, hi), y| (lo.min(y), hi.max(y)));
    let h = hi - lo;
    if h.is_finite() && h > 1e-6 { h } else { 170.0 }
}

/// The joint that carries the character's position (below static reference nodes).
pub fn root_joint(m: &Motion) -> usize {
    crate::motion::features::FeatureConfig::detect(m, Vec3::Y).root
}

/// Axis-aligned bounds of the given frames (all joints).
pub fn bounds(world: &WorldPose, frames: impl IntoIterator<Item = usize>) -> (Vec3, Vec3) {
    let mut lo = Vec3::splat(f32::MAX);
    let mut hi = Vec3::splat(f32::MIN);
    for f in frames {
        for p in world.frame_positions(f) {
            lo = lo.min(*p);
            hi = hi.max(*p);
        }
    }
    (lo, hi)
}

/// Adds one pose. `joints` are world positions; `ends` the end sites' (may be empty).
pub fn add_pose(scene: &mut Scene, skel: &Skeleton, joints: &[Vec3], ends: &[Vec3], height: f32, style: &FigureStyle) {
    let joint_r = height * 0.018;
    let bone = |scene: &mut Scene, a: Vec3, b: Vec3| {
        let len = (b - a).length();
        if len < height * 1e-3 {
            return;
        }
        let r = (len * 0.12).clamp(height * 0.008, height * 0.03);
        scene.meshes.push(MeshInstance { shape: Shape::Bone, model: bone_matrix(a, b, r), color: style.body });
    };
    // A top joint with a single child is a reference/ground node (Bandai's
    // joint_Root): drawing its bone would spear the floor.
    let reference = |p: usize| skel.joints[p].parent.is_none() && skel.children(p).len() == 1;
    for (j, joint) in skel.joints.iter().enumerate() {
        if let Some(p) = joint.parent.filter(|&p| !reference(p)) {
            bone(scene, joints[p], joints[j]);
        }
    }
    for (e, site) in skel.end_sites.iter().enumerate() {
        if let Some(end) = ends.get(e) {
            bone(scene, joints[site.parent], *end);
        }
    }
    for (j, p) in joints.iter().enumerate() {
        if reference(j) && style.selected != Some(j) {
            continue;
        }
        let (r, color) = if style.selected == Some(j) { (joint_r * 1.7, palette::SELECTED) } else { (joint_r, style.joint) };
        scene.meshes.push(MeshInstance { shape: Shape::Sphere, model: Mat4::from_scale_rotation_translation(Vec3::splat(r), glam::Quat::IDENTITY, *p), color });
    }
    if style.shadows {
        let floor = scene.floor.map(|f| f.height).unwrap_or(0.0);
        for p in joints.iter().chain(ends) {
            let above = ((p.y - floor) / height).max(0.0);
            let strength = 0.22 * (1.0 - above).max(0.0).powi(2);
            if strength > 0.005 {
                let radius = height * (0.06 + 0.12 * above);
                scene.shadows.push(ShadowInstance { disc: [p.x, floor + height * 1e-3, p.z, radius], params: [strength, 0.0, 0.0, 0.0] });
            }
        }
    }
}

/// Adds frame `f` as `show` says: the skinned `body` (tinted by
/// `style.body` when the style is not the default one, translucent for
/// ghosts), the bones, or both with the bones seen through the body. Without
/// a body the bones are drawn whatever `show` says.
#[allow(clippy::too_many_arguments)]
pub fn add_character(
    scene: &mut Scene,
    m: &Motion,
    world: &WorldPose,
    f: usize,
    height: f32,
    style: &FigureStyle,
    body: Option<&Arc<SkinnedMesh>>,
    show: Show,
) {
    let Some(mesh) = body.filter(|_| show != Show::Bones && world.frames() > f) else {
        return add_frame(scene, m, world, f, height, style);
    };
    let tint = if style.body == palette::BODY {
        [1.0, 1.0, 1.0, 1.0]
    } else {
        [style.body[0] / palette::BODY[0], style.body[1] / palette::BODY[1], style.body[2] / palette::BODY[2], style.body[3]]
    };
    scene.bodies.push(Body { mesh: mesh.clone(), skin: mesh.skin_matrices(&joint_matrices(world, f)), tint });
    let ghost = style.body[3] < 0.999;
    if ghost {
        return;
    }
    // Shadows and the bones (over the body, or only the selected joint).
    let mut bones = Scene::new(scene.camera);
    bones.floor = scene.floor;
    add_frame(&mut bones, m, world, f, height, style);
    scene.shadows.extend(bones.shadows);
    let xray = |c: [f32; 4]| [c[0], c[1], c[2], 0.85];
    for mut mi in bones.meshes {
        let selected = mi.color == palette::SELECTED;
        if show == Show::Both || selected {
            mi.color = if selected { mi.color } else { xray(mi.color) };
            scene.xray.push(mi);
        }
    }
}

/// Adds frame `f` of a motion whose forward kinematics is `world`.
pub fn add_frame(scene: &mut Scene, m: &Motion, world: &WorldPose, f: usize, height: f32, style: &FigureStyle) {
    let ends = m.end_site_positions(world, f);
    add_pose(scene, &m.skeleton, world.frame_positions(f), &ends, height, style);
}

/// The root's path projected on the floor, lifted a hair to avoid z-fighting.
pub fn root_path(world: &WorldPose, root: usize, frames: std::ops::Range<usize>, lift: f32) -> Vec<Vec3> {
    frames
        .map(|f| {
            let p = world.frame_positions(f)[root];
            Vec3::new(p.x, lift, p.z)
        })
        .collect()
}
