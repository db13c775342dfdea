//! A glTF file's one skin: its joints in the order the importer makes them
//! into a skeleton, and the character's meshes bound to those joints (the
//! meshes the skin deforms and meshes parented under a joint), so the
//! viewport and `nemf render` draw the user's own character.
//!
//! The importer gives each joint the rigid part of its node's world
//! transform, in centimetres, with the nodes above the skeleton baked in;
//! an inverse bind matrix here takes a vertex (in centimetres) into that
//! rigid frame, so the uniform scale above the skeleton (a Blender
//! armature's 0.01) lives in the inverse binds.

use std::collections::HashMap;
use std::path::Path;
use std::sync::Arc;

use glam::{Mat4, Vec2, Vec3};

use super::document::{GltfImportError, parse_document, read_buffers};
use crate::motion::mesh::{Part, SkinVertex, SkinnedMesh, Texture, top_four};

/// Metres (glTF) to centimetres (the importer's unit).
const TO_CM: f32 = 100.0;

/// The one skin's joints in hierarchy order (parents first, as BVH needs),
/// and every node's parent.
pub(super) struct SkinJoints {
    /// The node of each joint, parents first.
    pub order: Vec<usize>,
    pub parent_of: Vec<Option<usize>>,
}

/// The file's one skin as [`SkinJoints`]; no skin, several, or joints that
/// are not a tree are errors naming the file.
pub(super) fn skin_joints(g: &gltf::Gltf, p: &str) -> Result<SkinJoints, GltfImportError> {
    let p = p.to_string();
    let unsupported = |m: &str| GltfImportError::Unsupported(p.clone(), m.to_string());
    let skins: Vec<_> = g.skins().collect();
    match skins.len() {
        0 => {
            let morph = crate::catch_quietly(std::panic::AssertUnwindSafe(|| {
                g.animations().any(|a| a.channels().any(|c| c.target().property() == gltf::animation::Property::MorphTargetWeights))
            }))
            .unwrap_or(false);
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
    let nodes: Vec<gltf::Node> = g.nodes().collect();
    let mut joint_flag = vec![false; node_count];
    joint_nodes.iter().for_each(|&i| joint_flag[i] = true);
    let is_joint = |i: usize| joint_flag[i];
    let mut order: Vec<usize> = Vec::new();
    let mut stack: Vec<usize> = joint_nodes.iter().copied().filter(|&i| parent_of[i].is_none_or(|p| !is_joint(p))).rev().collect();
    let mut seen = vec![false; node_count];
    while let Some(i) = stack.pop() {
        // A node reached twice: the children lists do not form a tree.
        if std::mem::replace(&mut seen[i], true) {
            return Err(GltfImportError::Malformed(p.clone(), "skin joints do not form a tree".into()));
        }
        order.push(i);
        let kids: Vec<usize> = nodes[i].children().map(|c| c.index()).filter(|&c| is_joint(c)).collect();
        stack.extend(kids.into_iter().rev());
    }
    if order.len() != joint_nodes.len() {
        return Err(GltfImportError::Malformed(p.clone(), "skin joints do not form a tree".into()));
    }
    Ok(SkinJoints { order, parent_of })
}

/// One JOINTS_n / WEIGHTS_n pair of a primitive, per vertex.
type Influences = (Vec<[u16; 4]>, Vec<[f32; 4]>);

/// A node's local transform with its translation in centimetres.
fn local_cm(n: &gltf::Node) -> Mat4 {
    let (t, r, s) = n.transform().decomposed();
    Mat4::from_scale_rotation_translation(Vec3::from(s), glam::Quat::from_array(r).normalize(), Vec3::from(t) * TO_CM)
}

/// The bytes of an image: its buffer view, a data URI, or a file beside the
/// glTF (`beside`).
fn image_bytes(img: &gltf::Image, buffers: &[Vec<u8>], beside: Option<&Path>) -> Option<Vec<u8>> {
    use base64::Engine as _;
    match img.source() {
        gltf::image::Source::View { view, .. } => {
            let buf = buffers.get(view.buffer().index())?;
            buf.get(view.offset()..view.offset().checked_add(view.length())?).map(<[u8]>::to_vec)
        }
        gltf::image::Source::Uri { uri, .. } if uri.starts_with("data:") => base64::engine::general_purpose::STANDARD.decode(uri.split_once(',')?.1).ok(),
        gltf::image::Source::Uri { uri, .. } => std::fs::read(beside?.join(uri)).ok(),
    }
}

/// A material's base colour (linear RGBA) and texture (None when it does
/// not decode: the colour alone then).
fn material_of(
    m: &gltf::Material,
    buffers: &[Vec<u8>],
    beside: Option<&Path>,
    cache: &mut HashMap<usize, Option<Arc<Texture>>>,
) -> ([f32; 4], Option<Arc<Texture>>) {
    let pbr = m.pbr_metallic_roughness();
    let color = pbr.base_color_factor();
    let color = if color.iter().all(|c| c.is_finite()) { color } else { [0.8, 0.8, 0.8, 1.0] };
    let texture = pbr.base_color_texture().and_then(|info| {
        let img = info.texture().source();
        cache
            .entry(img.index())
            .or_insert_with(|| {
                let bytes = image_bytes(&img, buffers, beside)?;
                let rgba = image::load_from_memory(&bytes).ok()?.to_rgba8();
                Some(Arc::new(Texture { width: rgba.width(), height: rgba.height(), rgba: rgba.into_raw() }))
            })
            .clone()
    });
    (color, texture)
}

/// The character's meshes in a parsed file, bound to the skeleton the
/// importer reads from it (None: no mesh follows the skeleton).
pub(super) fn mesh_of(g: &gltf::Gltf, buffers: &[Vec<u8>], p: &str, beside: Option<&Path>) -> Result<Option<SkinnedMesh>, GltfImportError> {
    let SkinJoints { order, parent_of } = skin_joints(g, p)?;
    let nodes: Vec<gltf::Node> = g.nodes().collect();
    let mut joint_of: HashMap<usize, usize> = HashMap::new();
    order.iter().enumerate().for_each(|(j, &n)| _ = joint_of.insert(n, j));
    // The uniform scale of the nodes above each joint's root joint.
    let scale_above = |mut at: Option<usize>| {
        let mut s = 1f32;
        let mut steps = 0;
        while let Some(a) = at.filter(|_| steps < nodes.len()) {
            s *= Vec3::from(nodes[a].transform().decomposed().2).x;
            at = parent_of[a];
            steps += 1;
        }
        s
    };
    let mut root_scale = vec![1f32; order.len()];
    for (j, &n) in order.iter().enumerate() {
        root_scale[j] = match parent_of[n].and_then(|q| joint_of.get(&q)) {
            Some(&pj) => root_scale[pj],
            None => scale_above(parent_of[n]),
        };
    }
    let skin = g.skins().next().expect("skin_joints found one skin");
    let skin_joint: Vec<usize> = skin.joints().map(|n| joint_of[&n.index()]).collect();
    let ibms: Vec<Mat4> = skin
        .reader(|b| buffers.get(b.index()).map(Vec::as_slice))
        .read_inverse_bind_matrices()
        .map(|it| it.map(|m| Mat4::from_cols_array_2d(&m)).collect())
        .unwrap_or_default();
    let mut inverse_bind: Vec<Option<Mat4>> = vec![None; order.len()];
    for (k, &j) in skin_joint.iter().enumerate() {
        let mut ib = ibms.get(k).copied().unwrap_or(Mat4::IDENTITY);
        ib.w_axis = (ib.w_axis.truncate() * TO_CM).extend(ib.w_axis.w);
        if ib.is_finite() {
            inverse_bind[j].get_or_insert(Mat4::from_scale(Vec3::splat(root_scale[j])) * ib);
        }
    }
    let mut vertices: Vec<SkinVertex> = Vec::new();
    let mut parts: Vec<Part> = Vec::new();
    let mut textures = HashMap::new();
    for node in g.nodes() {
        let Some(mesh) = node.mesh() else { continue };
        let skinned = node.skin().is_some();
        // A mesh under a joint (not skinned) follows that joint rigidly.
        let (rigid, local) = if skinned {
            (None, Mat4::IDENTITY)
        } else {
            let (mut at, mut local, mut steps) = (Some(node.index()), Mat4::IDENTITY, 0);
            let mut holder = None;
            // (A parent cycle cannot go on longer than there are nodes.)
            while let Some(a) = at.filter(|_| steps <= nodes.len()) {
                if let Some(&j) = joint_of.get(&a) {
                    holder = Some(j);
                    break;
                }
                local = local_cm(&nodes[a]) * local;
                at = parent_of[a];
                steps += 1;
            }
            let Some(j) = holder else { continue };
            // Into the joint's frame, then back through its inverse bind,
            // which the skin's own vertices on that joint share.
            let ib = inverse_bind[j].unwrap_or(Mat4::IDENTITY);
            (Some(j), ib.inverse() * Mat4::from_scale(Vec3::splat(root_scale[j])) * local)
        };
        for prim in mesh.primitives() {
            if prim.mode() != gltf::mesh::Mode::Triangles {
                continue;
            }
            let read = crate::catch_quietly(std::panic::AssertUnwindSafe(|| {
                let r = prim.reader(|b| buffers.get(b.index()).map(Vec::as_slice));
                let pos: Vec<[f32; 3]> = r.read_positions()?.collect();
                let nrm: Option<Vec<[f32; 3]>> = r.read_normals().map(|i| i.collect());
                let uv: Option<Vec<[f32; 2]>> = r.read_tex_coords(0).map(|i| i.into_f32().collect());
                let sets: Vec<Influences> =
                    (0..2).map_while(|set| Some((r.read_joints(set)?.into_u16().collect(), r.read_weights(set)?.into_f32().collect()))).collect();
                let idx: Vec<u32> = r.read_indices().map_or_else(|| (0..pos.len() as u32).collect(), |i| i.into_u32().collect());
                Some((pos, nrm, uv, sets, idx))
            }));
            let Ok(Some((pos, nrm, uv, sets, idx))) = read else {
                return Err(GltfImportError::Malformed(p.to_string(), format!("mesh {}: its vertices cannot be read", mesh.index())));
            };
            let base = vertices.len() as u32;
            for (i, &q) in pos.iter().enumerate() {
                let (joints, weights) = match rigid {
                    Some(j) => top_four(&[], j as u32),
                    None => {
                        let influences: Vec<(u32, f32)> = sets
                            .iter()
                            .filter_map(|(js, ws)| Some((js.get(i)?, ws.get(i)?)))
                            .flat_map(|(js, ws)| (0..4).filter_map(|k| skin_joint.get(js[k] as usize).map(|&j| (j as u32, ws[k]))))
                            .collect();
                        top_four(&influences, 0)
                    }
                };
                let n = nrm.as_ref().and_then(|n| n.get(i)).map_or(Vec3::Y, |&n| Vec3::from(n));
                vertices.push(SkinVertex {
                    position: local.transform_point3(Vec3::from(q) * TO_CM),
                    normal: local.transform_vector3(n).try_normalize().unwrap_or(Vec3::Y),
                    uv: uv.as_ref().and_then(|u| u.get(i)).map_or(Vec2::ZERO, |&u| Vec2::from(u)),
                    joints,
                    weights,
                });
            }
            let indices: Vec<u32> = idx.chunks_exact(3).filter(|t| t.iter().all(|&i| (i as usize) < pos.len())).flatten().map(|&i| base + i).collect();
            let (base_color, texture) = material_of(&prim.material(), buffers, beside, &mut textures);
            parts.push(Part { indices, base_color, texture });
        }
    }
    if vertices.is_empty() {
        return Ok(None);
    }
    let inverse_bind = inverse_bind.into_iter().map(|m| m.unwrap_or(Mat4::IDENTITY)).collect();
    let mesh = SkinnedMesh { vertices, parts, inverse_bind };
    Ok(mesh.check(order.len()).ok().map(|_| mesh))
}

/// The character's meshes in a .glb / .gltf, bound to the skeleton
/// [`super::load`] reads from it (None: the file has no mesh that follows it).
pub fn load_mesh(path: &Path) -> Result<Option<SkinnedMesh>, GltfImportError> {
    let p = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| GltfImportError::Io(p.clone(), e.to_string()))?;
    let g = parse_document(&bytes, &p)?;
    let beside = path.parent().unwrap_or(Path::new("."));
    let buffers = read_buffers(&g, &p, Some(beside))?;
    mesh_of(&g, &buffers, &p, Some(beside))
}
