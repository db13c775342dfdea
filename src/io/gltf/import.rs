//! glTF 2.0 import: the one skin of a .glb / .gltf becomes a skeleton, its
//! first animation a clip sampled at a fixed rate. Nodes above the skeleton
//! (Blender's armature object, a Z-up→Y-up or centimetre scene root) are
//! baked into it, so the clip stands in the scene as the file shows it.

use std::path::Path;

use glam::{Quat, Vec3};

use super::document::GltfImportError;
use super::document::{parse_document, read_buffers};
use super::skin::{SkinJoints, skin_joints};
use crate::io::AnimationPick;
use crate::motion::skeleton::Motion;

/// The rate a glTF animation was sampled at.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum KeyRate {
    /// The caller asked for this rate.
    Given(f32),
    /// Every track keys one uniform time grid: the file's own rate.
    FileKeys(f32),
    /// The keys are not on one uniform grid: resampled at this default rate.
    Resampled(f32),
}

impl KeyRate {
    pub fn fps(self) -> f32 {
        match self {
            KeyRate::Given(f) | KeyRate::FileKeys(f) | KeyRate::Resampled(f) => f,
        }
    }
}

/// The most joint samples (frames × joints) an import makes: 2 hours of a
/// 40-joint rig at 30 fps, a few hundred MB; an animation claiming more is
/// refused before anything is allocated.
pub const MAX_SAMPLES: usize = 10_000_000;

/// The rate when a non-uniform file gives none.
pub const DEFAULT_FPS: f32 = 30.0;

/// The frame rate of keys on one uniform grid shared by all tracks (within
/// 1 % of the step), if they are. Tracks of one or two keys (a constant
/// channel keyed at its ends) say nothing about the grid.
pub(super) fn uniform_rate<'a>(tracks: impl Iterator<Item = &'a [f32]>) -> Option<f32> {
    let mut dt: Option<f32> = None;
    for times in tracks.filter(|t| t.len() >= 3) {
        for w in times.windows(2) {
            let d = w[1] - w[0];
            match dt {
                None if d > 0.0 => dt = Some(d),
                Some(s) if (d - s).abs() > 0.01 * s => return None,
                _ => {}
            }
        }
    }
    dt.map(|d| 1.0 / d).filter(|f| f.is_finite() && *f > 0.0 && *f <= 10_000.0)
}

/// [`load_with_rate`] without the report of the rate.
pub fn load(path: &Path, fps: Option<f32>) -> Result<Motion, GltfImportError> {
    load_with_rate(path, fps).map(|(m, _)| m)
}

/// An animation's name in the file, or "animation N" when it has none.
pub(super) fn animation_name(a: &gltf::Animation) -> String {
    a.name().filter(|n| !n.is_empty()).map_or_else(|| format!("animation {}", a.index()), String::from)
}

/// [`load_with_rate`] of the animation `pick` names.
pub fn load_animation(path: &Path, fps: Option<f32>, pick: &AnimationPick) -> Result<(Motion, KeyRate), GltfImportError> {
    let p = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| GltfImportError::Io(p.clone(), e.to_string()))?;
    let g = parse_document(&bytes, &p)?;
    let buffers = read_buffers(&g, &p, Some(path.parent().unwrap_or(Path::new("."))))?;
    motion_of_animation(&g, &buffers, &p, fps, pick)
}

/// Reads a .glb or .gltf (buffers embedded, as data: URIs, or in files beside
/// it): the one skin becomes the skeleton, its animation the clip (LINEAR and
/// STEP keys; CUBICSPLINE is refused), sampled at `fps`, or without one at
/// the file's own key rate when its keys are uniform (else at
/// [`DEFAULT_FPS`]); the rate used is returned. Metres become centimetres,
/// the unit BVH tools expect.
pub fn load_with_rate(path: &Path, fps: Option<f32>) -> Result<(Motion, KeyRate), GltfImportError> {
    let p = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| GltfImportError::Io(p.clone(), e.to_string()))?;
    parse_with_rate(&bytes, &p, Some(path.parent().unwrap_or(Path::new("."))), fps)
}

/// [`load_with_rate`] from the file's bytes; `p` names it in errors, and
/// buffers in files beside it are read from `beside` (refused without one).
/// Not guarded against panics: the callers that take user files go through
/// [`crate::io::load_motion`].
pub fn parse_with_rate(bytes: &[u8], p: &str, beside: Option<&Path>, fps: Option<f32>) -> Result<(Motion, KeyRate), GltfImportError> {
    let g = parse_document(bytes, p)?;
    let buffers = read_buffers(&g, p, beside)?;
    motion_of(&g, &buffers, p, fps)
}

/// The clip in a parsed document whose buffers are `buffers` ([`parse_with_rate`]).
pub(super) fn motion_of(g: &gltf::Gltf, buffers: &[Vec<u8>], p: &str, fps: Option<f32>) -> Result<(Motion, KeyRate), GltfImportError> {
    motion_of_animation(g, buffers, p, fps, &AnimationPick::First)
}

/// [`motion_of`] with the animation `pick` names (a file without any gives
/// its rest pose).
pub(super) fn motion_of_animation(
    g: &gltf::Gltf,
    buffers: &[Vec<u8>],
    p: &str,
    fps: Option<f32>,
    pick: &AnimationPick,
) -> Result<(Motion, KeyRate), GltfImportError> {
    let p = p.to_string();
    let names: Vec<String> = g.animations().map(|a| animation_name(&a)).collect();
    let chosen = match pick.find(&names) {
        Some(i) => g.animations().nth(i),
        None if names.is_empty() && *pick == AnimationPick::First => None,
        None => {
            let have = if names.is_empty() { "none".to_string() } else { names.join(", ") };
            return Err(GltfImportError::Unsupported(p, format!("no animation {pick} in the file (it has: {have})")));
        }
    };
    let unsupported = |m: &str| GltfImportError::Unsupported(p.clone(), m.to_string());
    let SkinJoints { order, parent_of } = skin_joints(g, &p)?;
    let node_count = parent_of.len();
    let nodes: Vec<gltf::Node> = g.nodes().collect();
    let mut joint_flag = vec![false; node_count];
    order.iter().for_each(|&i| joint_flag[i] = true);
    let is_joint = |i: usize| joint_flag[i];
    let mut order_of = vec![None; node_count];
    order.iter().enumerate().for_each(|(k, &n)| order_of[n] = Some(k));
    let index_of = |node: usize| order_of[node];
    let to_cm = 100.0;
    let mut joints = Vec::new();
    let mut rest_rot = Vec::new();
    for &ni in &order {
        let n = &nodes[ni];
        let (t, r, _) = n.transform().decomposed();
        let parent = parent_of[ni].and_then(index_of);
        let pos = vec![
            crate::motion::Channel::Position(crate::motion::rotation::Axis::X),
            crate::motion::Channel::Position(crate::motion::rotation::Axis::Y),
            crate::motion::Channel::Position(crate::motion::rotation::Axis::Z),
        ];
        let rot: Vec<crate::motion::Channel> =
            crate::motion::rotation::EulerOrder::parse("ZXY").map(|o| o.0.iter().map(|&a| crate::motion::Channel::Rotation(a)).collect()).unwrap_or_default();
        let channels = if parent.is_none() { pos.into_iter().chain(rot).collect() } else { rot };
        joints.push(crate::motion::Joint {
            name: n.name().map(String::from).unwrap_or_else(|| format!("joint{ni}")),
            parent,
            offset: Vec3::from(t) * to_cm,
            channels,
        });
        rest_rot.push(Quat::from_array(r));
    }
    let mut end_sites = Vec::new();
    for (j, &ni) in order.iter().enumerate() {
        for c in nodes[ni].children() {
            if !is_joint(c.index()) && c.mesh().is_none() && c.children().next().is_none() {
                let (t, _, _) = c.transform().decomposed();
                end_sites.push(crate::motion::EndSite { parent: j, offset: Vec3::from(t) * to_cm });
            }
        }
    }
    // Keyframe tracks per joint.
    /// Key times, values, and whether the keys are STEP (else LINEAR).
    type Keyed<T> = (Vec<f32>, Vec<T>, bool);
    type Track<T> = Option<Keyed<T>>;
    let nj = order.len();
    let mut rot_tracks: Vec<Track<Quat>> = vec![None; nj];
    let mut pos_tracks: Vec<Track<Vec3>> = vec![None; nj];
    let mut duration = 0f32;
    /// What one channel holds, as the gltf crate reads it.
    enum Keys {
        Rot(Vec<Quat>),
        Pos(Vec<Vec3>),
        Scale,
        Other,
    }
    // Nodes above each root joint (an exporter's "Armature" object, a scene
    // root that turns Z-up into Y-up or scales centimetres to metres): their
    // transforms place the skeleton in the scene, so they are baked into the
    // root joints, animated or not.
    let label = |i: usize| nodes[i].name().map_or_else(|| format!("node {i}"), |n| format!("node '{n}'"));
    let mut above = vec![false; node_count];
    let root_joints: Vec<usize> = (0..order.len()).filter(|&j| joints[j].parent.is_none()).collect();
    let chains: Vec<Vec<usize>> = root_joints
        .iter()
        .map(|&j| {
            let mut chain = Vec::new();
            let mut at = parent_of[order[j]];
            while let Some(a) = at {
                // A cycle above the skeleton: the hierarchy is not a tree.
                if chain.contains(&a) {
                    break;
                }
                chain.push(a);
                at = parent_of[a];
            }
            chain.reverse();
            chain
        })
        .collect();
    chains.iter().flatten().for_each(|&a| above[a] = true);
    let mut above_rot: std::collections::HashMap<usize, Keyed<Quat>> = Default::default();
    let mut above_pos: std::collections::HashMap<usize, Keyed<Vec3>> = Default::default();
    if let Some(anim) = chosen {
        for ch in anim.channels() {
            // The gltf crate's readers unwrap what its validation let
            // through (an unknown target path, fuzzing found): their panics
            // are this file's error.
            let read = crate::catch_quietly(std::panic::AssertUnwindSafe(|| {
                let node = ch.target().node().index();
                let interp = ch.sampler().interpolation();
                let reader = ch.reader(|b| buffers.get(b.index()).map(|v| v.as_slice()));
                let times: Option<Vec<f32>> = reader.read_inputs().map(|i| i.collect());
                let keys = match reader.read_outputs() {
                    Some(gltf::animation::util::ReadOutputs::Rotations(r)) => Keys::Rot(r.into_f32().map(|q| Quat::from_array(q).normalize()).collect()),
                    Some(gltf::animation::util::ReadOutputs::Translations(t)) => Keys::Pos(t.map(|x| Vec3::from(x) * to_cm).collect()),
                    Some(gltf::animation::util::ReadOutputs::Scales(_)) => Keys::Scale,
                    _ => Keys::Other,
                };
                (node, interp, times, keys)
            }));
            let (node, interp, times, keys) = read.map_err(|panic| {
                GltfImportError::Malformed(
                    p.clone(),
                    format!("animation channel {}: the glTF reader failed: {}", ch.index(), crate::panic_message(panic.as_ref())),
                )
            })?;
            let joint = index_of(node);
            if joint.is_none() && !above[node] {
                continue;
            }
            if interp == gltf::animation::Interpolation::CubicSpline {
                return Err(unsupported("CUBICSPLINE interpolation is not supported; export with LINEAR keys"));
            }
            let step = interp == gltf::animation::Interpolation::Step;
            let times = times.ok_or_else(|| GltfImportError::Malformed(p.clone(), "animation input missing".into()))?;
            if times.windows(2).any(|w| w[1] < w[0]) || times.iter().any(|t| !t.is_finite()) {
                return Err(GltfImportError::Malformed(p.clone(), "animation times must be finite and increasing".into()));
            }
            duration = duration.max(times.last().copied().unwrap_or(0.0));
            if matches!(keys, Keys::Rot(ref v) if v.len() != times.len()) || matches!(keys, Keys::Pos(ref v) if v.len() != times.len()) {
                return Err(GltfImportError::Malformed(p.clone(), format!("{}: keys do not match their times", label(node))));
            }
            let Some(j) = joint else {
                match keys {
                    Keys::Rot(v) => _ = above_rot.insert(node, (times, v, step)),
                    Keys::Pos(v) => _ = above_pos.insert(node, (times, v, step)),
                    Keys::Scale => {
                        return Err(unsupported(&format!("{}, above the skeleton, animates its scale: apply the scale before exporting", label(node))));
                    }
                    Keys::Other => {}
                }
                continue;
            };
            match keys {
                Keys::Rot(v) => rot_tracks[j] = Some((times, v, step)),
                Keys::Pos(v) => pos_tracks[j] = Some((times, v, step)),
                Keys::Scale | Keys::Other => {}
            }
        }
    }
    let rate = match fps {
        Some(f) => KeyRate::Given(f),
        None => {
            let rot = rot_tracks.iter().flatten().map(|(t, _, _)| t.as_slice());
            let tracks = rot.chain(pos_tracks.iter().flatten().map(|(t, _, _)| t.as_slice()));
            uniform_rate(tracks).map_or(KeyRate::Resampled(DEFAULT_FPS), |f| KeyRate::FileKeys((f * 1000.0).round() / 1000.0))
        }
    };
    let fps = rate.fps();
    // In f64 first: a key time of 1e38 s is a count no integer holds.
    let frames = (f64::from(duration) * f64::from(fps) + 1e-3).floor() + 1.0;
    if !(frames.is_finite() && frames * nj.max(1) as f64 <= MAX_SAMPLES as f64) {
        return Err(GltfImportError::Unsupported(
            p.clone(),
            format!("animation of {duration} s at {fps} fps on {nj} joints is {frames} frames: more than {MAX_SAMPLES} joint samples (frames × joints)"),
        ));
    }
    let frames = frames as usize;
    fn seek(times: &[f32], t: f32) -> (usize, usize, f32) {
        let k = times.partition_point(|&x| x <= t);
        if k == 0 {
            return (0, 0, 0.0);
        }
        if k >= times.len() {
            return (times.len() - 1, times.len() - 1, 0.0);
        }
        let (a, b) = (times[k - 1], times[k]);
        (k - 1, k, if b > a { (t - a) / (b - a) } else { 0.0 })
    }
    // A track's value at time t (SLERP / LERP between keys), or `rest` without one.
    let sample_rot = |tr: Option<&Keyed<Quat>>, rest: Quat, t: f32| match tr {
        Some((ts, v, step)) => {
            let (a, b, w) = seek(ts, t);
            if *step { v[a] } else { crate::motion::rotation::slerp(v[a], v[b], w) }
        }
        None => rest,
    };
    let sample_pos = |tr: Option<&Keyed<Vec3>>, rest: Vec3, t: f32| match tr {
        Some((ts, v, step)) => {
            let (a, b, w) = seek(ts, t);
            if *step { v[a] } else { v[a].lerp(v[b], w) }
        }
        None => rest,
    };
    let mut rotations = Vec::with_capacity(frames * nj);
    let mut translations = Vec::with_capacity(frames * nj);
    for f in 0..frames {
        let t = f as f32 / fps;
        for j in 0..nj {
            rotations.push(sample_rot(rot_tracks[j].as_ref(), rest_rot[j], t));
            translations.push(sample_pos(pos_tracks[j].as_ref(), joints[j].offset, t));
        }
    }
    // Bake the nodes above each root joint into its subtree.
    let mut subtree_root = vec![0usize; nj];
    for j in 0..nj {
        subtree_root[j] = joints[j].parent.map_or(j, |p| subtree_root[p]);
    }
    for (&r, chain) in root_joints.iter().zip(&chains) {
        if chain.is_empty() {
            continue;
        }
        // Each chain node's rest translation (cm), rotation and scale.
        let rest: Vec<(Vec3, Quat, Vec3)> = chain
            .iter()
            .map(|&a| {
                let (t, r, sc) = nodes[a].transform().decomposed();
                (Vec3::from(t) * to_cm, Quat::from_array(r).normalize(), Vec3::from(sc))
            })
            .collect();
        // Scale: the product of the chain's rest scales, which must be uniform
        // and positive (a joint offset has no other way to scale).
        let scale = rest.iter().fold(Vec3::ONE, |acc, r| acc * r.2);
        let (lo, hi) = (scale.min_element(), scale.max_element());
        if !(lo > 0.0 && hi.is_finite()) || (hi - lo) > 1e-3 * hi {
            return Err(unsupported(&format!(
                "{} (above the skeleton) scales it by ({}, {}, {}): only a uniform positive scale can be applied to a skeleton",
                label(chain[0]),
                scale.x,
                scale.y,
                scale.z
            )));
        }
        let s = scale.x;
        // The chain's rotation and translation (cm) at time t; scales apply
        // to the translations of the nodes below each one.
        let place = |t: f32| -> (Quat, Vec3) {
            let (mut rot, mut pos, mut sc) = (Quat::IDENTITY, Vec3::ZERO, 1f32);
            for (&a, &(rt, rr, rs)) in chain.iter().zip(&rest) {
                let lt = sample_pos(above_pos.get(&a), rt, t);
                let lr = sample_rot(above_rot.get(&a), rr, t);
                pos += rot * (lt * sc);
                rot = (rot * lr).normalize();
                sc *= rs.x;
            }
            (rot, pos)
        };
        for j in (0..nj).filter(|&j| subtree_root[j] == r) {
            joints[j].offset *= s;
            for f in 0..frames {
                translations[f * nj + j] *= s;
            }
        }
        for es in end_sites.iter_mut().filter(|e| subtree_root[e.parent] == r) {
            es.offset *= s;
        }
        let (r0, p0) = place(0.0);
        joints[r].offset = r0 * joints[r].offset + p0;
        for f in 0..frames {
            let (rot, pos) = place(f as f32 / fps);
            let k = f * nj + r;
            translations[k] = rot * translations[k] + pos;
            rotations[k] = (rot * rotations[k]).normalize();
        }
    }
    for (j, joint) in joints.iter_mut().enumerate() {
        if joint.parent.is_some() && pos_tracks[j].is_some() {
            let mut ch = vec![
                crate::motion::Channel::Position(crate::motion::rotation::Axis::X),
                crate::motion::Channel::Position(crate::motion::rotation::Axis::Y),
                crate::motion::Channel::Position(crate::motion::rotation::Axis::Z),
            ];
            ch.extend(joint.channels.iter().copied());
            joint.channels = ch;
        }
    }
    Ok((Motion { skeleton: crate::motion::Skeleton { joints, end_sites }, fps, rotations, translations }, rate))
}

#[cfg(test)]
mod tests {
    use super::uniform_rate;

    #[test]
    fn key_rate_of_uniform_and_uneven_grids() {
        let a: Vec<f32> = (0..10).map(|i| i as f32 / 60.0).collect();
        let b: Vec<f32> = (0..4).map(|i| i as f32 / 60.0).collect();
        assert!((uniform_rate([a.as_slice(), b.as_slice()].into_iter()).unwrap() - 60.0).abs() < 1e-3);
        let uneven = [0.0, 0.1, 0.15, 0.3];
        assert_eq!(uniform_rate([uneven.as_slice()].into_iter()), None);
        // Two tracks on different grids.
        let c: Vec<f32> = (0..5).map(|i| i as f32 / 30.0).collect();
        assert_eq!(uniform_rate([a.as_slice(), c.as_slice()].into_iter()), None);
        assert_eq!(uniform_rate([[0.5f32].as_slice()].into_iter()), None, "one key gives no rate");
        let ends = [0.0f32, 0.15];
        assert!((uniform_rate([a.as_slice(), ends.as_slice()].into_iter()).unwrap() - 60.0).abs() < 1e-3, "a constant track keyed at its ends");
    }
}
