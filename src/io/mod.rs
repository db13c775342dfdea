//! File I/O shared by every format: atomic writes.

use std::io::Write;
use std::path::Path;

/// Writes `bytes` to a temporary file beside `path`, syncs it, then renames
/// it over `path`, so a crash never leaves a half-written file behind.
pub fn atomic_write(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "out".into());
    let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
    {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
    }
    std::fs::rename(&tmp, path).inspect_err(|_| {
        let _ = std::fs::remove_file(&tmp);
    })
}

pub mod gltf;

/// Loads a motion from a BVH or glTF file, chosen by extension; glTF is
/// resampled to `gltf_fps`. Errors name the file (and line for BVH).
pub fn load_motion(path: &Path, gltf_fps: f32) -> Result<crate::motion::Motion, String> {
    let ext = path.extension().map(|e| e.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
    match ext.as_str() {
        "glb" | "gltf" => gltf::load(path, gltf_fps).map_err(|e| e.to_string()),
        "bvh" => crate::motion::bvh::load(path).map_err(|e| e.to_string()),
        _ => Err(format!("{}:0: unsupported file type '.{ext}' (open .bvh, .glb or .gltf)", path.display())),
    }
}
