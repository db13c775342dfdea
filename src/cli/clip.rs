//! Clip inspection and conversion: `info`, `fk`, `convert`.

use anyhow::Result;
use serde::Serialize;

use super::args::{ConvertArgs, FileArgs};
use super::{check_fps, load, say, say_json};
use nemf::motion::Motion;

/// Indices of joints that have channels (End Sites are never joints here).
fn channel_joints(m: &Motion) -> Vec<usize> {
    (0..m.joints()).filter(|&j| !m.skeleton.joints[j].channels.is_empty()).collect()
}

fn names<'a>(m: &'a Motion, idx: &[usize]) -> Vec<&'a str> {
    idx.iter().map(|&j| m.skeleton.joints[j].name.as_str()).collect()
}

#[derive(Serialize)]
struct InfoJson<'a> {
    joints: usize,
    frames: usize,
    fps: f32,
    names: Vec<&'a str>,
    animations: Vec<nemf::io::AnimationInfo>,
}

pub fn info(a: FileArgs) -> Result<()> {
    let m = load(&a.file)?;
    let animations = nemf::io::animations(&a.file)?;
    let idx = channel_joints(&m);
    let names = names(&m, &idx);
    if a.json {
        return say_json(&InfoJson { joints: idx.len(), frames: m.frames(), fps: m.fps, names, animations });
    }
    say(format_args!("{}: {} joints, {} frames at {} fps ({:.2} s)", a.file.display(), idx.len(), m.frames(), m.fps, m.frames() as f32 / m.fps))?;
    say(format_args!("joints: {}", names.join(", ")))?;
    if animations.len() > 1 {
        let list: Vec<String> = animations.iter().enumerate().map(|(i, x)| format!("{i}: {} ({} frames at {} fps)", x.name, x.frames, x.fps)).collect();
        say(format_args!("animations (--animation NAME|INDEX): {}", list.join("; ")))?;
    }
    Ok(())
}

#[derive(Serialize)]
struct FkJson<'a> {
    names: Vec<&'a str>,
    fps: f32,
    /// Per frame, per joint with channels: world position (non-finite → null).
    positions: Vec<Vec<[f32; 3]>>,
}

pub fn fk(a: FileArgs) -> Result<()> {
    let m = load(&a.file)?;
    let idx = channel_joints(&m);
    let w = m.fk();
    let rows = (0..m.frames()).map(|f| {
        let p = w.frame_positions(f);
        idx.iter().map(|&j| p[j].to_array()).collect::<Vec<_>>()
    });
    if a.json {
        return say_json(&FkJson { names: names(&m, &idx), fps: m.fps, positions: rows.collect() });
    }
    let mut text = String::new();
    for row in rows {
        let cells: Vec<String> = row.iter().map(|p| format!("{:.4} {:.4} {:.4}", p[0], p[1], p[2])).collect();
        text.push_str(&cells.join("  "));
        text.push('\n');
    }
    if text.is_empty() {
        return Ok(());
    }
    say(text.trim_end())
}

pub fn convert(a: ConvertArgs) -> Result<()> {
    if let Some(f) = a.fps {
        check_fps("--fps", f)?;
    }
    // glTF keys are sampled at the requested rate directly (else the file's own).
    let (m, rate) = nemf::io::load_animation(&a.input, a.fps, &super::animation())?;
    match rate {
        Some(nemf::io::gltf::KeyRate::FileKeys(f)) => eprintln!("{}: keys at {f} fps (the file's own rate)", a.input.display()),
        Some(nemf::io::gltf::KeyRate::Resampled(f)) => {
            eprintln!("{}: keys are not on one uniform time grid: resampled at {f} fps (--fps to choose)", a.input.display())
        }
        _ => {}
    }
    let m = match a.fps {
        Some(f) => m.resample(f),
        None => m,
    };
    Ok(nemf::io::save_motion(&m, &a.output, a.order.map(|o| o.euler()))?)
}
