//! File formats above the motion core: glTF 2.0 export/import, FBX import
//! (through ufbx), and one entry point that opens (and one that saves) any
//! supported motion file by its extension, with the animation to read from
//! files that hold several.
//! (BVH itself lives in `motion::bvh`, the core's own format; atomic writes
//! in [`crate::atomic_file`].)

use std::path::Path;

use crate::motion::Motion;
use crate::motion::rotation::EulerOrder;

pub mod fbx;
pub mod gltf;

/// One animation of a file (an FBX take or a glTF animation).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct AnimationInfo {
    pub name: String,
    pub frames: usize,
    pub fps: f32,
}

/// Which animation of a file to read: `--animation NAME|INDEX`.
#[derive(Clone, Debug, Default, PartialEq)]
pub enum AnimationPick {
    /// The file's first (the default).
    #[default]
    First,
    /// By position, from 0.
    Index(usize),
    /// By name: exactly, else ignoring case.
    Name(String),
}

impl AnimationPick {
    /// A number is an index, anything else a name.
    pub fn parse(s: &str) -> AnimationPick {
        match s.trim().parse::<usize>() {
            Ok(i) => AnimationPick::Index(i),
            Err(_) => AnimationPick::Name(s.to_string()),
        }
    }

    /// The index among `names` this pick names, if any.
    pub fn find(&self, names: &[String]) -> Option<usize> {
        match self {
            AnimationPick::First => (!names.is_empty()).then_some(0),
            AnimationPick::Index(i) => (*i < names.len()).then_some(*i),
            AnimationPick::Name(n) => names.iter().position(|x| x == n).or_else(|| names.iter().position(|x| x.eq_ignore_ascii_case(n))),
        }
    }
}

impl std::fmt::Display for AnimationPick {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            AnimationPick::First => f.write_str("first"),
            AnimationPick::Index(i) => write!(f, "{i}"),
            AnimationPick::Name(n) => write!(f, "'{n}'"),
        }
    }
}

/// Why a motion file could not be opened; every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum LoadMotionError {
    #[error(transparent)]
    Bvh(#[from] crate::motion::bvh::LoadError),
    #[error(transparent)]
    Gltf(#[from] gltf::GltfImportError),
    #[error(transparent)]
    Fbx(#[from] fbx::FbxError),
    #[error("{path}:0: unsupported file type '.{ext}' (open .bvh, .glb, .gltf or .fbx)")]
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
    load_animation(path, gltf_fps, &AnimationPick::First)
}

/// [`load_motion_with_rate`] of the animation `pick` names, in files that
/// hold several (glTF, FBX; a BVH file is one clip and ignores it). FBX is
/// sampled at `fps`, or at the file's own rate.
pub fn load_animation(path: &Path, fps: Option<f32>, pick: &AnimationPick) -> Result<(Motion, Option<gltf::KeyRate>), LoadMotionError> {
    guarded(path, || load_unguarded(path, fps, pick))
}

/// The animations a file holds (a BVH file: its one clip, named by the file).
pub fn animations(path: &Path) -> Result<Vec<AnimationInfo>, LoadMotionError> {
    guarded(path, || match extension(path).as_str() {
        "glb" | "gltf" => Ok(gltf::animations(path)?),
        "fbx" => Ok(fbx::animations(path)?),
        "bvh" => {
            let m = crate::motion::bvh::load(path)?;
            let name = path.file_stem().map_or_else(String::new, |s| s.to_string_lossy().into_owned());
            Ok(vec![AnimationInfo { name, frames: m.frames(), fps: m.fps }])
        }
        ext => Err(LoadMotionError::Unsupported { path: path.display().to_string(), ext: ext.to_string() }),
    })
}

/// Every animation of a file as a named clip, for opening each as a clip
/// (BVH: its one clip, named by the file). glTF and FBX are sampled at
/// `fps`, or at the file's own rate.
pub fn load_all(path: &Path, fps: Option<f32>) -> Result<Vec<(String, Motion)>, LoadMotionError> {
    let stem = path.file_stem().map_or_else(String::new, |s| s.to_string_lossy().into_owned());
    guarded(path, || match extension(path).as_str() {
        "fbx" => Ok(fbx::load_all(path, fps)?),
        "glb" | "gltf" => {
            let names: Vec<String> = gltf::animations(path)?.into_iter().map(|a| a.name).collect();
            if names.len() <= 1 {
                return Ok(vec![(stem.clone(), gltf::load_animation(path, fps, &AnimationPick::First)?.0)]);
            }
            names.into_iter().enumerate().map(|(i, n)| Ok((n, gltf::load_animation(path, fps, &AnimationPick::Index(i))?.0))).collect()
        }
        _ => Ok(vec![(stem.clone(), load_unguarded(path, fps, &AnimationPick::First)?.0)]),
    })
}

/// A file's animations as named clips, and the character's mesh if it has one.
pub type Character = (Vec<(String, Motion)>, Option<crate::motion::mesh::SkinnedMesh>);

/// [`load_all`] with the character's mesh ([`load_mesh`]), from one read
/// of the file.
pub fn load_all_with_mesh(path: &Path, fps: Option<f32>) -> Result<Character, LoadMotionError> {
    match extension(path).as_str() {
        "fbx" => guarded(path, || Ok(fbx::load_all_with_mesh(path, fps)?)),
        "glb" | "gltf" => {
            let clips = load_all(path, fps)?;
            // A mesh that cannot be read leaves the clips (and a generated body).
            Ok((clips, load_mesh(path).ok().flatten()))
        }
        _ => Ok((load_all(path, fps)?, None)),
    }
}

/// The animation `pick` names and the file's skinned mesh (if it has one),
/// an FBX file parsed once for both; errors as [`load_animation`]'s.
pub fn load_animation_with_mesh(
    path: &Path,
    fps: Option<f32>,
    pick: &AnimationPick,
) -> Result<(Motion, Option<crate::motion::mesh::SkinnedMesh>), LoadMotionError> {
    match extension(path).as_str() {
        "fbx" => guarded(path, || Ok(fbx::load_with_mesh(path, fps, pick)?)),
        _ => {
            let (m, _) = load_animation(path, fps, pick)?;
            Ok((m, load_mesh(path)?))
        }
    }
}

/// The character's skinned mesh in a file, bound to the skeleton the file's
/// clips are on (FBX and glTF; None for files without one, and for BVH,
/// whose bodies are generated from the bones).
pub fn load_mesh(path: &Path) -> Result<Option<crate::motion::mesh::SkinnedMesh>, LoadMotionError> {
    guarded(path, || match extension(path).as_str() {
        "fbx" => Ok(fbx::load_mesh(path)?),
        "glb" | "gltf" => Ok(gltf::load_mesh(path)?),
        _ => Ok(None),
    })
}

/// Runs a reader; its panic (ours or a dependency's) is an error naming the file.
fn guarded<T>(path: &Path, read: impl FnOnce() -> Result<T, LoadMotionError>) -> Result<T, LoadMotionError> {
    crate::catch_quietly(std::panic::AssertUnwindSafe(read)).unwrap_or_else(|panic| {
        let msg = crate::panic_message(panic.as_ref());
        Err(LoadMotionError::ReaderFailed { path: path.display().to_string(), msg })
    })
}

/// Whether `path` names a file this module opens (.bvh, .glb, .gltf, .fbx).
pub fn is_motion_file(path: &Path) -> bool {
    matches!(extension(path).as_str(), "bvh" | "glb" | "gltf" | "fbx")
}

/// Whether `path` names a glTF file (.glb or .gltf).
pub fn is_gltf(path: &Path) -> bool {
    matches!(extension(path).as_str(), "glb" | "gltf")
}

fn extension(path: &Path) -> String {
    path.extension().map(|e| e.to_string_lossy().to_ascii_lowercase()).unwrap_or_default()
}

fn load_unguarded(path: &Path, fps: Option<f32>, pick: &AnimationPick) -> Result<(Motion, Option<gltf::KeyRate>), LoadMotionError> {
    match extension(path).as_str() {
        "glb" | "gltf" => gltf::load_animation(path, fps, pick).map(|(m, r)| (m, Some(r))).map_err(Into::into),
        "fbx" => Ok((fbx::load(path, fps, pick)?, None)),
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
    let source = character.map(|c| (c, extension(c)));
    match (extension(path).as_str(), source) {
        ("glb", Some((c, ext))) if ext == "glb" || ext == "gltf" => match gltf::save_onto(c, m, path) {
            Ok(()) => Ok(Saved::OnCharacter),
            Err(e @ gltf::OntoError::Io(..)) => Err(SaveMotionError::Onto(e)),
            Err(why) => save_motion(m, path, order).map(|()| Saved::PlainBecause(why.to_string())),
        },
        ("glb", Some((c, ext))) if ext == "fbx" => match fbx_body(c, m) {
            Ok(body) => gltf::save_glb_with(m, crate::motion::units::units_to_cm(m), Some(&body), path).map(|()| Saved::OnCharacter).map_err(|e| match e {
                gltf::GltfError::Io(..) => SaveMotionError::GltfWrite(e),
                source => SaveMotionError::Gltf { path: path.display().to_string(), source },
            }),
            Err(why) => save_motion(m, path, order).map(|()| Saved::PlainBecause(why)),
        },
        _ => save_motion(m, path, order).map(|()| Saved::Plain),
    }
}

/// The meshes of the FBX character `c` for a clip on its skeleton (the same
/// joints and hierarchy its import makes), or why not.
fn fbx_body(c: &Path, m: &Motion) -> Result<crate::motion::mesh::SkinnedMesh, String> {
    let (own, mesh) = guarded(c, || {
        let (clips, mesh) = fbx::load_all_with_mesh(c, None)?;
        Ok((clips.into_iter().next().map(|(_, m)| m.skeleton), mesh))
    })
    .map_err(|e| e.to_string())?;
    let name = c.display();
    let (Some(own), Some(mesh)) = (own, mesh) else { return Err(format!("{name}:0: the character has no mesh that follows its skeleton")) };
    let same = own.len() == m.skeleton.len() && own.joints.iter().zip(&m.skeleton.joints).all(|(a, b)| a.name == b.name && a.parent == b.parent);
    if !same {
        return Err(format!("{name}:0: the clip is not on this character's skeleton ({} joints, the file has {})", m.skeleton.len(), own.len()));
    }
    Ok(mesh)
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
