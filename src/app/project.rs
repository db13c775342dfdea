//! The project file (`*.nemf.json`): the document as JSON, each clip's
//! original as embedded BVH with its posed frames beside it, every field
//! checked on the way in so a bad file never reaches the editor.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use super::document::{Document, LatentSettings, ModelResult, PROJECT_VERSION, Settings, Shelved, frame_equal};
use super::holds::Holds;
use crate::edit::inbetween::Key;
use crate::motion::bvh;
use crate::worker::JobKind;

/// A posed frame of a clip, stored beside its original in the project.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct FramePose {
    frame: usize,
    rotations: Vec<glam::Quat>,
    translations: Vec<glam::Vec3>,
}

#[derive(Debug, thiserror::Error)]
pub enum ProjectError {
    #[error("{0}:0: {1}")]
    Io(String, std::io::Error),
    #[error("{0}:{1}: {2}")]
    Json(String, usize, String),
    #[error("{0}:0: clip '{1}': {2}")]
    Clip(String, String, String),
    #[error("{0}:0: {1}")]
    Invalid(String, String),
    /// A reader (ours or a dependency's) panicked on this file.
    #[error("{0}:0: the project could not be read (the reader failed: {1})")]
    ReaderFailed(String, String),
}

#[derive(Serialize, Deserialize)]
struct ClipFile {
    name: String,
    source: Option<PathBuf>,
    /// The clip as BVH text, so a project opens even when the source moved.
    bvh: String,
    /// The user's joint map for a clip on another rig.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    map: Option<crate::rig::MapFile>,
    /// A clip that is not the active one: its keys, path and result (the
    /// active clip's are the project's own `keys`, `path`, `result`, as in
    /// files from before clips kept theirs).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    keys: Vec<Key>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    path: Vec<[f32; 2]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    result: Option<ResultFile>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    settings: Option<Settings>,
    #[serde(default, skip_serializing_if = "Holds::is_empty")]
    holds: Holds,
    /// The posed frames over `bvh` (the original); files from before the
    /// pose layer have none (their poses are in `bvh`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    poses: Vec<FramePose>,
}

#[derive(Serialize, Deserialize)]
struct ResultFile {
    kind: JobKind,
    bvh: String,
}

#[derive(Serialize, Deserialize)]
struct ProjectFile {
    version: u32,
    clips: Vec<ClipFile>,
    active: usize,
    keys: Vec<Key>,
    path: Vec<[f32; 2]>,
    latent: LatentSettings,
    settings: Settings,
    #[serde(default)]
    result: Option<ResultFile>,
    #[serde(default)]
    model: String,
    /// The active clip's contacts and pins.
    #[serde(default, skip_serializing_if = "Holds::is_empty")]
    holds: Holds,
}

fn result_file(r: &ModelResult) -> ResultFile {
    ResultFile { kind: r.kind, bvh: bvh::write(&r.motion, None) }
}

fn read_result(r: ResultFile, name: &str, what: &str) -> Result<ModelResult, ProjectError> {
    let m = bvh::parse_bytes(r.bvh.as_bytes()).map_err(|e| ProjectError::Clip(name.into(), what.into(), e.to_string()))?;
    Ok(ModelResult { kind: r.kind, motion: Arc::new(m), alternatives: Vec::new() })
}

/// Settings the editor can run with; `what` names them in the error.
fn check_settings(s: &Settings, name: &str, what: &str) -> Result<(), ProjectError> {
    if !(s.rate.is_finite() && s.rate > 0.0 && s.rate <= 1000.0) {
        return Err(ProjectError::Invalid(name.into(), format!("{what}: rate {} is not a frame rate", s.rate)));
    }
    if !(s.key_tolerance_cm.is_finite() && s.key_tolerance_cm > 0.0) {
        return Err(ProjectError::Invalid(name.into(), format!("{what}: key_tolerance_cm {} is not a positive distance", s.key_tolerance_cm)));
    }
    if let Some([a, b]) = s.play_range
        && a >= b
    {
        return Err(ProjectError::Invalid(name.into(), format!("{what}: play_range [{a}, {b}] does not run forward")));
    }
    Ok(())
}

/// Keys sorted, one per frame, every one inside a clip of `frames` frames.
fn check_keys(keys: &mut Vec<Key>, frames: usize, name: &str, clip: &str) -> Result<(), ProjectError> {
    if let Some(k) = keys.iter().find(|k| k.frame >= frames.max(1)) {
        return Err(ProjectError::Invalid(name.into(), format!("key at frame {} is outside {clip} ({frames} frames)", k.frame)));
    }
    keys.sort_by_key(|k| k.frame);
    keys.dedup_by_key(|k| k.frame);
    Ok(())
}

pub fn to_json(doc: &Document) -> String {
    let file = ProjectFile {
        version: PROJECT_VERSION,
        clips: doc
            .clips
            .iter()
            .map(|c| ClipFile {
                name: c.name.clone(),
                source: c.source.clone(),
                bvh: bvh::write(&c.original, None),
                poses: (0..c.motion.frames())
                    .filter(|&f| !frame_equal(&c.motion, &c.original, f))
                    .map(|f| FramePose { frame: f, rotations: c.motion.frame_rotations(f).to_vec(), translations: c.motion.frame_translations(f).to_vec() })
                    .collect(),
                map: c.map.clone(),
                keys: c.shelved.keys.clone(),
                path: c.shelved.path.clone(),
                result: c.shelved.result.as_ref().map(result_file),
                settings: c.shelved.settings.clone(),
                holds: c.shelved.holds.clone(),
            })
            .collect(),
        active: doc.active,
        keys: doc.keys.clone(),
        path: doc.path.clone(),
        latent: doc.latent.clone(),
        settings: doc.settings.clone(),
        result: doc.result.as_ref().map(result_file),
        model: doc.model.clone(),
        holds: doc.holds.clone(),
    };
    serde_json::to_string(&file).expect("project serialises")
}

/// Parses a project; `name` is used in error messages. Every field is
/// checked so that a bad file never reaches the editor.
pub fn from_json(text: &str, name: &str) -> Result<Document, ProjectError> {
    let file: ProjectFile = serde_json::from_str(text).map_err(|e| ProjectError::Json(name.into(), e.line(), e.to_string()))?;
    if file.version != PROJECT_VERSION {
        return Err(ProjectError::Invalid(name.into(), format!("project version {} (this build reads {PROJECT_VERSION})", file.version)));
    }
    let mut doc = Document {
        active: file.active,
        keys: file.keys,
        path: file.path,
        latent: file.latent,
        settings: file.settings,
        model: file.model,
        holds: file.holds,
        ..Document::default()
    };
    for c in file.clips {
        let m = bvh::parse_bytes(c.bvh.as_bytes()).map_err(|e| ProjectError::Clip(name.into(), c.name.escape_debug().to_string(), e.to_string()))?;
        if let Some(map) = &c.map {
            crate::rig::JointMap::resolve(&m.skeleton, Some(map))
                .map_err(|e| ProjectError::Clip(name.into(), c.name.escape_debug().to_string(), e.to_string()))?;
        }
        let clip = format!("clip '{}'", c.name.escape_debug());
        let mut keys = c.keys;
        check_keys(&mut keys, m.frames(), name, &clip)?;
        if c.path.iter().flatten().any(|v| !v.is_finite()) {
            return Err(ProjectError::Invalid(name.into(), format!("the path of {clip} has a non-finite point")));
        }
        if let Some(e) = c.holds.check(&m) {
            return Err(ProjectError::Invalid(name.into(), format!("{clip}: {e}")));
        }
        let result = c.result.map(|r| read_result(r, name, &format!("result of {clip}"))).transpose()?;
        let original = Arc::new(m.clone());
        let mut m = m;
        for p in &c.poses {
            let bad = |what: String| ProjectError::Invalid(name.into(), format!("posed frame {} of {clip}: {what}", p.frame));
            if p.frame >= m.frames() {
                return Err(bad(format!("outside the clip ({} frames)", m.frames())));
            }
            if p.rotations.len() != m.joints() || p.translations.len() != m.joints() {
                return Err(bad(format!("{} rotations and {} translations for {} joints", p.rotations.len(), p.translations.len(), m.joints())));
            }
            if !(p.rotations.iter().all(|q| q.is_finite()) && p.translations.iter().all(|t| t.is_finite())) {
                return Err(bad("not finite".into()));
            }
            m.set_frame(p.frame, &p.rotations, &p.translations);
        }
        let i = doc.add_clip(c.name, c.source, m);
        doc.clips[i].original = original;
        doc.clips[i].map = c.map;
        if let Some(st) = &c.settings {
            check_settings(st, name, &format!("the settings of {clip}"))?;
        }
        doc.clips[i].shelved = Shelved { keys, path: c.path, takes: result.iter().cloned().collect(), result, settings: c.settings, holds: c.holds };
    }
    if let Some(r) = file.result {
        // The saved result is the clip's one take (earlier takes are not saved).
        doc.add_take(read_result(r, name, "result")?);
    }
    if !doc.clips.is_empty() && doc.active >= doc.clips.len() {
        return Err(ProjectError::Invalid(name.into(), format!("active clip {} of {}", doc.active, doc.clips.len())));
    }
    let frames = doc.active_clip().map_or(0, |c| c.motion.frames());
    check_keys(&mut doc.keys, frames, name, "the active clip")?;
    if let Some(e) = doc.active_clip().and_then(|c| doc.holds.check(&c.motion)) {
        return Err(ProjectError::Invalid(name.into(), format!("the active clip: {e}")));
    }
    // The active clip's own are the project's.
    if let Some(c) = doc.clips.get_mut(doc.active) {
        c.shelved = Shelved::default();
    }
    if doc.path.iter().flatten().any(|v| !v.is_finite()) {
        return Err(ProjectError::Invalid(name.into(), "the path has a non-finite point".into()));
    }
    check_settings(&doc.settings, name, "settings")?;
    Ok(doc)
}

pub fn save(doc: &Document, path: &Path) -> Result<(), ProjectError> {
    crate::atomic_file::write(path, to_json(doc).as_bytes()).map_err(|e| ProjectError::Io(path.display().to_string(), e))
}

/// Reads a project file; a panic while parsing it becomes
/// [`ProjectError::ReaderFailed`], as [`crate::io::load_motion`] does for clips.
pub fn load(path: &Path) -> Result<Document, ProjectError> {
    let name = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| ProjectError::Io(name.clone(), e))?;
    crate::catch_quietly(|| from_json(&text, &name)).unwrap_or_else(|panic| Err(ProjectError::ReaderFailed(name.clone(), crate::panic_message(panic.as_ref()))))
}
