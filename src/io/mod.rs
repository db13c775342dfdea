//! File formats above the motion core: glTF 2.0 export/import, and one
//! entry point that opens (and one that saves) any supported motion file by
//! its extension.
//! (BVH itself lives in `motion::bvh`, the core's own format; atomic writes
//! in [`crate::atomic_file`].)

use std::path::Path;

use crate::motion::Motion;
use crate::motion::rotation::EulerOrder;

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

/// [`load_motion_with_rate`] without the report of the glTF key rate.
pub fn load_motion(path: &Path, gltf_fps: Option<f32>) -> Result<Motion, LoadMotionError> {
    load_motion_with_rate(path, gltf_fps).map(|(m, _)| m)
}

/// Loads a motion from a BVH or glTF file, chosen by extension; glTF is
/// sampled at `gltf_fps`, or at the file's own key rate, which is returned
/// (see [`gltf::load_with_rate`]; `None` for BVH). Errors name the file (and
/// line for BVH). A panic inside a reader becomes
/// [`LoadMotionError::ReaderFailed`], so a malformed file never takes the
/// caller down with it.
pub fn load_motion_with_rate(path: &Path, gltf_fps: Option<f32>) -> Result<(Motion, Option<gltf::KeyRate>), LoadMotionError> {
    crate::catch_quietly(|| load_unguarded(path, gltf_fps)).unwrap_or_else(|panic| {
        let msg = crate::panic_message(panic.as_ref());
        Err(LoadMotionError::ReaderFailed { path: path.display().to_string(), msg })
    })
}

/// Whether `path` names a glTF file (.glb or .gltf).
pub fn is_gltf(path: &Path) -> bool {
    matches!(extension(path).as_str(), "glb" | "gltf")
}

fn extension(path: &Path) -> String {
    path.extension().map(|e| e.to_string_lossy().to_ascii_lowercase()).unwrap_or_default()
}

fn load_unguarded(path: &Path, gltf_fps: Option<f32>) -> Result<(Motion, Option<gltf::KeyRate>), LoadMotionError> {
    match extension(path).as_str() {
        "glb" | "gltf" => gltf::load_with_rate(path, gltf_fps).map(|(m, r)| (m, Some(r))).map_err(Into::into),
        "bvh" => Ok((crate::motion::bvh::load(path)?, None)),
        ext => Err(LoadMotionError::Unsupported { path: path.display().to_string(), ext: ext.to_string() }),
    }
}

/// A file format a motion can be exported to (the studio's Export menu).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ExportFormat {
    /// Binary glTF 2.0 (onto the character a clip came from, where it has one).
    Glb,
    Bvh,
}

impl ExportFormat {
    /// The file extension, without the dot.
    pub fn extension(self) -> &'static str {
        match self {
            ExportFormat::Glb => "glb",
            ExportFormat::Bvh => "bvh",
        }
    }

    /// The menu's and the dialog's words for it.
    pub fn label(self) -> &'static str {
        match self {
            ExportFormat::Glb => "Export glTF (.glb)",
            ExportFormat::Bvh => "Export BVH",
        }
    }
}

/// Why a motion could not be saved; every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum SaveMotionError {
    #[error("{path}:0: cannot write: {source}")]
    Bvh { path: String, source: std::io::Error },
    /// A glTF write failure (names the file itself).
    #[error(transparent)]
    GltfWrite(gltf::GltfError),
    #[error("{path}:0: cannot export: {source}")]
    Gltf { path: String, source: gltf::GltfError },
    #[error("{path}:0: unsupported output format '.{ext}' (use .bvh or .glb)")]
    Unsupported { path: String, ext: String },
    /// Writing the character's copy failed (names the file itself).
    #[error(transparent)]
    Onto(gltf::OntoError),
}

/// How [`save_motion_on`] wrote a .glb.
#[derive(Debug, Clone, PartialEq)]
pub enum Saved {
    /// BVH, or a .glb with no character file to go onto.
    Plain,
    /// Into the character file's copy: its meshes, skin and armature kept.
    OnCharacter,
    /// A plain .glb (skeleton and box figure), because the character file
    /// could not take the clip: why.
    PlainBecause(String),
}

/// [`save_motion`], where a .glb goes onto `character` (the skinned glTF
/// the clip came from) when the clip is on that file's skeleton: the user's
/// character with the new animation ([`gltf::save_onto`]). A clip on another
/// skeleton, or a character file that cannot be read any more, gives the
/// plain export and says why.
pub fn save_motion_on(m: &Motion, path: &Path, order: Option<EulerOrder>, character: Option<&Path>) -> Result<Saved, SaveMotionError> {
    let gltf_source = character.filter(|c| is_gltf(c));
    match (extension(path).as_str(), gltf_source) {
        ("glb", Some(c)) => match gltf::save_onto(c, m, path) {
            Ok(()) => Ok(Saved::OnCharacter),
            Err(e @ gltf::OntoError::Io(..)) => Err(SaveMotionError::Onto(e)),
            Err(why) => save_motion(m, path, order).map(|()| Saved::PlainBecause(why.to_string())),
        },
        _ => save_motion(m, path, order).map(|()| Saved::Plain),
    }
}

/// The one save of a motion, by the extension of `path`: BVH (optionally
/// with every joint in one Euler `order`) or glTF binary; atomic.
pub fn save_motion(m: &Motion, path: &Path, order: Option<EulerOrder>) -> Result<(), SaveMotionError> {
    let name = || path.display().to_string();
    match extension(path).as_str() {
        "bvh" => crate::motion::bvh::save(m, path, order).map_err(|source| SaveMotionError::Bvh { path: name(), source }),
        "glb" => gltf::save_glb(m, crate::motion::units::units_to_cm(m), path).map_err(|e| match e {
            gltf::GltfError::Io(..) => SaveMotionError::GltfWrite(e),
            source => SaveMotionError::Gltf { path: name(), source },
        }),
        ext => Err(SaveMotionError::Unsupported { path: name(), ext: ext.to_string() }),
    }
}
