//! BVH export: any clip as text, each joint in its own Euler order or all
//! in one, written atomically.

use std::fmt::Write as _;
use std::path::Path;

use glam::Vec3;

use crate::motion::rotation::EulerOrder;
use crate::motion::skeleton::{Channel, Motion};

/// Serialises a clip. With `order`, every joint's rotation channels are
/// written in that Euler order; otherwise each joint keeps its own.
pub fn write(m: &Motion, order: Option<EulerOrder>) -> String {
    let skel = &m.skeleton;
    let chans: Vec<Vec<Channel>> = skel
        .joints
        .iter()
        .map(|j| {
            let mut pos: Vec<Channel> = j.channels.iter().copied().filter(|c| matches!(c, Channel::Position(_))).collect();
            let rot_order = order.unwrap_or_else(|| j.rotation_order());
            let has_rot = j.channels.iter().any(|c| matches!(c, Channel::Rotation(_)));
            if has_rot || (order.is_some() && !j.channels.is_empty()) {
                pos.extend(rot_order.0.iter().map(|&a| Channel::Rotation(a)));
            }
            pos
        })
        .collect();
    let mut s = String::with_capacity(64 * 1024);
    s.push_str("HIERARCHY\n");
    // Explicit stack: (joint, depth, closing?) to stay safe on deep chains.
    let roots: Vec<usize> = (0..skel.len()).filter(|&j| skel.joints[j].parent.is_none()).collect();
    let mut stack: Vec<(usize, usize, bool)> = roots.iter().rev().map(|&r| (r, 0, false)).collect();
    // The order joints appear in the hierarchy, which is the order a reader
    // assigns the motion columns in (not the clip's own joint order, which
    // need not be depth first: glTF imports, breadth-first rigs).
    let mut written = Vec::with_capacity(skel.len());
    while let Some((j, d, closing)) = stack.pop() {
        let ind = "  ".repeat(d);
        if closing {
            for e in skel.end_sites.iter().filter(|e| e.parent == j) {
                let _ = writeln!(s, "{ind}  End Site\n{ind}  {{\n{ind}    OFFSET {}\n{ind}  }}", v3(e.offset));
            }
            let _ = writeln!(s, "{ind}}}");
            continue;
        }
        written.push(j);
        let joint = &skel.joints[j];
        let kw = if joint.parent.is_none() { "ROOT" } else { "JOINT" };
        let _ = writeln!(s, "{ind}{kw} {}\n{ind}{{\n{ind}  OFFSET {}", joint.name, v3(joint.offset));
        let names: Vec<String> = chans[j].iter().map(channel_name).collect();
        let _ = writeln!(s, "{ind}  CHANNELS {} {}", names.len(), names.join(" "));
        stack.push((j, d, true));
        for c in skel.children(j).into_iter().rev() {
            stack.push((c, d + 1, false));
        }
    }
    let _ = writeln!(s, "MOTION\nFrames: {}\nFrame Time: {:.8}", m.frames(), 1.0 / m.fps as f64);
    for f in 0..m.frames() {
        let mut first = true;
        for &j in &written {
            let cs = &chans[j];
            let q = m.rot(f, j);
            let t = m.trans(f, j);
            let mut rot_done = false;
            for c in cs {
                match c {
                    Channel::Position(a) => push_val(&mut s, &mut first, t[a.index()]),
                    Channel::Rotation(_) if !rot_done => {
                        rot_done = true;
                        let ord = order.unwrap_or_else(|| skel.joints[j].rotation_order());
                        for v in ord.from_quat(q) {
                            push_val(&mut s, &mut first, v);
                        }
                    }
                    Channel::Rotation(_) => {}
                }
            }
        }
        s.push('\n');
    }
    s
}

fn push_val(s: &mut String, first: &mut bool, v: f32) {
    if !*first {
        s.push(' ');
    }
    *first = false;
    let v = if v.abs() < 5e-7 { 0.0 } else { v };
    let _ = write!(s, "{v:.6}");
}

fn v3(v: Vec3) -> String {
    format!("{:.6} {:.6} {:.6}", v.x, v.y, v.z)
}

fn channel_name(c: &Channel) -> String {
    match c {
        Channel::Position(a) => format!("{}position", a.letter()),
        Channel::Rotation(a) => format!("{}rotation", a.letter()),
    }
}

/// Writes atomically: a temporary file beside the target, then a rename.
pub fn save(m: &Motion, path: &Path, order: Option<EulerOrder>) -> std::io::Result<()> {
    crate::atomic_file::write(path, write(m, order).as_bytes())
}
