//! File formats above the motion core: glTF 2.0 export/import, and one
//! entry point that opens any supported motion file by its extension.
//! (BVH itself lives in `motion::bvh`, the core's own format; atomic writes
//! in [`crate::atomic_file`].)

use std::path::Path;

pub mod gltf;

/// Why a motion file could not be opened; every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum LoadMotionError {
    #[error(transparent)]
    Bvh(#[from] crate::motion::bvh::LoadError),
    #[error(transparent)]
    Gltf(#[from] gltf::GltfImportError),
    #[error("{path}:0: unsupported file type '.{ext}' (open .bvh, .glb or .gltf)")]
    Unsupported { path: String, ext: String },
    /// A reader (ours or a dependency's) panicked on this file.
    #[error("{path}:0: the file could not be read (the reader failed: {msg})")]
    ReaderFailed { path: String, msg: String },
}

/// Loads a motion from a BVH or glTF file, chosen by extension; glTF is
/// sampled at `gltf_fps`, or at the file's own key rate (see [`gltf::load_with_rate`]). Errors name the file (and line for BVH). A
/// panic inside a reader becomes [`LoadMotionError::ReaderFailed`], so a
/// malformed file never takes the caller down with it.
pub fn load_motion(path: &Path, gltf_fps: Option<f32>) -> Result<crate::motion::Motion, LoadMotionError> {
    crate::catch_quietly(|| load_unguarded(path, gltf_fps)).unwrap_or_else(|panic| {
        let msg = crate::panic_message(panic.as_ref());
        Err(LoadMotionError::ReaderFailed { path: path.display().to_string(), msg })
    })
}

fn load_unguarded(path: &Path, gltf_fps: Option<f32>) -> Result<crate::motion::Motion, LoadMotionError> {
    let ext = path.extension().map(|e| e.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
    match ext.as_str() {
        "glb" | "gltf" => Ok(gltf::load(path, gltf_fps)?),
        "bvh" => Ok(crate::motion::bvh::load(path)?),
        _ => Err(LoadMotionError::Unsupported { path: path.display().to_string(), ext }),
    }
}
