//! Export onto the user's own glTF character. A clip opened from a skinned
//! .glb/.gltf (a Mixamo or Blender character) goes back into that file: its
//! meshes, skin, materials, textures and the armature node above the
//! skeleton stay as they are and its animations are replaced by the clip,
//! so the result plays on the user's character in any engine or viewer —
//! the plain export ([`super::to_glb`]) would hand them a box figure on a
//! skeleton without the armature. The file's JSON is edited as JSON (not
//! through typed structs), so extensions this crate does not know survive.
//!
//! Only for the file's own skeleton (same joints, hierarchy and rest
//! offsets as its import; every task keeps them). The importer baked the
//! nodes above the root joint into it; here the root's channels are put
//! back under those nodes' rest transforms, whose own animations are
//! dropped with the rest.

use std::path::Path;

use base64::Engine as _;
use glam::{Quat, Vec3};
use serde_json::{Value, json};

use super::document::{GltfImportError, parse_document, read_buffers};
use super::import::motion_of;
use crate::motion::skeleton::Motion;

#[derive(Debug, thiserror::Error)]
pub enum OntoError {
    #[error(transparent)]
    Source(#[from] GltfImportError),
    /// The clip is not on the file's skeleton (says what differs).
    #[error("{0}:0: the clip is not on this file's skeleton: {1}")]
    NotThisRig(String, String),
    #[error("{0}:0: cannot re-animate this file: {1}")]
    Unsupported(String, String),
    #[error("{0}:0: cannot write: {1}")]
    Io(String, std::io::Error),
    #[error("clip has no frames")]
    Empty,
}

/// The file's own skeleton as the importer reads it, with each joint's node.
struct Rig {
    /// Node index of each of the clip's joints (the importer's order).
    node: Vec<usize>,
    /// Per root joint: the rest rotation, translation (cm) and uniform scale
    /// of the nodes above it, composed.
    above: Vec<Option<(Quat, Vec3, f32)>>,
    /// The root joint of each joint's subtree.
    root_of: Vec<usize>,
}

/// Matches the clip to the file's skin and finds what sits above it.
fn rig(g: &gltf::Gltf, src: &Motion, m: &Motion, p: &str) -> Result<Rig, OntoError> {
    let differs = |why: String| OntoError::NotThisRig(p.to_string(), why);
    let (a, b) = (&src.skeleton, &m.skeleton);
    if a.len() != b.len() {
        return Err(differs(format!("{} joints, the file has {}", b.len(), a.len())));
    }
    for (ja, jb) in a.joints.iter().zip(&b.joints) {
        if ja.name != jb.name || ja.parent != jb.parent {
            return Err(differs(format!("joint '{}' where the file has '{}'", jb.name, ja.name)));
        }
        if ja.parent.is_some() && (ja.offset - jb.offset).length() > 1e-3 * (1.0 + ja.offset.length()) {
            return Err(differs(format!("joint '{}' has another rest offset (another rig or units)", jb.name)));
        }
    }
    let nodes: Vec<gltf::Node> = g.nodes().collect();
    let skin = g.skins().next().ok_or_else(|| differs("the file has no skin".into()))?;
    let mut by_name = std::collections::HashMap::new();
    for n in skin.joints() {
        let name = n.name().map(String::from).unwrap_or_else(|| format!("joint{}", n.index()));
        if by_name.insert(name.clone(), n.index()).is_some() {
            return Err(OntoError::Unsupported(p.to_string(), format!("two joints are named '{name}'")));
        }
    }
    let node: Vec<usize> =
        b.joints.iter().map(|j| by_name.get(&j.name).copied().ok_or_else(|| differs(format!("no joint '{}'", j.name)))).collect::<Result<_, _>>()?;
    let mut parent_of = vec![None; nodes.len()];
    for n in &nodes {
        for c in n.children() {
            parent_of[c.index()] = Some(n.index());
        }
    }
    let mut root_of = vec![0; b.len()];
    let mut above = vec![None; b.len()];
    for j in 0..b.len() {
        root_of[j] = b.joints[j].parent.map_or(j, |q| root_of[q]);
        if b.joints[j].parent.is_some() {
            continue;
        }
        let mut chain = Vec::new();
        let mut at = parent_of[node[j]];
        while let Some(x) = at.filter(|x| !chain.contains(x)) {
            chain.push(x);
            at = parent_of[x];
        }
        if chain.is_empty() {
            continue;
        }
        // Composed as the importer's `place` at rest: translations in cm,
        // each scaled by the scales above it.
        let (mut rot, mut pos, mut sc) = (Quat::IDENTITY, Vec3::ZERO, 1f32);
        for &x in chain.iter().rev() {
            let (t, r, s) = nodes[x].transform().decomposed();
            pos += rot * (Vec3::from(t) * 100.0 * sc);
            rot = (rot * Quat::from_array(r).normalize()).normalize();
            sc *= s[0];
        }
        above[j] = Some((rot, pos, sc));
    }
    Ok(Rig { node, above, root_of })
}

/// Appends to the merged BIN chunk, 4-byte aligned, and records views and
/// accessors in the file's JSON.
struct Appender<'a> {
    bin: &'a mut Vec<u8>,
    views: Vec<Value>,
    accessors: Vec<Value>,
}

impl Appender<'_> {
    fn view(&mut self, bytes: &[u8]) -> usize {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        self.views.push(json!({"buffer": 0, "byteOffset": self.bin.len(), "byteLength": bytes.len()}));
        self.bin.extend_from_slice(bytes);
        self.views.len() - 1
    }

    /// Floats of `width` components an element as an accessor (`bounds`:
    /// with min/max, which animation inputs need).
    fn floats(&mut self, v: &[f32], width: usize, bounds: bool) -> usize {
        let bytes: Vec<u8> = v.iter().flat_map(|f| f.to_le_bytes()).collect();
        let view = self.view(&bytes);
        let ty = match width {
            1 => "SCALAR",
            3 => "VEC3",
            _ => "VEC4",
        };
        let mut acc = json!({"bufferView": view, "componentType": 5126, "count": v.len() / width, "type": ty});
        if bounds {
            let (mut lo, mut hi) = (vec![f32::INFINITY; width], vec![f32::NEG_INFINITY; width]);
            for c in v.chunks_exact(width) {
                for k in 0..width {
                    lo[k] = lo[k].min(c[k]);
                    hi[k] = hi[k].max(c[k]);
                }
            }
            acc["min"] = json!(lo);
            acc["max"] = json!(hi);
        }
        self.accessors.push(acc);
        self.accessors.len() - 1
    }
}

/// The JSON and the buffers of a .glb or .gltf file's bytes.
fn split(bytes: &[u8], p: &str) -> Result<(Value, gltf::Gltf), OntoError> {
    let g = parse_document(bytes, p)?;
    let malformed = |e: String| OntoError::from(GltfImportError::Malformed(p.to_string(), e));
    let doc = if bytes.starts_with(b"glTF") {
        let glb = gltf::binary::Glb::from_slice(bytes).map_err(|e| malformed(e.to_string()))?;
        serde_json::from_slice(&glb.json)
    } else {
        serde_json::from_slice(bytes)
    };
    Ok((doc.map_err(|e| malformed(e.to_string()))?, g))
}

/// `source` (a skinned .glb or .gltf) with its animations replaced by `m`,
/// as .glb bytes: one BIN chunk holding the file's buffers, images from
/// files beside a .gltf, and the new animation (a rotation track per joint,
/// translation for the roots and the joints whose translation moves).
/// The animations' old data stay in the buffer, unused.
pub fn reanimated_glb(source: &Path, m: &Motion) -> Result<Vec<u8>, OntoError> {
    let p = source.display().to_string();
    let bytes = std::fs::read(source).map_err(|e| GltfImportError::Io(p.clone(), e.to_string()))?;
    let beside = source.parent().unwrap_or(Path::new("."));
    crate::catch_quietly(std::panic::AssertUnwindSafe(|| reanimate(&bytes, &p, beside, m)))
        .unwrap_or_else(|panic| Err(OntoError::Unsupported(p.clone(), format!("the glTF reader failed: {}", crate::panic_message(panic.as_ref())))))
}

fn reanimate(bytes: &[u8], p: &str, beside: &Path, m: &Motion) -> Result<Vec<u8>, OntoError> {
    let n = m.frames();
    if n == 0 {
        return Err(OntoError::Empty);
    }
    let (mut doc, g) = split(bytes, p)?;
    // Buffer views of this extension name a buffer of their own (and the
    // merge below renumbers buffers): not re-animated, the plain export is.
    let used = |name: &str| doc.get("extensionsUsed").and_then(Value::as_array).is_some_and(|a| a.iter().any(|e| e == name));
    if used("EXT_meshopt_compression") || used("KHR_meshopt_compression") {
        return Err(OntoError::Unsupported(p.to_string(), "its buffers are meshopt-compressed".into()));
    }
    let buffers = read_buffers(&g, p, Some(beside))?;
    let (src, _) = motion_of(&g, &buffers, p, Some(m.fps))?;
    let rig = rig(&g, &src, m, p)?;
    // One buffer: the file's buffers back to back.
    let mut bin = Vec::new();
    let mut base = Vec::new();
    for b in &buffers {
        while !bin.len().is_multiple_of(4) {
            bin.push(0);
        }
        base.push(bin.len());
        bin.extend_from_slice(b);
    }
    let views: Vec<Value> = doc.get("bufferViews").and_then(Value::as_array).cloned().unwrap_or_default();
    let views = views
        .into_iter()
        .map(|mut v| {
            let b = v.get("buffer").and_then(Value::as_u64).unwrap_or(0) as usize;
            let off = v.get("byteOffset").and_then(Value::as_u64).unwrap_or(0) as usize;
            v["buffer"] = json!(0);
            v["byteOffset"] = json!(base.get(b).copied().unwrap_or(0) + off);
            v
        })
        .collect();
    let accessors = doc.get("accessors").and_then(Value::as_array).cloned().unwrap_or_default();
    let mut out = Appender { bin: &mut bin, views, accessors };
    // Images in files beside a .gltf move into the buffer (a .glb stands alone).
    if let Some(images) = doc.get_mut("images").and_then(Value::as_array_mut) {
        for (i, img) in images.iter_mut().enumerate() {
            let Some(uri) = img.get("uri").and_then(Value::as_str).map(String::from) else { continue };
            let data = if let Some(rest) = uri.strip_prefix("data:") {
                let (head, b64) = rest.split_once(',').unwrap_or(("", ""));
                img["mimeType"] = json!(head.split(';').next().unwrap_or("image/png"));
                base64::engine::general_purpose::STANDARD
                    .decode(b64)
                    .map_err(|e| GltfImportError::Malformed(p.to_string(), format!("image {i}: data URI: {e}")))?
            } else {
                let f = beside.join(percent_decoded(&uri));
                let mime = if uri.to_ascii_lowercase().ends_with(".png") { "image/png" } else { "image/jpeg" };
                img["mimeType"] = json!(mime);
                std::fs::read(&f).map_err(|e| GltfImportError::Io(f.display().to_string(), format!("image {i} of {p}: {e}")))?
            };
            let view = out.view(&data);
            img["bufferView"] = json!(view);
            if let Some(o) = img.as_object_mut() {
                o.remove("uri");
            }
        }
    }
    // The animation.
    let times: Vec<f32> = (0..n).map(|f| f as f32 / m.fps).collect();
    let t_acc = out.floats(&times, 1, true);
    let (mut samplers, mut channels) = (Vec::new(), Vec::new());
    let mut track = |acc: usize, node: usize, path: &str| {
        samplers.push(json!({"input": t_acc, "output": acc, "interpolation": "LINEAR"}));
        channels.push(json!({"sampler": samplers.len() - 1, "target": {"node": node, "path": path}}));
    };
    for j in 0..m.joints() {
        let root = m.skeleton.joints[j].parent.is_none();
        let (up_rot, up_pos, sc) = rig.above[rig.root_of[j]].unwrap_or((Quat::IDENTITY, Vec3::ZERO, 1.0));
        let inv = up_rot.inverse();
        let mut prev = Quat::IDENTITY;
        let mut rot = Vec::with_capacity(n * 4);
        for f in 0..n {
            let mut q = m.rot(f, j).normalize();
            if root {
                q = (inv * q).normalize();
            }
            // Consecutive keys on one hemisphere: LINEAR takes the short way.
            if q.dot(prev) < 0.0 {
                q = -q;
            }
            prev = q;
            rot.extend_from_slice(&q.to_array());
        }
        let acc = out.floats(&rot, 4, false);
        track(acc, rig.node[j], "rotation");
        let offset = m.skeleton.joints[j].offset;
        if root || (0..n).any(|f| (m.trans(f, j) - offset).length() > 1e-5) {
            let tr: Vec<f32> = (0..n)
                .flat_map(|f| {
                    let t = m.trans(f, j);
                    let local = if root { inv * (t - up_pos) } else { t };
                    (local / (100.0 * sc)).to_array()
                })
                .collect();
            let acc = out.floats(&tr, 3, false);
            track(acc, rig.node[j], "translation");
        }
    }
    let (views, accessors) = (std::mem::take(&mut out.views), std::mem::take(&mut out.accessors));
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    doc["bufferViews"] = Value::Array(views);
    doc["accessors"] = Value::Array(accessors);
    doc["buffers"] = json!([{"byteLength": bin.len()}]);
    doc["animations"] = json!([{"name": "motion", "samplers": samplers, "channels": channels}]);
    let mut text = serde_json::to_vec(&doc).map_err(|e| OntoError::Unsupported(p.to_string(), e.to_string()))?;
    while !text.len().is_multiple_of(4) {
        text.push(b' ');
    }
    let total = 12 + 8 + text.len() + 8 + bin.len();
    let total = u32::try_from(total).map_err(|_| OntoError::Unsupported(p.to_string(), format!("{total} bytes: more than a .glb holds")))?;
    let mut glb = Vec::with_capacity(total as usize);
    glb.extend_from_slice(b"glTF");
    glb.extend_from_slice(&2u32.to_le_bytes());
    glb.extend_from_slice(&total.to_le_bytes());
    glb.extend_from_slice(&(text.len() as u32).to_le_bytes());
    glb.extend_from_slice(b"JSON");
    glb.extend_from_slice(&text);
    glb.extend_from_slice(&(bin.len() as u32).to_le_bytes());
    glb.extend_from_slice(b"BIN\0");
    glb.extend_from_slice(&bin);
    Ok(glb)
}

/// A relative URI's path with %XX escapes decoded (glTF URIs are escaped).
fn percent_decoded(uri: &str) -> String {
    let b = uri.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        let hex = |c: u8| (c as char).to_digit(16);
        if b[i] == b'%'
            && i + 2 < b.len()
            && let (Some(h), Some(l)) = (hex(b[i + 1]), hex(b[i + 2]))
        {
            out.push((h * 16 + l) as u8);
            i += 3;
            continue;
        }
        out.push(b[i]);
        i += 1;
    }
    String::from_utf8_lossy(&out).into_owned()
}

/// Writes [`reanimated_glb`] to `path`, atomically.
pub fn save_onto(source: &Path, m: &Motion, path: &Path) -> Result<(), OntoError> {
    let bytes = reanimated_glb(source, m)?;
    crate::atomic_file::write(path, &bytes).map_err(|e| OntoError::Io(path.display().to_string(), e))
}
