//! FBX import through the ufbx library (binary and ASCII FBX 6.1–7.7; its
//! C code is compiled by the `ufbx` crate), not a parser of ours.
//!
//! The skeleton is every bone node and every node a skin binds to, with the
//! nodes between them (a file with bones under two roots, such as a game rig
//! with IK helpers beside the hips, gets their common ancestor as the root).
//! Each animation stack (take) is a clip sampled at the file's frame rate.
//! World transforms are composed here from ufbx's local transforms, so the
//! nodes above the skeleton (an exporter's armature object) and every node's
//! scale are baked in and the joints stand where the file shows them:
//! Y up, lengths in the file's own units (centimetres for most FBX).

use std::path::Path;

use glam::{DMat3, DMat4, DQuat, DVec3, Quat, Vec3};

mod mesh;

pub use mesh::load_mesh;

use super::{AnimationInfo, AnimationPick};
use crate::motion::rotation::{Axis, EulerOrder};
use crate::motion::skeleton::{Channel, Joint, Motion, Skeleton};

#[derive(Debug, thiserror::Error)]
pub enum FbxError {
    #[error("{0}:0: cannot read the FBX file: {1}")]
    Read(String, String),
    #[error("{0}:0: {1}")]
    Unsupported(String, String),
    #[error("{0}:0: no animation {1} in the file (it has: {2})")]
    NoSuchAnimation(String, String, String),
}

/// The largest FBX file read (larger ones are refused before reading).
pub const MAX_FILE_BYTES: u64 = 2 << 30;

/// Memory ufbx may use for its scene and for its work while loading: 256
/// times the file's size, at least 512 MiB and at most 4 GiB. A few
/// hundred kilobytes can declare an array of billions of elements; bounded
/// by the file, such a file is an error rather than gigabytes taken (the
/// fuzzer found one: 126 kB asking for 3.96 GB). Real scenes, their
/// compressed arrays inflated, stay well inside it.
fn memory_limit(file_bytes: usize) -> usize {
    file_bytes.saturating_mul(256).clamp(512 << 20, 4 << 30)
}

/// A loaded FBX scene with its skeleton chosen.
struct Fbx {
    scene: ufbx::SceneRoot,
    /// Scene node index (`typed_id`) of each joint, parents first.
    nodes: Vec<usize>,
    /// Parent joint of each joint.
    parents: Vec<Option<usize>>,
    /// Scene nodes from the scene root down to the skeleton's root (its
    /// ancestors, baked into the root), root first.
    above: Vec<usize>,
    fps: f64,
    /// The file's size: how many joint samples it may ask for ([`max_samples`]).
    file_bytes: usize,
}

/// Joint samples (frames × joints) an animation of a file of `file_bytes`
/// may be sampled into: 256 per byte, at least a million, at most
/// [`super::gltf::MAX_SAMPLES`]. A few kilobytes can declare a take of
/// hours over a rest pose (the fuzzer found 8.7 kB asking for 3 000 001
/// frames: seconds of work and hundreds of megabytes); a real take of that
/// length keys its joints and is that much larger.
fn max_samples(file_bytes: usize) -> usize {
    file_bytes.saturating_mul(256).clamp(1_000_000, super::gltf::MAX_SAMPLES)
}

fn read_bytes(path: &Path) -> Result<Vec<u8>, FbxError> {
    let p = path.display().to_string();
    let size = std::fs::metadata(path).map_err(|e| FbxError::Read(p.clone(), e.to_string()))?.len();
    if size > MAX_FILE_BYTES {
        return Err(FbxError::Unsupported(p, format!("the file is {:.1} GB; at most {} GB is read", size as f64 / 1e9, MAX_FILE_BYTES >> 30)));
    }
    std::fs::read(path).map_err(|e| FbxError::Read(p, e.to_string()))
}

/// ufbx's scene of a file's bytes; `name` is the file (errors name it, and
/// textures are found beside it).
fn read_scene(bytes: &[u8], name: &str) -> Result<ufbx::SceneRoot, FbxError> {
    let p = name.to_string();
    let limit = || ufbx::AllocatorOpts { memory_limit: memory_limit(bytes.len()), ..Default::default() };
    let opts = ufbx::LoadOpts {
        temp_allocator: limit(),
        result_allocator: limit(),
        target_axes: ufbx::CoordinateAxes::right_handed_y_up(),
        // The file's own units: lengths stay as the file has them.
        target_unit_meters: 0.0,
        space_conversion: ufbx::SpaceConversion::ModifyGeometry,
        inherit_mode_handling: ufbx::InheritModeHandling::Compensate,
        generate_missing_normals: true,
        filename: name.into(),
        ..Default::default()
    };
    ufbx::load_memory(bytes, opts).map_err(|e| FbxError::Read(p, ufbx_message(&e)))
}

/// ufbx's error as one line: what failed, and where when it says.
fn ufbx_message(e: &ufbx::Error) -> String {
    let what: &str = &e.description;
    let what = if what.is_empty() { "unknown error" } else { what };
    match e.info().trim() {
        "" => what.to_string(),
        info => format!("{what} ({info})"),
    }
}

impl Fbx {
    fn open(path: &Path) -> Result<Fbx, FbxError> {
        Fbx::parse(&read_bytes(path)?, &path.display().to_string())
    }

    fn parse(bytes: &[u8], p: &str) -> Result<Fbx, FbxError> {
        let scene = read_scene(bytes, p)?;
        let p = p.to_string();
        let n = scene.nodes.len();
        let parent: Vec<Option<usize>> = (&scene.nodes).into_iter().map(|x| x.parent.as_deref().map(|q| q.element.typed_id as usize)).collect();
        // Bones, and the nodes skins bind to (exporters also skin to nulls).
        let mut marked = vec![false; n];
        for node in &scene.nodes {
            if node.bone.is_some() && !node.is_root {
                marked[node.element.typed_id as usize] = true;
            }
        }
        for c in &scene.skin_clusters {
            if let Some(b) = c.bone_node.as_deref()
                && !b.is_root
            {
                marked[b.element.typed_id as usize] = true;
            }
        }
        if !marked.iter().any(|&m| m) {
            let what = if scene.meshes.is_empty() {
                "no skeleton: the file has no bone and no skinned node to animate"
            } else {
                "a mesh but no skin and no skeleton: nothing to animate"
            };
            return Err(FbxError::Unsupported(p, what.into()));
        }
        let ancestors = |i: usize| {
            let mut out = vec![];
            let mut q = parent[i];
            while let Some(a) = q {
                out.push(a);
                q = parent[a];
            }
            out
        };
        // Nodes between two marked ones are joints too.
        let mut joint = marked.clone();
        for i in (0..n).filter(|&i| marked[i]) {
            let up = ancestors(i);
            if let Some(k) = up.iter().position(|&a| marked[a]) {
                up[..k].iter().for_each(|&a| joint[a] = true);
            }
        }
        // One root: the common ancestor of the top joints when there are several.
        let tops: Vec<usize> = (0..n).filter(|&i| joint[i] && ancestors(i).iter().all(|&a| !joint[a])).collect();
        if tops.len() > 1 {
            let chains: Vec<Vec<usize>> = tops.iter().map(|&t| ancestors(t)).collect();
            let common = chains[0].iter().copied().find(|a| chains.iter().all(|c| c.contains(a)));
            let Some(common) = common else {
                return Err(FbxError::Unsupported(p, "the skeleton's bones have no common parent node".into()));
            };
            joint[common] = true;
            for (t, c) in tops.iter().zip(&chains) {
                let k = c.iter().position(|&a| a == common).unwrap_or(0);
                c[..k].iter().for_each(|&a| joint[a] = true);
                joint[*t] = true;
            }
        }
        // Depth first in the file's child order (as BVH lists joints).
        let root = (0..n).find(|&i| joint[i] && ancestors(i).iter().all(|&a| !joint[a])).unwrap_or(0);
        let mut nodes: Vec<usize> = Vec::new();
        let mut stack = vec![root];
        while let Some(i) = stack.pop() {
            nodes.push(i);
            let kids: Vec<usize> = (&scene.nodes[i].children).into_iter().map(|c| c.element.typed_id as usize).filter(|&c| joint[c]).collect();
            stack.extend(kids.into_iter().rev());
        }
        let mut index = vec![None; n];
        nodes.iter().enumerate().for_each(|(k, &i)| index[i] = Some(k));
        let parents: Vec<Option<usize>> = nodes.iter().map(|&i| ancestors(i).into_iter().find_map(|a| index[a])).collect();
        let mut above = ancestors(root);
        above.reverse();
        let fps = scene.settings.frames_per_second;
        let fps = if fps.is_finite() && fps > 0.0 && fps <= 10_000.0 { fps } else { 30.0 };
        Ok(Fbx { scene, nodes, parents, above, fps, file_bytes: bytes.len() })
    }

    fn animations(&self) -> Vec<AnimationInfo> {
        (&self.scene.anim_stacks)
            .into_iter()
            .map(|s| AnimationInfo { name: s.element.name.to_string(), frames: frame_count(s.time_begin, s.time_end, self.fps), fps: self.fps as f32 })
            .collect()
    }

    /// The stack `pick` names (None: the file has no animation at all).
    fn stack(&self, pick: &AnimationPick, p: &str) -> Result<Option<usize>, FbxError> {
        let names: Vec<String> = (&self.scene.anim_stacks).into_iter().map(|s| s.element.name.to_string()).collect();
        match pick.find(&names) {
            Some(i) => Ok(Some(i)),
            None if names.is_empty() && *pick == AnimationPick::First => Ok(None),
            None => Err(FbxError::NoSuchAnimation(p.into(), pick.to_string(), if names.is_empty() { "none".into() } else { names.join(", ") })),
        }
    }

    /// World matrices of every joint, at `time` of `anim` (None: the file's
    /// static pose).
    fn world(&self, anim: Option<&ufbx::Anim>, time: f64) -> Vec<DMat4> {
        let local = |i: usize| -> DMat4 {
            let node = &self.scene.nodes[i];
            let t = match anim {
                Some(a) => ufbx::evaluate_transform(a, node, time),
                None => node.local_transform,
            };
            let (s, r, tr) = (t.scale, t.rotation, t.translation);
            DMat4::from_scale_rotation_translation(DVec3::new(s.x, s.y, s.z), DQuat::from_xyzw(r.x, r.y, r.z, r.w).normalize(), DVec3::new(tr.x, tr.y, tr.z))
        };
        let base = self.above.iter().fold(DMat4::IDENTITY, |m, &i| m * local(i));
        let mut world: Vec<DMat4> = Vec::with_capacity(self.nodes.len());
        for (k, &i) in self.nodes.iter().enumerate() {
            let parent = self.parents[k].map_or(base, |q| world[q]);
            // Nodes between a joint and its parent joint are joints too, so
            // the parent's world is the whole chain above.
            world.push(parent * local(i));
        }
        world
    }

    fn skeleton(&self, rest: &[(Quat, Vec3)]) -> Skeleton {
        let rot: Vec<Channel> = EulerOrder([Axis::Z, Axis::X, Axis::Y]).0.iter().map(|&a| Channel::Rotation(a)).collect();
        let pos: Vec<Channel> = [Axis::X, Axis::Y, Axis::Z].into_iter().map(Channel::Position).collect();
        let joints = self
            .nodes
            .iter()
            .enumerate()
            .map(|(k, &i)| {
                let name = self.scene.nodes[i].element.name.to_string();
                let name = if name.is_empty() { format!("joint{k}") } else { name };
                let channels = if self.parents[k].is_none() { pos.iter().chain(&rot).copied().collect() } else { rot.clone() };
                Joint { name, parent: self.parents[k], offset: rest[k].1, channels }
            })
            .collect();
        Skeleton { joints, end_sites: vec![] }
    }

    /// Local rotations and translations of our joints from world matrices.
    fn locals(&self, world: &[DMat4]) -> Vec<(Quat, Vec3)> {
        let frames: Vec<(DQuat, DVec3)> = world.iter().map(rigid).collect();
        frames
            .iter()
            .enumerate()
            .map(|(k, &(r, p))| {
                let (lr, lt) = match self.parents[k] {
                    Some(q) => {
                        let (pr, pp) = frames[q];
                        (pr.inverse() * r, pr.inverse() * (p - pp))
                    }
                    None => (r, p),
                };
                (lr.normalize().as_quat(), lt.as_vec3())
            })
            .collect()
    }
}

/// The rotation and position of an affine matrix (its scale, shear and a
/// mirroring axis removed).
fn rigid(m: &DMat4) -> (DQuat, DVec3) {
    let (x, y) = (m.x_axis.truncate(), m.y_axis.truncate());
    let x = x.try_normalize().unwrap_or(DVec3::X);
    let y = (y - x * x.dot(y)).try_normalize().unwrap_or_else(|| x.any_orthonormal_vector());
    let z = x.cross(y);
    (DQuat::from_mat3(&DMat3::from_cols(x, y, z)), m.w_axis.truncate())
}

fn frame_count(begin: f64, end: f64, fps: f64) -> usize {
    let d = end - begin;
    if d.is_finite() && d > 0.0 { ((d * fps).round().min(1e9) as usize) + 1 } else { 1 }
}

/// The animations of an FBX file: each stack's name, frames and rate.
pub fn animations(path: &Path) -> Result<Vec<AnimationInfo>, FbxError> {
    Ok(Fbx::open(path)?.animations())
}

/// Reads the skeleton of an FBX file and the animation `pick` names,
/// sampled at `fps` (None: the file's rate). A file without animations
/// gives its static pose as one frame.
pub fn load(path: &Path, fps: Option<f32>, pick: &AnimationPick) -> Result<Motion, FbxError> {
    let p = path.display().to_string();
    let fbx = Fbx::open(path)?;
    let stack = fbx.stack(pick, &p)?;
    fbx.motion(stack, fps, &p)
}

/// [`load`] from a file's bytes (`name` names it in errors).
pub fn parse(bytes: &[u8], name: &str, fps: Option<f32>, pick: &AnimationPick) -> Result<Motion, FbxError> {
    let fbx = Fbx::parse(bytes, name)?;
    let stack = fbx.stack(pick, name)?;
    fbx.motion(stack, fps, name)
}

/// Every animation of an FBX file with its name (a file without any: its
/// static pose, named "rest pose"), read from one parse of the file.
pub fn load_all(path: &Path, fps: Option<f32>) -> Result<Vec<(String, Motion)>, FbxError> {
    let fbx = Fbx::open(path)?;
    fbx.clips(fps, &path.display().to_string())
}

/// [`load`] and [`load_mesh`] from one parse of the file (what `nemf
/// render` takes); a mesh that cannot be built is None, as in
/// [`load_all_with_mesh`].
pub fn load_with_mesh(path: &Path, fps: Option<f32>, pick: &AnimationPick) -> Result<(Motion, Option<crate::motion::mesh::SkinnedMesh>), FbxError> {
    let p = path.display().to_string();
    let fbx = Fbx::open(path)?;
    let stack = fbx.stack(pick, &p)?;
    let m = fbx.motion(stack, fps, &p)?;
    let mesh = crate::catch_quietly(std::panic::AssertUnwindSafe(|| fbx.meshes())).ok().flatten();
    Ok((m, mesh))
}

/// [`load_all`] and [`load_mesh`] from one parse of the file (what opening
/// a character takes). A mesh that cannot be built leaves the clips: the
/// caller then draws a body generated from the bones.
pub fn load_all_with_mesh(path: &Path, fps: Option<f32>) -> Result<super::Character, FbxError> {
    let fbx = Fbx::open(path)?;
    let clips = fbx.clips(fps, &path.display().to_string())?;
    let mesh = crate::catch_quietly(std::panic::AssertUnwindSafe(|| fbx.meshes())).ok().flatten();
    Ok((clips, mesh))
}

impl Fbx {
    /// Every animation stack as a named clip (a file without any: its static
    /// pose, named "rest pose").
    fn clips(&self, fps: Option<f32>, p: &str) -> Result<Vec<(String, Motion)>, FbxError> {
        let names: Vec<String> = self.animations().into_iter().map(|a| a.name).collect();
        if names.is_empty() {
            return Ok(vec![("rest pose".into(), self.motion(None, fps, p)?)]);
        }
        names.into_iter().enumerate().map(|(i, n)| Ok((n, self.motion(Some(i), fps, p)?))).collect()
    }

    /// Stack `stack` (None: the static pose) sampled at `fps` (None: the file's rate).
    fn motion(&self, stack: Option<usize>, fps: Option<f32>, p: &str) -> Result<Motion, FbxError> {
        let p = p.to_string();
        let fbx = self;
        let rest = fbx.locals(&fbx.world(None, 0.0));
        let skeleton = fbx.skeleton(&rest);
        let rate = fps.map_or(fbx.fps, f64::from);
        if !(rate.is_finite() && rate > 0.0) {
            return Err(FbxError::Unsupported(p, format!("frame rate {rate} is not a positive number")));
        }
        let (anim, begin, frames) = match stack {
            Some(i) => {
                let s = &fbx.scene.anim_stacks[i];
                (Some(&s.anim), s.time_begin, frame_count(s.time_begin, s.time_end, rate))
            }
            None => (None, 0.0, 1),
        };
        let nj = fbx.nodes.len();
        let most = max_samples(fbx.file_bytes);
        if frames.saturating_mul(nj) > most {
            return Err(FbxError::Unsupported(
                p,
                format!("the animation has {frames} frames of {nj} joints; at most {most} joint samples are read from a file of {} bytes", fbx.file_bytes),
            ));
        }
        let mut rotations = Vec::with_capacity(frames * nj);
        let mut translations = Vec::with_capacity(frames * nj);
        for f in 0..frames {
            let time = begin + f as f64 / rate;
            let pose = match anim {
                Some(a) => fbx.locals(&fbx.world(Some(a), time)),
                None => rest.clone(),
            };
            for (j, (mut q, t)) in pose.into_iter().enumerate() {
                // Keep each joint's quaternions on one hemisphere over time.
                if f > 0 && q.dot(rotations[(f - 1) * nj + j]) < 0.0 {
                    q = -q;
                }
                rotations.push(q);
                translations.push(t);
            }
        }
        let mut m = Motion { skeleton, fps: rate as f32, rotations, translations };
        // Joints whose translation the animation moves get position channels,
        // so a BVH export keeps it.
        for j in 0..nj {
            let first = m.translations[j];
            let scale = first.length().max(1e-3);
            if m.skeleton.joints[j].parent.is_some() && (1..frames).any(|f| (m.translations[f * nj + j] - first).length() > 1e-4 * scale) {
                let pos: Vec<Channel> = [Axis::X, Axis::Y, Axis::Z].into_iter().map(Channel::Position).collect();
                let joint = &mut m.skeleton.joints[j];
                joint.channels.splice(0..0, pos);
            }
        }
        Ok(m)
    }
}
