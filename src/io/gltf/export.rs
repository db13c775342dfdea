//! glTF 2.0 binary (.glb) export: the skeleton as a node hierarchy, a skin
//! with inverse bind matrices, a procedural box per bone skinned to it, and
//! one animation (rotation per joint, translation for joints that move).
//! Metres, Y up, right-handed, as glTF requires.

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::path::Path;

use glam::{Mat4, Quat, Vec3};
use gltf::json::{self as gj, validation::Checked::Valid, validation::USize64};

use crate::motion::mesh::SkinnedMesh;
use crate::motion::skeleton::Motion;

#[derive(Debug, thiserror::Error)]
pub enum GltfError {
    #[error("{0}:0: cannot write: {1}")]
    Io(String, std::io::Error),
    #[error("clip has no frames")]
    Empty,
    #[error("cannot encode glTF: {0}")]
    Encode(String),
}

/// Binary buffer being assembled; every view starts 4-byte aligned.
struct Bin {
    data: Vec<u8>,
    views: Vec<gj::buffer::View>,
    accessors: Vec<gj::Accessor>,
}

impl Bin {
    fn view(&mut self, bytes: &[u8], target: Option<gj::buffer::Target>) -> gj::Index<gj::buffer::View> {
        while !self.data.len().is_multiple_of(4) {
            self.data.push(0);
        }
        let offset = self.data.len();
        self.data.extend_from_slice(bytes);
        self.views.push(gj::buffer::View {
            buffer: gj::Index::new(0),
            byte_length: USize64(bytes.len() as u64),
            byte_offset: Some(USize64(offset as u64)),
            byte_stride: None,
            name: None,
            target: target.map(Valid),
            extensions: None,
            extras: Default::default(),
        });
        gj::Index::new(self.views.len() as u32 - 1)
    }

    #[allow(clippy::too_many_arguments)]
    fn accessor(
        &mut self,
        bytes: &[u8],
        count: usize,
        comp: gj::accessor::ComponentType,
        ty: gj::accessor::Type,
        target: Option<gj::buffer::Target>,
        min: Option<serde_json::Value>,
        max: Option<serde_json::Value>,
    ) -> gj::Index<gj::Accessor> {
        let view = self.view(bytes, target);
        self.accessors.push(gj::Accessor {
            buffer_view: Some(view),
            byte_offset: None,
            count: USize64(count as u64),
            component_type: Valid(gj::accessor::GenericComponentType(comp)),
            extensions: None,
            extras: Default::default(),
            type_: Valid(ty),
            min,
            max,
            name: None,
            normalized: false,
            sparse: None,
        });
        gj::Index::new(self.accessors.len() as u32 - 1)
    }

    fn floats(&mut self, v: &[f32], ty: gj::accessor::Type, target: Option<gj::buffer::Target>, bounds: bool) -> gj::Index<gj::Accessor> {
        let width = match ty {
            gj::accessor::Type::Scalar => 1,
            gj::accessor::Type::Vec2 => 2,
            gj::accessor::Type::Vec3 => 3,
            gj::accessor::Type::Vec4 => 4,
            gj::accessor::Type::Mat4 => 16,
            _ => 1,
        };
        let (min, max) = if bounds {
            let mut lo = vec![f32::INFINITY; width];
            let mut hi = vec![f32::NEG_INFINITY; width];
            for c in v.chunks_exact(width) {
                for k in 0..width {
                    lo[k] = lo[k].min(c[k]);
                    hi[k] = hi[k].max(c[k]);
                }
            }
            (Some(serde_json::json!(lo)), Some(serde_json::json!(hi)))
        } else {
            (None, None)
        };
        let bytes: Vec<u8> = v.iter().flat_map(|f| f.to_le_bytes()).collect();
        self.accessor(&bytes, v.len() / width, gj::accessor::ComponentType::F32, ty, target, min, max)
    }
}

/// A unit box from `a` to `b` with a square cross-section of side `w`:
/// 24 vertices (flat normals), 36 indices.
fn bone_box(a: Vec3, b: Vec3, w: f32, pos: &mut Vec<f32>, nrm: &mut Vec<f32>, idx: &mut Vec<u16>) {
    let axis = b - a;
    let len = axis.length().max(1e-6);
    let d = axis / len;
    let side = if d.y.abs() < 0.9 { Vec3::Y } else { Vec3::X };
    let u = d.cross(side).normalize() * (w * 0.5);
    let v = d.cross(u).normalize() * (w * 0.5);
    let corner = |i: usize| -> Vec3 {
        let (s, t, e) = (if i & 1 == 0 { -1.0 } else { 1.0 }, if i & 2 == 0 { -1.0 } else { 1.0 }, i & 4 != 0);
        (if e { b } else { a }) + u * s + v * t
    };
    // Faces as corner quads with their outward normal.
    let faces: [([usize; 4], Vec3); 6] = [
        ([0, 2, 3, 1], -d),
        ([4, 5, 7, 6], d),
        ([0, 1, 5, 4], -v.normalize()),
        ([2, 6, 7, 3], v.normalize()),
        ([0, 4, 6, 2], -u.normalize()),
        ([1, 3, 7, 5], u.normalize()),
    ];
    for (quad, n) in faces {
        let base = (pos.len() / 3) as u16;
        let cs: Vec<Vec3> = quad.iter().map(|&i| corner(i)).collect();
        // Keep counter-clockwise winding seen from outside.
        let flip = (cs[1] - cs[0]).cross(cs[2] - cs[0]).dot(n) < 0.0;
        for c in &cs {
            pos.extend_from_slice(&c.to_array());
            nrm.extend_from_slice(&n.to_array());
        }
        let tri: [u16; 6] = if flip { [0, 2, 1, 0, 3, 2] } else { [0, 1, 2, 0, 2, 3] };
        idx.extend(tri.iter().map(|k| base + k));
    }
}

/// The plain figure: a box from every joint to each child (and end site),
/// skinned to the parent, bound in the rest pose (`bind`: world positions).
fn box_figure(bin: &mut Bin, skel: &crate::motion::Skeleton, bind: &[Vec3], s: f32) -> (gj::Mesh, Vec<f32>) {
    let (mut pos, mut nrm, mut idx, mut jnt, mut wgt) = (vec![], vec![], vec![], vec![], vec![]);
    let height = bind.iter().map(|p| p.y).fold(f32::MIN, f32::max) - bind.iter().map(|p| p.y).fold(f32::MAX, f32::min);
    let width = (height.abs().max(0.5) * 0.04).clamp(0.01, 0.08);
    let mut push_bone = |a: Vec3, b: Vec3, j: usize, pos: &mut Vec<f32>, nrm: &mut Vec<f32>, idx: &mut Vec<u16>| {
        if (b - a).length() < 1e-4 {
            return;
        }
        let before = pos.len() / 3;
        bone_box(a, b, width, pos, nrm, idx);
        for _ in before..pos.len() / 3 {
            jnt.extend_from_slice(&[j as u16, 0, 0, 0]);
            wgt.extend_from_slice(&[1.0f32, 0.0, 0.0, 0.0]);
        }
    };
    for (j, joint) in skel.joints.iter().enumerate() {
        if let Some(p) = joint.parent {
            push_bone(bind[p], bind[j], p, &mut pos, &mut nrm, &mut idx);
        }
    }
    for site in &skel.end_sites {
        push_bone(bind[site.parent], bind[site.parent] + site.offset * s, site.parent, &mut pos, &mut nrm, &mut idx);
    }
    if pos.is_empty() {
        // A single joint: still give viewers something to show.
        push_bone(Vec3::ZERO, Vec3::Y * 0.1, 0, &mut pos, &mut nrm, &mut idx);
    }
    let array = Some(gj::buffer::Target::ArrayBuffer);
    let p_acc = bin.floats(&pos, gj::accessor::Type::Vec3, array, true);
    let n_acc = bin.floats(&nrm, gj::accessor::Type::Vec3, array, false);
    let j_bytes: Vec<u8> = jnt.iter().flat_map(|v: &u16| v.to_le_bytes()).collect();
    let j_acc = bin.accessor(&j_bytes, jnt.len() / 4, gj::accessor::ComponentType::U16, gj::accessor::Type::Vec4, array, None, None);
    let w_acc = bin.floats(&wgt, gj::accessor::Type::Vec4, array, false);
    let i_bytes: Vec<u8> = idx.iter().flat_map(|v| v.to_le_bytes()).collect();
    let i_acc = bin.accessor(
        &i_bytes,
        idx.len(),
        gj::accessor::ComponentType::U16,
        gj::accessor::Type::Scalar,
        Some(gj::buffer::Target::ElementArrayBuffer),
        None,
        None,
    );
    let mut attributes = BTreeMap::new();
    attributes.insert(Valid(gj::mesh::Semantic::Positions), p_acc);
    attributes.insert(Valid(gj::mesh::Semantic::Normals), n_acc);
    attributes.insert(Valid(gj::mesh::Semantic::Joints(0)), j_acc);
    attributes.insert(Valid(gj::mesh::Semantic::Weights(0)), w_acc);
    let mesh = gj::Mesh {
        name: Some("bones".into()),
        primitives: vec![gj::mesh::Primitive {
            attributes,
            indices: Some(i_acc),
            material: None,
            mode: Valid(gj::mesh::Mode::Triangles),
            targets: None,
            extensions: None,
            extras: Default::default(),
        }],
        weights: None,
        extensions: None,
        extras: Default::default(),
    };
    let ibm: Vec<f32> = bind.iter().flat_map(|p| Mat4::from_translation(-*p).to_cols_array()).collect();
    (mesh, ibm)
}

/// The materials, textures, images and samplers a character's mesh adds.
#[derive(Default)]
struct Looks {
    materials: Vec<gj::Material>,
    textures: Vec<gj::Texture>,
    images: Vec<gj::Image>,
    samplers: Vec<gj::texture::Sampler>,
}

/// A texture as PNG bytes (None when its pixels do not make an image).
fn png(t: &crate::motion::mesh::Texture) -> Option<Vec<u8>> {
    let img = image::RgbaImage::from_raw(t.width, t.height, t.rgba.clone())?;
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png).ok()?;
    Some(out.into_inner())
}

/// The character's own mesh, `s` × its units in metres: one primitive per
/// part with its material (base colour, texture as PNG), and its inverse
/// bind matrices (column-major, translations in metres).
fn character(bin: &mut Bin, body: &SkinnedMesh, s: f32, looks: &mut Looks) -> (gj::Mesh, Vec<f32>) {
    let array = Some(gj::buffer::Target::ArrayBuffer);
    let pos: Vec<f32> = body.vertices.iter().flat_map(|v| (v.position * s).to_array()).collect();
    let nrm: Vec<f32> = body.vertices.iter().flat_map(|v| v.normal.try_normalize().unwrap_or(Vec3::Y).to_array()).collect();
    let jnt: Vec<u8> = body.vertices.iter().flat_map(|v| v.joints).flat_map(|j| (j as u16).to_le_bytes()).collect();
    let wgt: Vec<f32> = body.vertices.iter().flat_map(|v| v.weights).collect();
    let mut attributes = BTreeMap::new();
    attributes.insert(Valid(gj::mesh::Semantic::Positions), bin.floats(&pos, gj::accessor::Type::Vec3, array, true));
    attributes.insert(Valid(gj::mesh::Semantic::Normals), bin.floats(&nrm, gj::accessor::Type::Vec3, array, false));
    let joints = bin.accessor(&jnt, body.vertices.len(), gj::accessor::ComponentType::U16, gj::accessor::Type::Vec4, array, None, None);
    attributes.insert(Valid(gj::mesh::Semantic::Joints(0)), joints);
    attributes.insert(Valid(gj::mesh::Semantic::Weights(0)), bin.floats(&wgt, gj::accessor::Type::Vec4, array, false));
    if body.parts.iter().any(|p| p.texture.is_some()) {
        let uv: Vec<f32> = body.vertices.iter().flat_map(|v| v.uv.to_array()).collect();
        attributes.insert(Valid(gj::mesh::Semantic::TexCoords(0)), bin.floats(&uv, gj::accessor::Type::Vec2, array, false));
    }
    let mut images: Vec<(*const crate::motion::mesh::Texture, u32)> = Vec::new();
    let mut primitives = Vec::new();
    for part in body.parts.iter().filter(|p| !p.indices.is_empty()) {
        let texture = part.texture.as_ref().and_then(|t| {
            let key = std::sync::Arc::as_ptr(t);
            if let Some(&(_, k)) = images.iter().find(|(p, _)| *p == key) {
                return Some(k);
            }
            let bytes = png(t)?;
            let view = bin.view(&bytes, None);
            if looks.samplers.is_empty() {
                looks.samplers.push(gj::texture::Sampler::default());
            }
            looks.images.push(gj::Image {
                buffer_view: Some(view),
                mime_type: Some(gj::image::MimeType("image/png".into())),
                name: None,
                uri: None,
                extensions: None,
                extras: Default::default(),
            });
            looks.textures.push(gj::Texture {
                name: None,
                sampler: Some(gj::Index::new(0)),
                source: gj::Index::new(looks.images.len() as u32 - 1),
                extensions: None,
                extras: Default::default(),
            });
            let k = looks.textures.len() as u32 - 1;
            images.push((key, k));
            Some(k)
        });
        let c = part.base_color.map(|c| if c.is_finite() { c.clamp(0.0, 1.0) } else { 1.0 });
        let mut material = gj::Material::default();
        material.pbr_metallic_roughness.base_color_factor = gj::material::PbrBaseColorFactor(c);
        material.pbr_metallic_roughness.metallic_factor = gj::material::StrengthFactor(0.0);
        material.pbr_metallic_roughness.base_color_texture =
            texture.map(|k| gj::texture::Info { index: gj::Index::new(k), tex_coord: 0, extensions: None, extras: Default::default() });
        if c[3] < 1.0 {
            material.alpha_mode = Valid(gj::material::AlphaMode::Blend);
        }
        looks.materials.push(material);
        let i_bytes: Vec<u8> = part.indices.iter().flat_map(|i| i.to_le_bytes()).collect();
        let target = Some(gj::buffer::Target::ElementArrayBuffer);
        let indices = bin.accessor(&i_bytes, part.indices.len(), gj::accessor::ComponentType::U32, gj::accessor::Type::Scalar, target, None, None);
        primitives.push(gj::mesh::Primitive {
            attributes: attributes.clone(),
            indices: Some(indices),
            material: Some(gj::Index::new(looks.materials.len() as u32 - 1)),
            mode: Valid(gj::mesh::Mode::Triangles),
            targets: None,
            extensions: None,
            extras: Default::default(),
        });
    }
    let mesh = gj::Mesh { name: Some("character".into()), primitives, weights: None, extensions: None, extras: Default::default() };
    let ibm = body
        .inverse_bind
        .iter()
        .flat_map(|ib| {
            let mut m = *ib;
            m.w_axis = (m.w_axis.truncate() * s).extend(1.0);
            m.to_cols_array()
        })
        .collect();
    (mesh, ibm)
}

/// One LINEAR sampler and the channel driving `node`'s `path` with it.
fn add_track(
    samplers: &mut Vec<gj::animation::Sampler>,
    channels: &mut Vec<gj::animation::Channel>,
    input: gj::Index<gj::Accessor>,
    output: gj::Index<gj::Accessor>,
    node: usize,
    path: gj::animation::Property,
) {
    samplers.push(gj::animation::Sampler {
        input,
        interpolation: Valid(gj::animation::Interpolation::Linear),
        output,
        extensions: None,
        extras: Default::default(),
    });
    channels.push(gj::animation::Channel {
        sampler: gj::Index::new(samplers.len() as u32 - 1),
        target: gj::animation::Target { node: gj::Index::new(node as u32), path: Valid(path), extensions: None, extras: Default::default() },
        extensions: None,
        extras: Default::default(),
    });
}

/// Encodes a clip as .glb bytes. `cm_per_unit` converts the clip's units
/// (1 for centimetre BVH) to metres via /100.
pub fn to_glb(m: &Motion, cm_per_unit: f32) -> Result<Vec<u8>, GltfError> {
    to_glb_with(m, cm_per_unit, None)
}

/// [`to_glb`] with the character's own mesh (`body`, bound to the clip's
/// skeleton: an FBX character's meshes, materials and textures) instead of
/// the box figure.
pub fn to_glb_with(m: &Motion, cm_per_unit: f32, body: Option<&SkinnedMesh>) -> Result<Vec<u8>, GltfError> {
    let body = body.filter(|b| b.parts.iter().any(|p| !p.indices.is_empty()));
    if let Some(b) = body {
        b.check(m.skeleton.len()).map_err(|why| GltfError::Encode(format!("the character's mesh does not fit the clip's skeleton: {why}")))?;
    }
    let n = m.frames();
    if n == 0 {
        return Err(GltfError::Empty);
    }
    let s = cm_per_unit / 100.0;
    let skel = &m.skeleton;
    let nj = skel.len();
    let mut bin = Bin { data: Vec::new(), views: Vec::new(), accessors: Vec::new() };

    // Bind pose: rest offsets, identity rotations.
    let mut bind = vec![Vec3::ZERO; nj];
    for (j, joint) in skel.joints.iter().enumerate() {
        bind[j] = joint.parent.map_or(Vec3::ZERO, |p| bind[p]) + joint.offset * s;
    }
    // Nodes: joints, then end sites, then the mesh node.
    let mut nodes: Vec<gj::Node> =
        skel.joints.iter().map(|j| gj::Node { name: Some(j.name.clone()), translation: Some((j.offset * s).to_array()), ..Default::default() }).collect();
    let mut children: Vec<Vec<u32>> = vec![vec![]; nj + skel.end_sites.len()];
    for (j, joint) in skel.joints.iter().enumerate() {
        if let Some(p) = joint.parent {
            children[p].push(j as u32);
        }
    }
    for (e, site) in skel.end_sites.iter().enumerate() {
        let idx = nj + e;
        nodes.push(gj::Node {
            name: Some(format!("{}_end", skel.joints[site.parent].name)),
            translation: Some((site.offset * s).to_array()),
            ..Default::default()
        });
        children[site.parent].push(idx as u32);
    }
    for (i, c) in children.iter().enumerate() {
        if !c.is_empty() {
            nodes[i].children = Some(c.iter().map(|&k| gj::Index::new(k)).collect());
        }
    }

    let mut looks = Looks::default();
    let (mesh, ibm) = match body {
        Some(b) => character(&mut bin, b, s, &mut looks),
        None => box_figure(&mut bin, skel, &bind, s),
    };
    let meshes = vec![mesh];
    let mut skins = vec![];
    let ibm_acc = bin.floats(&ibm, gj::accessor::Type::Mat4, None, false);
    skins.push(gj::Skin {
        name: Some("skeleton".into()),
        inverse_bind_matrices: Some(ibm_acc),
        joints: (0..nj as u32).map(gj::Index::new).collect(),
        skeleton: Some(gj::Index::new(0)),
        extensions: None,
        extras: Default::default(),
    });
    let mesh_node = nodes.len() as u32;
    nodes.push(gj::Node { name: Some("body".into()), mesh: Some(gj::Index::new(0)), skin: Some(gj::Index::new(0)), ..Default::default() });

    // Animation.
    let times: Vec<f32> = (0..n).map(|f| f as f32 / m.fps).collect();
    let t_acc = bin.floats(&times, gj::accessor::Type::Scalar, None, true);
    let mut samplers = vec![];
    let mut channels = vec![];
    for j in 0..nj {
        let mut prev = Quat::IDENTITY;
        let mut rot = Vec::with_capacity(n * 4);
        for f in 0..n {
            let mut q = m.rot(f, j).normalize();
            // Consecutive keys on the same hemisphere: LINEAR (slerp) takes the short way.
            if q.dot(prev) < 0.0 {
                q = -q;
            }
            prev = q;
            rot.extend_from_slice(&q.to_array());
        }
        let out = bin.floats(&rot, gj::accessor::Type::Vec4, None, false);
        add_track(&mut samplers, &mut channels, t_acc, out, j, gj::animation::Property::Rotation);
        let moves = (0..n).any(|f| (m.trans(f, j) - skel.joints[j].offset).length() > 1e-5);
        if moves || skel.joints[j].parent.is_none() {
            let tr: Vec<f32> = (0..n).flat_map(|f| (m.trans(f, j) * s).to_array()).collect();
            let out = bin.floats(&tr, gj::accessor::Type::Vec3, None, false);
            add_track(&mut samplers, &mut channels, t_acc, out, j, gj::animation::Property::Translation);
        }
    }
    while !bin.data.len().is_multiple_of(4) {
        bin.data.push(0);
    }
    let roots: Vec<gj::Index<gj::Node>> =
        (0..nj).filter(|&j| skel.joints[j].parent.is_none()).map(|j| gj::Index::new(j as u32)).chain(std::iter::once(gj::Index::new(mesh_node))).collect();
    let root = gj::Root {
        asset: gj::Asset { generator: Some("NeMF Studio".into()), version: "2.0".into(), ..Default::default() },
        accessors: bin.accessors,
        buffer_views: bin.views,
        buffers: vec![gj::Buffer { byte_length: USize64(bin.data.len() as u64), name: None, uri: None, extensions: None, extras: Default::default() }],
        nodes,
        meshes,
        skins,
        materials: looks.materials,
        textures: looks.textures,
        images: looks.images,
        samplers: looks.samplers,
        animations: vec![gj::Animation { name: Some("motion".into()), channels, samplers, extensions: None, extras: Default::default() }],
        scenes: vec![gj::Scene { name: Some("scene".into()), nodes: roots, extensions: None, extras: Default::default() }],
        scene: Some(gj::Index::new(0)),
        ..Default::default()
    };
    let json = gj::serialize::to_string(&root).map_err(|e| GltfError::Encode(e.to_string()))?;
    let mut json = json.into_bytes();
    while json.len() % 4 != 0 {
        json.push(b' ');
    }
    let glb = gltf::binary::Glb {
        header: gltf::binary::Header { magic: *b"glTF", version: 2, length: (12 + 8 + json.len() + 8 + bin.data.len()) as u32 },
        json: Cow::Owned(json),
        bin: Some(Cow::Owned(bin.data)),
    };
    glb.to_vec().map_err(|e| GltfError::Encode(e.to_string()))
}

pub fn save_glb(m: &Motion, cm_per_unit: f32, path: &Path) -> Result<(), GltfError> {
    save_glb_with(m, cm_per_unit, None, path)
}

/// [`save_glb`] with the character's own mesh ([`to_glb_with`]).
pub fn save_glb_with(m: &Motion, cm_per_unit: f32, body: Option<&SkinnedMesh>, path: &Path) -> Result<(), GltfError> {
    let bytes = to_glb_with(m, cm_per_unit, body)?;
    crate::atomic_file::write(path, &bytes).map_err(|e| GltfError::Io(path.display().to_string(), e))
}
