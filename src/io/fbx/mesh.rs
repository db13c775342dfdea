//! The character's meshes of an FBX file bound to the skeleton `fbx` reads:
//! meshes a skin deforms (each cluster's bind pose taken into our rigid
//! joint frames) and meshes parented under a joint (rigid), triangulated,
//! one part per material with its base colour and texture.

use std::path::Path;

use glam::{DMat4, DVec3};

use super::{Fbx, FbxError, rigid};

/// A ufbx matrix (3×4, column-major affine) as glam's.
fn mat(m: &ufbx::Matrix) -> DMat4 {
    DMat4::from_cols_array(&[m.m00, m.m10, m.m20, 0.0, m.m01, m.m11, m.m21, 0.0, m.m02, m.m12, m.m22, 0.0, m.m03, m.m13, m.m23, 1.0])
}

/// The rigid part of an affine matrix, as a matrix.
fn rigid_mat(m: &DMat4) -> DMat4 {
    let (r, p) = rigid(m);
    DMat4::from_rotation_translation(r, p)
}

/// A material's base colour (linear RGBA) and its texture, read from the
/// file beside the FBX or from the bytes embedded in it (None when neither
/// decodes).
fn material_of(m: Option<&ufbx::Material>) -> ([f32; 4], Option<std::sync::Arc<crate::motion::mesh::Texture>>) {
    let Some(m) = m else { return ([0.8, 0.8, 0.8, 1.0], None) };
    let map = if m.pbr.base_color.has_value { &m.pbr.base_color } else { &m.fbx.diffuse_color };
    let v = map.value_vec4;
    let mut color = [v.x as f32, v.y as f32, v.z as f32, 1.0];
    if !(color.iter().all(|c| c.is_finite()) && map.has_value) {
        color = [0.8, 0.8, 0.8, 1.0];
    }
    let tex = m.pbr.base_color.texture.as_deref().or(m.fbx.diffuse_color.texture.as_deref());
    let image = tex.and_then(|t| {
        let bytes: Vec<u8> = if !t.content.is_empty() { t.content.to_vec() } else { std::fs::read(&*t.filename).ok()? };
        let img = image::load_from_memory(&bytes).ok()?.to_rgba8();
        Some(std::sync::Arc::new(crate::motion::mesh::Texture { width: img.width(), height: img.height(), rgba: img.into_raw() }))
    });
    // A texture carries the colour; the factor then is usually white.
    if image.is_some() && !m.pbr.base_color.has_value {
        color = [1.0, 1.0, 1.0, 1.0];
    }
    (color, image)
}

impl Fbx {
    /// The skinned meshes of the file bound to our joints (meshes a skin
    /// deforms, and meshes parented under a joint, which follow it rigidly).
    pub(super) fn meshes(&self) -> Option<crate::motion::mesh::SkinnedMesh> {
        use crate::motion::mesh::{Part, SkinVertex, SkinnedMesh, top_four};
        let mut joint_of = std::collections::HashMap::new();
        self.nodes.iter().enumerate().for_each(|(k, &i)| {
            joint_of.insert(i, k as u32);
        });
        let rest = self.world(None, 0.0);
        let mut inverse_bind: Vec<Option<DMat4>> = vec![None; self.nodes.len()];
        let mut vertices: Vec<SkinVertex> = Vec::new();
        let mut parts: Vec<Part> = Vec::new();
        for node in &self.scene.nodes {
            let Some(mesh) = node.mesh.as_deref() else { continue };
            if !mesh.vertex_position.exists || mesh.num_indices == 0 {
                continue;
            }
            let skin = mesh.skin_deformers.first().map(|s| &**s);
            // A rigid attachment: the nearest joint above the mesh's node.
            let mut holder = node.parent.as_deref();
            let rigid_joint = loop {
                match holder {
                    Some(h) => match joint_of.get(&(h.element.typed_id as usize)) {
                        Some(&j) => break Some(j),
                        None => holder = h.parent.as_deref(),
                    },
                    None => break None,
                }
            };
            let geometry_to_world = mat(&node.geometry_to_world);
            // Per cluster: our joint and the matrix taking the mesh's bind
            // pose into that joint's space.
            let clusters: Vec<Option<(u32, DMat4)>> = match skin {
                Some(s) => (&s.clusters)
                    .into_iter()
                    .map(|c| {
                        let j = *joint_of.get(&(c.bone_node.as_deref()?.element.typed_id as usize))?;
                        let bind = mat(&c.bind_to_world);
                        Some((j, rigid_mat(&bind).inverse() * bind * mat(&c.geometry_to_bone)))
                    })
                    .collect(),
                None => Vec::new(),
            };
            if skin.is_none() && rigid_joint.is_none() {
                continue;
            }
            for (j, ib) in clusters.iter().flatten() {
                inverse_bind[*j as usize].get_or_insert(*ib);
            }
            let rigid_ib = rigid_joint.map(|j| rigid_mat(&rest[j as usize]).inverse() * geometry_to_world);
            if let (Some(j), Some(ib)) = (rigid_joint, rigid_ib)
                && skin.is_none()
            {
                inverse_bind[j as usize].get_or_insert(ib);
            }
            let materials: Vec<&ufbx::Material> =
                if node.materials.is_empty() { (&mesh.materials).into_iter().collect() } else { (&node.materials).into_iter().collect() };
            let mut by_material: std::collections::BTreeMap<u32, Vec<u32>> = Default::default();
            let mut tri = vec![0u32; mesh.max_face_triangles * 3];
            for (fi, &face) in mesh.faces.iter().enumerate() {
                if face.num_indices < 3 {
                    continue;
                }
                let n = mesh.triangulate_face(&mut tri, face) as usize;
                let mat_index = mesh.face_material.get(fi).copied().unwrap_or(0);
                let out = by_material.entry(mat_index).or_default();
                for &ix in &tri[..n * 3] {
                    let ix = ix as usize;
                    let p = mesh.vertex_position[ix];
                    let nrm = if mesh.vertex_normal.exists { mesh.vertex_normal[ix] } else { ufbx::Vec3 { x: 0.0, y: 1.0, z: 0.0 } };
                    let uv = if mesh.vertex_uv.exists { mesh.vertex_uv[ix] } else { ufbx::Vec2 { x: 0.0, y: 0.0 } };
                    let (joints, weights) = match skin {
                        Some(s) => {
                            let v = mesh.vertex_indices.get(ix).and_then(|&v| s.vertices.get(v as usize));
                            let influences: Vec<(u32, f32)> = v
                                .map(|sv| {
                                    (0..sv.num_weights as usize)
                                        .filter_map(|k| s.weights.get(sv.weight_begin as usize + k))
                                        .filter_map(|w| clusters.get(w.cluster_index as usize).copied().flatten().map(|(j, _)| (j, w.weight as f32)))
                                        .collect()
                                })
                                .unwrap_or_default();
                            top_four(&influences, rigid_joint.unwrap_or(0))
                        }
                        None => top_four(&[], rigid_joint.unwrap_or(0)),
                    };
                    out.push(vertices.len() as u32);
                    // In the mesh's geometry space: every inverse bind starts there.
                    let pos = DVec3::new(p.x, p.y, p.z);
                    let nor = DVec3::new(nrm.x, nrm.y, nrm.z);
                    vertices.push(SkinVertex {
                        position: pos.as_vec3(),
                        normal: nor.as_vec3().normalize_or_zero(),
                        uv: glam::Vec2::new(uv.x as f32, 1.0 - uv.y as f32),
                        joints,
                        weights,
                    });
                }
            }
            for (m, indices) in by_material {
                let (base_color, texture) = material_of(materials.get(m as usize).copied());
                parts.push(Part { indices, base_color, texture });
            }
        }
        if vertices.is_empty() {
            return None;
        }
        let inverse_bind = inverse_bind.into_iter().map(|m| m.map_or(glam::Mat4::IDENTITY, |m| m.as_mat4())).collect();
        let mesh = SkinnedMesh { vertices, parts, inverse_bind };
        mesh.check(self.nodes.len()).ok().map(|_| mesh)
    }
}

/// The character's skinned meshes of an FBX file, bound to the skeleton
/// [`super::load`] reads from it (None: the file has no mesh that follows it).
pub fn load_mesh(path: &Path) -> Result<Option<crate::motion::mesh::SkinnedMesh>, FbxError> {
    Ok(Fbx::open(path)?.meshes())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motion::mesh::joint_matrices;

    /// Our skinning of the imported mesh (CPU reference of the GPU's) against
    /// ufbx's own evaluation of the file's skin, on every frame of the
    /// Blender-exported seed (a box skinned to a walking rig by envelopes).
    #[test]
    fn imported_skin_moves_as_ufbx_evaluates_it() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fuzz/corpus/fbx/seed-blender-binary.fbx");
        let fbx = Fbx::open(&path).unwrap();
        let mesh = fbx.meshes().expect("the seed has a skinned box");
        let m = fbx.motion(Some(0), None, "seed").unwrap();
        let world = m.fk();
        let stack = &fbx.scene.anim_stacks[0];
        let joint_of = |id: u32| fbx.nodes.iter().position(|&i| i == id as usize);
        let (mut worst_all, mut worst_four) = (0f64, 0f64);
        for f in 0..m.frames() {
            let skin_m = mesh.skin_matrices(&joint_matrices(&world, f));
            let four = mesh.skin(&skin_m);
            let time = stack.time_begin + f as f64 / fbx.fps;
            let opts = ufbx::EvaluateOpts { evaluate_skinning: true, ..Default::default() };
            let eval = ufbx::evaluate_scene(&fbx.scene, &stack.anim, time, opts).unwrap();
            let mut k = 0;
            for node in &eval.nodes {
                let Some(me) = node.mesh.as_deref() else { continue };
                let skin = me.skin_deformers.first().map(|s| &**s).expect("a skinned mesh");
                let to_world = if me.skinned_is_local { mat(&node.geometry_to_world) } else { DMat4::IDENTITY };
                let mut tri = vec![0u32; me.max_face_triangles * 3];
                for &face in me.faces.iter() {
                    let n = me.triangulate_face(&mut tri, face) as usize;
                    for &ix in &tri[..n * 3] {
                        let p = me.skinned_position[ix as usize];
                        let theirs = to_world.transform_point3(DVec3::new(p.x, p.y, p.z));
                        // Every weight of the file through our joints and inverse binds.
                        let sv = skin.vertices[me.vertex_indices[ix as usize] as usize];
                        let v = me.vertex_position[ix as usize];
                        let v = glam::Vec3::new(v.x as f32, v.y as f32, v.z as f32);
                        let (mut sum, mut all) = (0f32, glam::Vec3::ZERO);
                        for w in skin.weights.iter().skip(sv.weight_begin as usize).take(sv.num_weights as usize) {
                            let c = &skin.clusters[w.cluster_index as usize];
                            let j = joint_of(c.bone_node.as_deref().unwrap().element.typed_id).unwrap();
                            all += skin_m[j].transform_point3(v) * w.weight as f32;
                            sum += w.weight as f32;
                        }
                        worst_all = worst_all.max(((all / sum).as_dvec3() - theirs).length());
                        worst_four = worst_four.max((four[k].as_dvec3() - theirs).length());
                        k += 1;
                    }
                }
            }
            assert_eq!(k, four.len());
        }
        assert!(worst_all < 1e-2, "with every weight our skinning is {worst_all} units from ufbx's");
        // The largest four of Blender's envelope weights (up to 15 a vertex here)
        // stay within a few per cent of the 30-unit box.
        assert!(worst_four < 1.5, "with the largest four weights: {worst_four} units");
    }
}
