//! glTF 2.0 import: the one skin of a .glb / .gltf becomes a skeleton, its
//! first animation a clip sampled at a fixed rate.

use std::path::Path;

use glam::{Quat, Vec3};

use crate::motion::skeleton::Motion;

#[derive(Debug, thiserror::Error)]
pub enum GltfImportError {
    #[error("{0}:0: cannot read: {1}")]
    Io(String, String),
    #[error("{0}:0: not a valid glTF file: {1}")]
    Malformed(String, String),
    #[error("{0}:0: {1}")]
    Unsupported(String, String),
}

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

/// The rate when a non-uniform file gives none.
pub const DEFAULT_FPS: f32 = 30.0;

/// The frame rate of keys on one uniform grid shared by all tracks (within
/// 1 % of the step), if they are. Tracks of one or two keys (a constant
/// channel keyed at its ends) say nothing about the grid.
fn uniform_rate<'a>(tracks: impl Iterator<Item = &'a [f32]>) -> Option<f32> {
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

/// Reads a .glb or .gltf (buffers embedded, as data: URIs, or in files beside
/// it): the one skin becomes the skeleton, its animation the clip (LINEAR and
/// STEP keys; CUBICSPLINE is refused), sampled at `fps`, or without one at
/// the file's own key rate when its keys are uniform (else at
/// [`DEFAULT_FPS`]); the rate used is returned. Metres become centimetres,
/// the unit BVH tools expect.
pub fn load_with_rate(path: &Path, fps: Option<f32>) -> Result<(Motion, KeyRate), GltfImportError> {
    use base64::Engine as _;
    let p = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| GltfImportError::Io(p.clone(), e.to_string()))?;
    let g = gltf::Gltf::from_slice(&bytes).map_err(|e| GltfImportError::Malformed(p.clone(), e.to_string()))?;
    let unsupported = |m: &str| GltfImportError::Unsupported(p.clone(), m.to_string());
    let mut buffers: Vec<Vec<u8>> = Vec::new();
    for b in g.buffers() {
        let data = match b.source() {
            gltf::buffer::Source::Bin => g.blob.clone().ok_or_else(|| GltfImportError::Malformed(p.clone(), "missing BIN chunk".into()))?,
            gltf::buffer::Source::Uri(uri) if uri.starts_with("data:") => {
                let b64 = uri.split_once(',').map(|x| x.1).unwrap_or("");
                base64::engine::general_purpose::STANDARD.decode(b64).map_err(|e| GltfImportError::Malformed(p.clone(), format!("buffer data URI: {e}")))?
            }
            gltf::buffer::Source::Uri(uri) => {
                let f = path.parent().unwrap_or(Path::new(".")).join(uri);
                std::fs::read(&f).map_err(|e| GltfImportError::Io(f.display().to_string(), e.to_string()))?
            }
        };
        if data.len() < b.length() {
            return Err(GltfImportError::Malformed(p.clone(), format!("buffer {} holds {} bytes, needs {}", b.index(), data.len(), b.length())));
        }
        buffers.push(data);
    }
    let skins: Vec<_> = g.skins().collect();
    match skins.len() {
        0 => {
            let morph = g.animations().any(|a| a.channels().any(|c| c.target().property() == gltf::animation::Property::MorphTargetWeights));
            return Err(unsupported(if morph { "morph-target animation only: no skin to import" } else { "no skin: only skinned skeletons can be imported" }));
        }
        1 => {}
        n => return Err(unsupported(&format!("{n} skins: only files with one skin are supported"))),
    }
    let skin = &skins[0];
    let joint_nodes: Vec<usize> = skin.joints().map(|n| n.index()).collect();
    let node_count = g.nodes().count();
    let mut parent_of = vec![None; node_count];
    for n in g.nodes() {
        for c in n.children() {
            parent_of[c.index()] = Some(n.index());
        }
    }
    // Joints in hierarchy order (parents first), as BVH needs.
    let is_joint = |i: usize| joint_nodes.contains(&i);
    let mut order: Vec<usize> = Vec::new();
    let mut stack: Vec<usize> = joint_nodes.iter().copied().filter(|&i| parent_of[i].is_none_or(|p| !is_joint(p))).rev().collect();
    while let Some(i) = stack.pop() {
        order.push(i);
        let kids: Vec<usize> = g.nodes().nth(i).map(|n| n.children().map(|c| c.index()).filter(|&c| is_joint(c)).collect()).unwrap_or_default();
        stack.extend(kids.into_iter().rev());
    }
    if order.len() != joint_nodes.len() {
        return Err(GltfImportError::Malformed(p.clone(), "skin joints do not form a tree".into()));
    }
    let index_of = |node: usize| order.iter().position(|&o| o == node);
    let to_cm = 100.0;
    let nodes: Vec<gltf::Node> = g.nodes().collect();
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
    type Track<T> = Option<(Vec<f32>, Vec<T>, bool)>;
    let nj = order.len();
    let mut rot_tracks: Vec<Track<Quat>> = vec![None; nj];
    let mut pos_tracks: Vec<Track<Vec3>> = vec![None; nj];
    let mut duration = 0f32;
    if let Some(anim) = g.animations().next() {
        for ch in anim.channels() {
            let Some(j) = index_of(ch.target().node().index()) else { continue };
            let interp = ch.sampler().interpolation();
            if interp == gltf::animation::Interpolation::CubicSpline {
                return Err(unsupported("CUBICSPLINE interpolation is not supported; export with LINEAR keys"));
            }
            let step = interp == gltf::animation::Interpolation::Step;
            let reader = ch.reader(|b| buffers.get(b.index()).map(|v| v.as_slice()));
            let times: Vec<f32> = reader.read_inputs().ok_or_else(|| GltfImportError::Malformed(p.clone(), "animation input missing".into()))?.collect();
            if times.windows(2).any(|w| w[1] < w[0]) || times.iter().any(|t| !t.is_finite()) {
                return Err(GltfImportError::Malformed(p.clone(), "animation times must be finite and increasing".into()));
            }
            duration = duration.max(times.last().copied().unwrap_or(0.0));
            match reader.read_outputs() {
                Some(gltf::animation::util::ReadOutputs::Rotations(r)) => {
                    let v: Vec<Quat> = r.into_f32().map(|q| Quat::from_array(q).normalize()).collect();
                    if v.len() != times.len() {
                        return Err(GltfImportError::Malformed(p.clone(), "rotation keys do not match their times".into()));
                    }
                    rot_tracks[j] = Some((times, v, step));
                }
                Some(gltf::animation::util::ReadOutputs::Translations(t)) => {
                    let v: Vec<Vec3> = t.map(|x| Vec3::from(x) * to_cm).collect();
                    if v.len() != times.len() {
                        return Err(GltfImportError::Malformed(p.clone(), "translation keys do not match their times".into()));
                    }
                    pos_tracks[j] = Some((times, v, step));
                }
                _ => {}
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
    let frames = (duration * fps + 1e-3).floor() as usize + 1;
    if frames > 10_000_000 {
        return Err(GltfImportError::Malformed(p.clone(), format!("animation of {duration} s is too long")));
    }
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
    let mut rotations = Vec::with_capacity(frames * nj);
    let mut translations = Vec::with_capacity(frames * nj);
    for f in 0..frames {
        let t = f as f32 / fps;
        for j in 0..nj {
            rotations.push(match &rot_tracks[j] {
                Some((ts, v, step)) => {
                    let (a, b, w) = seek(ts, t);
                    if *step { v[a] } else { crate::motion::rotation::slerp(v[a], v[b], w) }
                }
                None => rest_rot[j],
            });
            translations.push(match &pos_tracks[j] {
                Some((ts, v, step)) => {
                    let (a, b, w) = seek(ts, t);
                    if *step { v[a] } else { v[a].lerp(v[b], w) }
                }
                None => joints[j].offset,
            });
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
