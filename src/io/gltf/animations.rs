//! The animations a glTF file holds (`nemf info`, `--animation`): each
//! one's name, length and key rate, without building its clip.

use std::path::Path;

use super::document::{GltfImportError, parse_document, read_buffers};
use super::import::{DEFAULT_FPS, animation_name, uniform_rate};
use crate::io::AnimationInfo;

/// The animations of a glTF file: name (or "animation N" for an unnamed
/// one), frames at its rate, and that rate (its keys' own when uniform).
pub fn animations(path: &Path) -> Result<Vec<AnimationInfo>, GltfImportError> {
    let p = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| GltfImportError::Io(p.clone(), e.to_string()))?;
    let g = parse_document(&bytes, &p)?;
    let buffers = read_buffers(&g, &p, Some(path.parent().unwrap_or(Path::new("."))))?;
    let out = crate::catch_quietly(std::panic::AssertUnwindSafe(|| {
        g.animations()
            .map(|a| {
                let tracks: Vec<Vec<f32>> =
                    a.channels().filter_map(|ch| ch.reader(|b| buffers.get(b.index()).map(|v| v.as_slice())).read_inputs().map(|i| i.collect())).collect();
                let duration = tracks.iter().flatten().cloned().fold(0f32, f32::max);
                let fps = uniform_rate(tracks.iter().map(Vec::as_slice)).map_or(DEFAULT_FPS, |f| (f * 1000.0).round() / 1000.0);
                let frames = (f64::from(duration) * f64::from(fps) + 1e-3).floor().clamp(0.0, 1e9) as usize + 1;
                AnimationInfo { name: animation_name(&a), frames, fps }
            })
            .collect()
    }));
    out.map_err(|panic| GltfImportError::Malformed(p, format!("the glTF reader failed: {}", crate::panic_message(panic.as_ref()))))
}
