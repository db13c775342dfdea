//! ASCII FBX 7.4 files written from synthetic clips, for the FBX reader's
//! tests: a skeleton of LimbNode models (each joint's rest translation as
//! its `Lcl Translation`), one animation stack per take with a rotation
//! curve node per joint and a translation curve node on the root (and on
//! every joint whose translation moves), and
//! optionally a quad mesh (skinned to the first two joints, or unskinned).

use std::fmt::Write as _;

use glam::{EulerRot, Quat, Vec3};
use nemf::motion::Motion;

/// FBX time units a second.
const KTIME: i64 = 46_186_158_000;

/// What goes in the file besides the skeleton.
#[derive(Clone, Copy, Debug, Default)]
pub struct Extras {
    /// A quad mesh skinned to joints 0 and 1.
    pub skinned_mesh: bool,
    /// A quad mesh and no skeleton at all (the skeleton is left out).
    pub mesh_only: bool,
    /// An extra null node between the scene and the root joint, translated
    /// by this and scaled by `armature_scale` (an exporter's armature object).
    pub armature: Option<Vec3>,
    pub armature_scale: f32,
    /// `UnitScaleFactor` (centimetres per file unit).
    pub unit_scale: f32,
}

/// XYZ Euler angles in degrees (FBX's default order: X first, then Y, then Z).
fn euler_deg(q: Quat) -> [f64; 3] {
    let (z, y, x) = q.to_euler(EulerRot::ZYX);
    [x.to_degrees() as f64, y.to_degrees() as f64, z.to_degrees() as f64]
}

fn list<T: std::fmt::Display>(v: &[T]) -> String {
    v.iter().map(|x| x.to_string()).collect::<Vec<_>>().join(",")
}

/// An ASCII FBX of `takes` (all on the same skeleton, `takes[0]`'s), each
/// sampled at its own frames.
pub fn ascii(takes: &[(&str, &Motion)], extras: Extras) -> String {
    let m0 = takes[0].1;
    let skel = &m0.skeleton;
    let unit = if extras.unit_scale > 0.0 { extras.unit_scale } else { 1.0 };
    let fps = m0.fps;
    let mut s = String::new();
    let _ = writeln!(s, "; FBX 7.4.0 project file\nFBXHeaderExtension:  {{\n\tFBXHeaderVersion: 1003\n\tFBXVersion: 7400\n\tCreator: \"nemf tests\"\n}}");
    let _ = writeln!(
        s,
        "GlobalSettings:  {{\n\tVersion: 1000\n\tProperties70:  {{\n\t\tP: \"UpAxis\", \"int\", \"Integer\", \"\",1\n\t\tP: \"UpAxisSign\", \"int\", \"Integer\", \"\",1\n\t\tP: \"FrontAxis\", \"int\", \"Integer\", \"\",2\n\t\tP: \"FrontAxisSign\", \"int\", \"Integer\", \"\",1\n\t\tP: \"CoordAxis\", \"int\", \"Integer\", \"\",0\n\t\tP: \"CoordAxisSign\", \"int\", \"Integer\", \"\",1\n\t\tP: \"UnitScaleFactor\", \"double\", \"Number\", \"\",{unit}\n\t\tP: \"TimeMode\", \"enum\", \"\", \"\",14\n\t\tP: \"CustomFrameRate\", \"double\", \"Number\", \"\",{fps}\n\t}}\n}}"
    );
    let _ = writeln!(s, "Objects:  {{");
    let mut conns = String::new();
    let model = |j: usize| 100_000 + j as i64;
    let armature = 99_999i64;
    let has_skeleton = !extras.mesh_only;
    if has_skeleton {
        if let Some(t) = extras.armature {
            let sc = if extras.armature_scale > 0.0 { extras.armature_scale } else { 1.0 };
            let _ = writeln!(
                s,
                "\tModel: {armature}, \"Model::Armature\", \"Null\" {{\n\t\tVersion: 232\n\t\tProperties70:  {{\n\t\t\tP: \"Lcl Translation\", \"Lcl Translation\", \"\", \"A\",{},{},{}\n\t\t\tP: \"Lcl Scaling\", \"Lcl Scaling\", \"\", \"A\",{sc},{sc},{sc}\n\t\t}}\n\t}}",
                t.x, t.y, t.z
            );
            let _ = writeln!(conns, "\tC: \"OO\",{armature},0");
        }
        for (j, joint) in skel.joints.iter().enumerate() {
            let attr = 200_000 + j as i64;
            let _ = writeln!(s, "\tNodeAttribute: {attr}, \"NodeAttribute::\", \"LimbNode\" {{\n\t\tTypeFlags: \"Skeleton\"\n\t}}");
            let o = joint.offset;
            let _ = writeln!(
                s,
                "\tModel: {}, \"Model::{}\", \"LimbNode\" {{\n\t\tVersion: 232\n\t\tProperties70:  {{\n\t\t\tP: \"Lcl Translation\", \"Lcl Translation\", \"\", \"A\",{},{},{}\n\t\t}}\n\t}}",
                model(j),
                joint.name,
                o.x,
                o.y,
                o.z
            );
            let parent = match joint.parent {
                Some(p) => model(p),
                None if extras.armature.is_some() => armature,
                None => 0,
            };
            let _ = writeln!(conns, "\tC: \"OO\",{attr},{}\n\tC: \"OO\",{},{parent}", model(j), model(j));
        }
    }
    if extras.skinned_mesh || extras.mesh_only {
        let _ = writeln!(s, "\tModel: 300001, \"Model::Body\", \"Mesh\" {{\n\t\tVersion: 232\n\t}}");
        let _ = writeln!(
            s,
            "\tGeometry: 300002, \"Geometry::Body\", \"Mesh\" {{\n\t\tVertices: *12 {{\n\t\t\ta: 0,90,0,10,90,0,10,110,0,0,110,0\n\t\t}}\n\t\tPolygonVertexIndex: *4 {{\n\t\t\ta: 0,1,2,-4\n\t\t}}\n\t\tGeometryVersion: 124\n\t}}"
        );
        let _ = writeln!(conns, "\tC: \"OO\",300001,0\n\tC: \"OO\",300002,300001");
        if extras.skinned_mesh && has_skeleton {
            let _ = writeln!(s, "\tDeformer: 300003, \"Deformer::Skin\", \"Skin\" {{\n\t\tVersion: 101\n\t}}");
            let _ = writeln!(conns, "\tC: \"OO\",300003,300002");
            for (k, (j, idx)) in [(0usize, "0,1"), (1, "2,3")].into_iter().enumerate() {
                let id = 300_010 + k as i64;
                let _ = writeln!(
                    s,
                    "\tDeformer: {id}, \"SubDeformer::C{k}\", \"Cluster\" {{\n\t\tVersion: 100\n\t\tIndexes: *2 {{\n\t\t\ta: {idx}\n\t\t}}\n\t\tWeights: *2 {{\n\t\t\ta: 1,1\n\t\t}}\n\t\tTransform: *16 {{\n\t\t\ta: 1,0,0,0,0,1,0,0,0,0,1,0,0,0,0,1\n\t\t}}\n\t\tTransformLink: *16 {{\n\t\t\ta: 1,0,0,0,0,1,0,0,0,0,1,0,0,0,0,1\n\t\t}}\n\t}}"
                );
                let _ = writeln!(conns, "\tC: \"OO\",{id},300003\n\tC: \"OO\",{},{id}", model(j));
            }
        }
    }
    if has_skeleton {
        let mut id = 1_000_000i64;
        for (name, m) in takes {
            let n = m.frames();
            let stop = ((n.max(1) - 1) as f64 / f64::from(m.fps) * KTIME as f64).round() as i64;
            let (stack, layer) = (id, id + 1);
            id += 2;
            let _ = writeln!(
                s,
                "\tAnimationStack: {stack}, \"AnimStack::{name}\", \"\" {{\n\t\tProperties70:  {{\n\t\t\tP: \"LocalStart\", \"KTime\", \"Time\", \"\",0\n\t\t\tP: \"LocalStop\", \"KTime\", \"Time\", \"\",{stop}\n\t\t}}\n\t}}\n\tAnimationLayer: {layer}, \"AnimLayer::Base\", \"\" {{\n\t}}"
            );
            let _ = writeln!(conns, "\tC: \"OO\",{layer},{stack}");
            let times: Vec<i64> = (0..n).map(|f| (f as f64 / f64::from(m.fps) * KTIME as f64).round() as i64).collect();
            for j in 0..m.joints() {
                let mut channels: Vec<(&str, Vec<[f64; 3]>)> = vec![("R", (0..n).map(|f| euler_deg(m.rot(f, j))).collect())];
                let moves = (0..n).any(|f| (m.trans(f, j) - m.skeleton.joints[j].offset).length() > 1e-6);
                if m.skeleton.joints[j].parent.is_none() || moves {
                    channels.push(("T", (0..n).map(|f| m.trans(f, j).to_array().map(f64::from)).collect()));
                }
                for (kind, values) in channels {
                    let node = id;
                    id += 1;
                    let _ = writeln!(s, "\tAnimationCurveNode: {node}, \"AnimCurveNode::{kind}\", \"\" {{\n\t}}");
                    let prop = if kind == "R" { "Lcl Rotation" } else { "Lcl Translation" };
                    let _ = writeln!(conns, "\tC: \"OO\",{node},{layer}\n\tC: \"OP\",{node},{}, \"{prop}\"", model(j));
                    for (axis, c) in ["d|X", "d|Y", "d|Z"].into_iter().enumerate() {
                        let curve = id;
                        id += 1;
                        let vals: Vec<f64> = values.iter().map(|v| v[axis]).collect();
                        let _ = writeln!(
                            s,
                            "\tAnimationCurve: {curve}, \"AnimCurve::\", \"\" {{\n\t\tDefault: 0\n\t\tKeyVer: 4009\n\t\tKeyTime: *{n} {{\n\t\t\ta: {}\n\t\t}}\n\t\tKeyValueFloat: *{n} {{\n\t\t\ta: {}\n\t\t}}\n\t\tKeyAttrFlags: *1 {{\n\t\t\ta: 260\n\t\t}}\n\t\tKeyAttrDataFloat: *4 {{\n\t\t\ta: 0,0,0,0\n\t\t}}\n\t\tKeyAttrRefCount: *1 {{\n\t\t\ta: {n}\n\t\t}}\n\t}}",
                            list(&times),
                            list(&vals)
                        );
                        let _ = writeln!(conns, "\tC: \"OP\",{curve},{node}, \"{c}\"");
                    }
                }
            }
        }
    }
    let _ = writeln!(s, "}}\nConnections:  {{\n{conns}}}");
    s
}
