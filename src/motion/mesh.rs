//! A skinned mesh bound to a skeleton: what a character looks like, for the
//! viewport, `nemf render` and export. In the core because the readers (FBX,
//! glTF), the body generated for bare rigs and the renderer all share it.
//!
//! Linear-blend skinning: a vertex moves with up to four joints, each by
//! that joint's world transform now times its inverse bind matrix (mesh
//! space → the joint's space when the mesh was bound).

use glam::{Mat4, Quat, Vec2, Vec3};

use super::skeleton::{Motion, Skeleton, WorldPose};

/// One vertex: where it is in the bind pose and which joints move it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SkinVertex {
    pub position: Vec3,
    pub normal: Vec3,
    pub uv: Vec2,
    /// Skeleton joint indices; weights sum to 1 (unused slots weigh 0).
    pub joints: [u32; 4],
    pub weights: [f32; 4],
}

/// An RGBA8 image (a base-colour texture).
#[derive(Clone, Debug, PartialEq)]
pub struct Texture {
    pub width: u32,
    pub height: u32,
    pub rgba: Vec<u8>,
}

/// The part of a mesh drawn with one material.
#[derive(Clone, Debug, PartialEq)]
pub struct Part {
    /// Triangles: three vertex indices each.
    pub indices: Vec<u32>,
    /// Linear RGBA.
    pub base_color: [f32; 4],
    pub texture: Option<std::sync::Arc<Texture>>,
}

/// A character's skin: vertices, the parts drawn with each material, and
/// each skeleton joint's inverse bind matrix.
#[derive(Clone, Debug, PartialEq)]
pub struct SkinnedMesh {
    pub vertices: Vec<SkinVertex>,
    pub parts: Vec<Part>,
    /// One per skeleton joint (identity for joints no vertex follows).
    pub inverse_bind: Vec<Mat4>,
}

/// The largest four of `influences` (joint, weight), renormalised to sum 1;
/// none (or all zero) binds to `fallback`.
pub fn top_four(influences: &[(u32, f32)], fallback: u32) -> ([u32; 4], [f32; 4]) {
    let mut v: Vec<(u32, f32)> = influences.iter().copied().filter(|(_, w)| w.is_finite() && *w > 0.0).collect();
    v.sort_by(|a, b| b.1.total_cmp(&a.1));
    v.truncate(4);
    let sum: f32 = v.iter().map(|x| x.1).sum();
    if v.is_empty() || sum <= 0.0 {
        return ([fallback, 0, 0, 0], [1.0, 0.0, 0.0, 0.0]);
    }
    let (mut j, mut w) = ([0u32; 4], [0f32; 4]);
    for (k, (joint, weight)) in v.into_iter().enumerate() {
        j[k] = joint;
        w[k] = weight / sum;
    }
    (j, w)
}

/// Each joint's world transform at frame `f` (rotation and position; the
/// skeleton has no scale).
pub fn joint_matrices(world: &WorldPose, f: usize) -> Vec<Mat4> {
    world.frame_rotations(f).iter().zip(world.frame_positions(f)).map(|(r, p)| Mat4::from_rotation_translation(*r, *p)).collect()
}

impl SkinnedMesh {
    /// The matrices the vertices are skinned by: joint world × inverse bind.
    pub fn skin_matrices(&self, joints: &[Mat4]) -> Vec<Mat4> {
        self.inverse_bind.iter().enumerate().map(|(j, ib)| joints.get(j).copied().unwrap_or(Mat4::IDENTITY) * *ib).collect()
    }

    /// Skinned vertex positions on the CPU: the reference the GPU's
    /// skinning is tested against, and what picking and bounds use.
    pub fn skin(&self, skin: &[Mat4]) -> Vec<Vec3> {
        self.vertices
            .iter()
            .map(|v| {
                let mut p = Vec3::ZERO;
                for k in 0..4 {
                    if v.weights[k] > 0.0 {
                        let m = skin.get(v.joints[k] as usize).copied().unwrap_or(Mat4::IDENTITY);
                        p += m.transform_point3(v.position) * v.weights[k];
                    }
                }
                p
            })
            .collect()
    }

    pub fn triangles(&self) -> usize {
        self.parts.iter().map(|p| p.indices.len() / 3).sum()
    }

    /// Whether every index names a vertex and every joint a skeleton joint.
    pub fn check(&self, joints: usize) -> Result<(), String> {
        if self.inverse_bind.len() != joints {
            return Err(format!("{} inverse bind matrices for {joints} joints", self.inverse_bind.len()));
        }
        let n = self.vertices.len() as u32;
        if let Some(i) = self.parts.iter().flat_map(|p| &p.indices).find(|&&i| i >= n) {
            return Err(format!("index {i} of {n} vertices"));
        }
        if let Some(v) = self.vertices.iter().find(|v| v.joints.iter().zip(v.weights).any(|(&j, w)| w > 0.0 && j as usize >= joints)) {
            return Err(format!("a vertex follows joint {:?} of {joints}", v.joints));
        }
        Ok(())
    }
}

/// Rest pose world transforms of a skeleton (offsets, no rotation).
fn rest(skel: &Skeleton) -> Vec<Vec3> {
    let mut p = vec![Vec3::ZERO; skel.len()];
    for (j, joint) in skel.joints.iter().enumerate() {
        p[j] = joint.parent.map_or(Vec3::ZERO, |q| p[q]) + joint.offset;
    }
    p
}

/// A body for a rig that has no mesh (BVH): a smooth tube around every bone
/// with rounded ends, its radius from the bone's length and the character's
/// size (thicker along the spine), skinned to the bone's joint and blended
/// into the next bone's near the joint between them, so the body bends
/// without cracks. Bound in the rest pose of the skeleton.
pub fn mannequin(m: &Motion) -> SkinnedMesh {
    mannequin_with(m, 12, 8)
}

/// [`mannequin`] with `sides` vertices around each tube and `rings` rings
/// along it (a denser body for benchmarks).
pub fn mannequin_with(m: &Motion, sides: usize, rings: usize) -> SkinnedMesh {
    let (sides, rings) = (sides.max(3), rings.max(2));
    let skel = &m.skeleton;
    let n = skel.len();
    let rest_pos = rest(skel);
    let (lo, hi) = rest_pos.iter().fold((f32::MAX, f32::MIN), |(lo, hi), p| (lo.min(p.y), hi.max(p.y)));
    let height = if hi - lo > 1e-6 { hi - lo } else { crate::motion::units::units_to_cm(m).recip() * 170.0 };
    let children: Vec<Vec<usize>> = (0..n).map(|j| skel.children(j)).collect();
    // A top joint with one child is a reference/ground node: no bone from it.
    let reference = |p: usize| skel.joints[p].parent.is_none() && children[p].len() == 1;
    let mut vertices = Vec::new();
    let mut indices = Vec::new();
    let (n_sides, n_rings) = (sides, rings);
    // Bones to each joint, then to each end site (the head's top, toe and finger tips).
    let helper = |j: usize| {
        let n = skel.joints[j].name.to_ascii_lowercase();
        n.contains("ik") && (n.ends_with("ik") || n.contains("ik_") || n.contains("_ik")) || ["ctrl", "control", "pole", "target"].iter().any(|w| n.contains(w))
    };
    let segments: Vec<(usize, Option<usize>, Vec3)> = (0..n)
        .filter_map(|j| skel.joints[j].parent.filter(|&p| !reference(p) && !helper(j) && !helper(p)).map(|p| (p, Some(j), rest_pos[j])))
        .chain(skel.end_sites.iter().filter(|e| !helper(e.parent)).map(|e| (e.parent, None, rest_pos[e.parent] + e.offset)))
        .collect();
    for (p, child, b) in segments {
        let a = rest_pos[p];
        let len = (b - a).length();
        if len < height * 0.01 {
            continue;
        }
        let torso = children[p].len() >= 2 || child.is_some_and(|j| children[j].len() >= 3);
        let r = match child {
            None => (len * 0.45).clamp(height * 0.015, height * 0.065),
            Some(_) if torso => (len * 0.45).clamp(height * 0.05, height * 0.09),
            Some(_) => (len * 0.16).clamp(height * 0.018, height * 0.055),
        };
        let axis = (b - a) / len;
        let side = axis.any_orthonormal_vector();
        let up = axis.cross(side);
        let grand = skel.joints[p].parent.filter(|&g| !reference(g));
        let base = vertices.len() as u32;
        // Rings from a hemisphere cap at `a` through the tube to a cap at `b`.
        let profile: Vec<(f32, f32)> = (0..=n_rings)
            .map(|i| {
                let t = i as f32 / n_rings as f32;
                // Along the bone (0 at a, 1 at b) and the radius there.
                let s = -0.35 + 1.7 * t;
                let along = s.clamp(0.0, 1.0);
                let cap = if s < 0.0 {
                    (1.0 - (s / 0.35).powi(2)).max(0.0).sqrt()
                } else if s > 1.0 {
                    (1.0 - ((s - 1.0) / 0.35).powi(2)).max(0.0).sqrt()
                } else {
                    1.0
                };
                let taper = 1.0 - 0.15 * along;
                (s, cap * taper)
            })
            .collect();
        for &(s, rr) in &profile {
            // Near the parent joint the skin blends into the bone above.
            let w_up = if s < 0.15 { ((0.15 - s) / 0.5).clamp(0.0, 0.5) } else { 0.0 };
            let mut influences = vec![(p as u32, 1.0 - w_up)];
            if let Some(g) = grand {
                influences.push((g as u32, w_up));
            }
            let (js, ws) = top_four(&influences, p as u32);
            // The ring's centre (on the bone, or along it in a cap) and how far
            // its normals lean along the bone.
            let centre = if (0.0..=1.0).contains(&s) {
                a + (b - a) * s
            } else if s < 0.0 {
                a + axis * (s / 0.35) * r
            } else {
                b + axis * ((s - 1.0) / 0.35) * r
            };
            let normal_axis = if s < 0.0 {
                -(1.0 - rr * rr).max(0.0).sqrt()
            } else if s > 1.0 {
                (1.0 - rr * rr).max(0.0).sqrt()
            } else {
                0.0
            };
            for k in 0..n_sides {
                let ang = k as f32 / n_sides as f32 * std::f32::consts::TAU;
                let radial = side * ang.cos() + up * ang.sin();
                let normal = (radial * rr + axis * normal_axis).normalize_or_zero();
                vertices.push(SkinVertex {
                    position: centre + radial * (r * rr),
                    normal,
                    uv: Vec2::new(k as f32 / n_sides as f32, s),
                    joints: js,
                    weights: ws,
                });
            }
        }
        for i in 0..n_rings as u32 {
            for k in 0..n_sides as u32 {
                let k1 = (k + 1) % n_sides as u32;
                let (a0, a1) = (base + i * n_sides as u32 + k, base + i * n_sides as u32 + k1);
                let (b0, b1) = (a0 + n_sides as u32, a1 + n_sides as u32);
                indices.extend_from_slice(&[a0, a1, b1, a0, b1, b0]);
            }
        }
    }
    let inverse_bind = rest_pos.iter().map(|p| Mat4::from_rotation_translation(Quat::IDENTITY, *p).inverse()).collect();
    SkinnedMesh { vertices, parts: vec![Part { indices, base_color: [0.62, 0.66, 0.72, 1.0], texture: None }], inverse_bind }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motion::skeleton::{Joint, Skeleton};

    fn arm() -> Motion {
        let j = |name: &str, parent: Option<usize>, off: Vec3| Joint { name: name.into(), parent, offset: off, channels: vec![] };
        let skeleton = Skeleton {
            joints: vec![
                j("hips", None, Vec3::new(0.0, 100.0, 0.0)),
                j("spine", Some(0), Vec3::new(0.0, 50.0, 0.0)),
                j("head", Some(1), Vec3::new(0.0, 30.0, 0.0)),
            ],
            end_sites: vec![],
        };
        let rotations = vec![Quat::IDENTITY, Quat::IDENTITY, Quat::IDENTITY, Quat::IDENTITY, Quat::from_rotation_z(1.0), Quat::IDENTITY];
        let translations = [skeleton.joints.iter().map(|j| j.offset).collect::<Vec<_>>(), skeleton.joints.iter().map(|j| j.offset).collect()].concat();
        Motion { skeleton, fps: 30.0, rotations, translations }
    }

    #[test]
    fn the_four_largest_weights_are_kept_and_renormalised() {
        let (j, w) = top_four(&[(1, 0.1), (2, 0.4), (3, 0.05), (4, 0.3), (5, 0.15)], 0);
        assert_eq!(j, [2, 4, 5, 1]);
        let sum: f32 = w.iter().sum();
        assert!((sum - 1.0).abs() < 1e-6 && (w[0] - 0.4 / 0.95).abs() < 1e-6);
        assert_eq!(top_four(&[(3, 0.0), (4, f32::NAN)], 7), ([7, 0, 0, 0], [1.0, 0.0, 0.0, 0.0]));
    }

    #[test]
    fn the_mannequin_is_bound_in_the_rest_pose_and_follows_the_bones() {
        let m = arm();
        let body = mannequin(&m);
        body.check(m.joints()).unwrap();
        assert!(body.triangles() > 100);
        // Frame 0 is the rest pose: skinning leaves every vertex in place.
        let w = m.fk();
        let at0 = body.skin(&body.skin_matrices(&joint_matrices(&w, 0)));
        for (v, p) in body.vertices.iter().zip(&at0) {
            assert!((v.position - *p).length() < 1e-3);
        }
        // Frame 1 bends the spine: the head's bone moves with it, the vertices
        // bound to the spine alone turn about the spine joint.
        let at1 = body.skin(&body.skin_matrices(&joint_matrices(&w, 1)));
        let spine_at = w.frame_positions(1)[1];
        for ((v, p0), p1) in body.vertices.iter().zip(&at0).zip(&at1) {
            if v.joints[0] == 1 && v.weights[0] == 1.0 {
                let d0 = (*p0 - Vec3::new(0.0, 150.0, 0.0)).length();
                assert!(((*p1 - spine_at).length() - d0).abs() < 1e-2, "a rigid vertex keeps its distance to its joint");
            }
        }
    }
}
