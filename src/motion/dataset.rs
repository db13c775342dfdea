//! Dataset builder: a folder of BVH files → fixed-length training windows.
//!
//! * Clips are parsed on every core; the parsed clips are cached in one
//!   binary file keyed by the folder's file names, sizes and times, so the
//!   second load skips text parsing entirely.
//! * Windows are `len` frames (128 at 30 fps) taken every `stride` frames.
//!   A clip shorter than a window (half of the Bandai clips) becomes one
//!   window padded by holding its last pose; `valid` records how many frames
//!   are real and the losses ignore the rest. Clips shorter than `min_len`
//!   are skipped.
//! * The train/validation split hashes each clip's file name, so it is the
//!   same on every machine and does not move when files are added.

use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use glam::{Quat, Vec3};

use super::bvh;
use super::features::{Decomposed, FeatureConfig, JOINT_FEATURES};
use super::skeleton::{Motion, Skeleton};

const CACHE_MAGIC: &[u8; 8] = b"NEMFCAC1";
pub const CACHE_NAME: &str = ".nemf-cache.bin";

#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    #[error("{0}:0: cannot read folder: {1}")]
    Dir(String, std::io::Error),
    #[error("{0}:0: no .bvh files found")]
    Empty(String),
    #[error("{0}:0: clips use different skeletons ('{1}' differs from '{2}')")]
    Skeleton(String, String, String),
}

/// Loaded clips, named by their path relative to the folder.
pub struct ClipSet {
    pub names: Vec<String>,
    pub motions: Vec<Motion>,
    /// Files that failed to parse, with the reason (`file:line: reason`).
    pub failed: Vec<String>,
    pub from_cache: bool,
}

/// Every `.bvh` under `dir`, sorted, recursively.
pub fn list_bvh(dir: &Path) -> Result<Vec<PathBuf>, DatasetError> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let rd = std::fs::read_dir(&d).map_err(|e| DatasetError::Dir(d.display().to_string(), e))?;
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x.eq_ignore_ascii_case("bvh")) {
                out.push(p);
            }
        }
    }
    out.sort();
    Ok(out)
}

/// FNV-1a, stable across platforms and Rust versions (unlike `DefaultHasher`).
pub fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf29ce484222325;
    for b in bytes {
        h ^= *b as u64;
        h = h.wrapping_mul(0x100000001b3);
    }
    h
}

/// One clip in ten goes to validation, chosen by the hash of its file name.
pub fn is_validation(name: &str) -> bool {
    let file = name.rsplit(['/', '\\']).next().unwrap_or(name);
    fnv1a(file.as_bytes()).is_multiple_of(10)
}

fn cache_key(dir: &Path, files: &[PathBuf]) -> u64 {
    let mut s = String::new();
    for f in files {
        let meta = std::fs::metadata(f).ok();
        let len = meta.as_ref().map_or(0, |m| m.len());
        let mt = meta.and_then(|m| m.modified().ok()).and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok()).map_or(0, |d| d.as_nanos());
        s.push_str(&format!("{}|{len}|{mt}\n", rel(dir, f)));
    }
    fnv1a(s.as_bytes())
}

fn rel(dir: &Path, f: &Path) -> String {
    f.strip_prefix(dir).unwrap_or(f).to_string_lossy().replace('\\', "/")
}

/// Loads every clip under `dir`, through the cache when it is current.
pub fn load_dir(dir: &Path, progress: bool) -> Result<ClipSet, DatasetError> {
    let files = list_bvh(dir)?;
    if files.is_empty() {
        return Err(DatasetError::Empty(dir.display().to_string()));
    }
    let key = cache_key(dir, &files);
    let cache = dir.join(CACHE_NAME);
    if let Some(set) = read_cache(&cache, key) {
        return Ok(set);
    }
    let set = parse_all(dir, &files, progress);
    if let Err(e) = write_cache(&cache, key, &set) {
        eprintln!("warning: {}: cannot write cache: {e}", cache.display());
    }
    Ok(set)
}

fn parse_all(dir: &Path, files: &[PathBuf], progress: bool) -> ClipSet {
    let bar = if progress { indicatif::ProgressBar::new(files.len() as u64) } else { indicatif::ProgressBar::hidden() };
    bar.set_style(
        indicatif::ProgressStyle::with_template("parsing BVH {bar:40} {pos}/{len} [{elapsed}<{eta}]")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<(usize, Result<Motion, String>)>> = Mutex::new(Vec::with_capacity(files.len()));
    let threads = std::thread::available_parallelism().map_or(2, |n| n.get());
    std::thread::scope(|s| {
        for _ in 0..threads {
            s.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    if i >= files.len() {
                        break;
                    }
                    let r = bvh::load(&files[i]).map_err(|e| e.to_string());
                    results.lock().unwrap_or_else(|p| p.into_inner()).push((i, r));
                    bar.inc(1);
                }
            });
        }
    });
    bar.finish_and_clear();
    let mut results = results.into_inner().unwrap_or_else(|p| p.into_inner());
    results.sort_by_key(|(i, _)| *i);
    let mut set = ClipSet { names: vec![], motions: vec![], failed: vec![], from_cache: false };
    for (i, r) in results {
        match r {
            Ok(m) => {
                set.names.push(rel(dir, &files[i]));
                set.motions.push(m);
            }
            Err(e) => set.failed.push(e),
        }
    }
    set
}

fn write_cache(path: &Path, key: u64, set: &ClipSet) -> std::io::Result<()> {
    let mut buf: Vec<u8> = Vec::new();
    buf.extend_from_slice(CACHE_MAGIC);
    buf.extend_from_slice(&key.to_le_bytes());
    buf.extend_from_slice(&(set.motions.len() as u64).to_le_bytes());
    buf.extend_from_slice(&(set.failed.len() as u64).to_le_bytes());
    let put_str = |buf: &mut Vec<u8>, s: &str| {
        buf.extend_from_slice(&(s.len() as u64).to_le_bytes());
        buf.extend_from_slice(s.as_bytes());
    };
    for f in &set.failed {
        put_str(&mut buf, f);
    }
    for (name, m) in set.names.iter().zip(&set.motions) {
        put_str(&mut buf, name);
        let skel = serde_json::to_string(&m.skeleton).map_err(std::io::Error::other)?;
        put_str(&mut buf, &skel);
        buf.extend_from_slice(&m.fps.to_le_bytes());
        buf.extend_from_slice(&(m.rotations.len() as u64).to_le_bytes());
        for q in &m.rotations {
            for v in q.to_array() {
                buf.extend_from_slice(&v.to_le_bytes());
            }
        }
        for t in &m.translations {
            for v in t.to_array() {
                buf.extend_from_slice(&v.to_le_bytes());
            }
        }
    }
    crate::atomic_file::write(path, &buf)
}

struct Reader {
    buf: Vec<u8>,
    pos: usize,
}

impl Reader {
    fn take(&mut self, n: usize) -> Option<&[u8]> {
        let end = self.pos.checked_add(n)?;
        let s = self.buf.get(self.pos..end)?;
        self.pos = end;
        Some(s)
    }
    fn u64(&mut self) -> Option<u64> {
        Some(u64::from_le_bytes(self.take(8)?.try_into().ok()?))
    }
    fn f32s(&mut self, n: usize) -> Option<Vec<f32>> {
        let b = self.take(n.checked_mul(4)?)?;
        Some(b.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect())
    }
    fn string(&mut self) -> Option<String> {
        let n = self.u64()? as usize;
        String::from_utf8(self.take(n)?.to_vec()).ok()
    }
}

/// `None` on any mismatch or corruption: the caller then re-parses.
fn read_cache(path: &Path, key: u64) -> Option<ClipSet> {
    let mut f = std::fs::File::open(path).ok()?;
    let mut buf = Vec::new();
    f.read_to_end(&mut buf).ok()?;
    let mut r = Reader { buf, pos: 0 };
    if r.take(8)? != CACHE_MAGIC || r.u64()? != key {
        return None;
    }
    let n = r.u64()? as usize;
    let nf = r.u64()? as usize;
    let mut set = ClipSet { names: vec![], motions: vec![], failed: vec![], from_cache: true };
    for _ in 0..nf.min(1 << 20) {
        set.failed.push(r.string()?);
    }
    for _ in 0..n.min(1 << 24) {
        let name = r.string()?;
        let skeleton: Skeleton = serde_json::from_str(&r.string()?).ok()?;
        let fps = f32::from_le_bytes(r.take(4)?.try_into().ok()?);
        let count = r.u64()? as usize;
        let q = r.f32s(count.checked_mul(4)?)?;
        let t = r.f32s(count.checked_mul(3)?)?;
        if skeleton.is_empty() || !count.is_multiple_of(skeleton.len()) {
            return None;
        }
        let rotations = q.chunks_exact(4).map(|c| Quat::from_xyzw(c[0], c[1], c[2], c[3])).collect();
        let translations = t.chunks_exact(3).map(|c| Vec3::new(c[0], c[1], c[2])).collect();
        set.names.push(name);
        set.motions.push(Motion { skeleton, fps, rotations, translations });
    }
    Some(set)
}

#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct WindowConfig {
    pub len: usize,
    pub stride: usize,
    pub min_len: usize,
    pub fps: f32,
}

impl Default for WindowConfig {
    fn default() -> Self {
        WindowConfig { len: 128, stride: 64, min_len: 16, fps: 30.0 }
    }
}

/// Training windows as flat arrays, `N × len × ...`, unnormalised.
#[derive(Default)]
pub struct Windows {
    pub len: usize,
    pub joints: usize,
    /// Local motion X: N × len × J × 15.
    pub x: Vec<f32>,
    /// Root orientation 6D: N × len × 6.
    pub root_orient: Vec<f32>,
    /// Root velocity (heading frame) and height: N × len × 4.
    pub global: Vec<f32>,
    /// Real (unpadded) frames in each window.
    pub valid: Vec<usize>,
    /// Index of the clip each window came from.
    pub clip: Vec<usize>,
}

impl Windows {
    pub fn count(&self) -> usize {
        self.valid.len()
    }
    pub fn x_dim(&self) -> usize {
        self.joints * JOINT_FEATURES
    }
}

/// Start frames of the windows of a clip with `frames` frames.
pub fn window_starts(frames: usize, cfg: &WindowConfig) -> Vec<usize> {
    if frames < cfg.min_len {
        return vec![];
    }
    if frames <= cfg.len {
        return vec![0];
    }
    let mut s: Vec<usize> = (0..=frames - cfg.len).step_by(cfg.stride.max(1)).collect();
    // Keep the clip's tail too.
    if *s.last().unwrap_or(&0) + cfg.len < frames {
        s.push(frames - cfg.len);
    }
    s
}

/// Builds windows from the clips selected by `pick`, resampled to `cfg.fps`.
pub fn build_windows(motions: &[Motion], pick: &[usize], fcfg: &FeatureConfig, cfg: &WindowConfig) -> Windows {
    let mut w = Windows { len: cfg.len, ..Default::default() };
    for &ci in pick {
        let m = &motions[ci];
        let m = if (m.fps - cfg.fps).abs() > 1e-3 { m.resample(cfg.fps) } else { m.clone() };
        w.joints = m.joints();
        for s in window_starts(m.frames(), cfg) {
            let e = (s + cfg.len).min(m.frames());
            let (d, valid) = window(&m, s, e, cfg.len, fcfg);
            w.x.extend(d.local_features(&m.skeleton, fcfg));
            w.root_orient.extend(d.root_orient_6d());
            w.global.extend(d.global_features(fcfg.up));
            w.valid.push(valid);
            w.clip.push(ci);
        }
    }
    w
}

/// One canonicalised window `[s, e)`, padded to `len` by holding the last pose.
pub fn window(m: &Motion, s: usize, e: usize, len: usize, fcfg: &FeatureConfig) -> (Decomposed, usize) {
    let mut d = Decomposed::from_motion(&m.slice(s, e), fcfg);
    d.canonicalize(fcfg.up);
    let valid = d.frames;
    let nj = d.joints;
    while d.frames < len {
        let f = d.frames - 1;
        let last: Vec<Quat> = d.local[f * nj..(f + 1) * nj].to_vec();
        d.local.extend(last);
        d.root_orient.push(d.root_orient[f]);
        d.root_pos.push(d.root_pos[f]);
        d.heading.push(d.heading[f]);
        d.frames += 1;
    }
    (d, valid)
}

/// Checks that every clip shares the first clip's topology.
pub fn check_skeletons(set: &ClipSet) -> Result<(), DatasetError> {
    let Some(first) = set.motions.first() else {
        return Ok(());
    };
    for (n, m) in set.names.iter().zip(&set.motions) {
        if !m.skeleton.same_topology(&first.skeleton) {
            return Err(DatasetError::Skeleton(n.clone(), n.clone(), set.names[0].clone()));
        }
    }
    Ok(())
}

/// Writes a small clip set to a folder (used by tests and tools).
pub fn write_dir(dir: &Path, clips: &[(&str, &Motion)]) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    for (name, m) in clips {
        let mut f = std::fs::File::create(dir.join(name))?;
        f.write_all(bvh::write(m, None).as_bytes())?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn windows_cover_the_clip() {
        let cfg = WindowConfig::default();
        assert_eq!(window_starts(10, &cfg), Vec::<usize>::new());
        assert_eq!(window_starts(60, &cfg), vec![0]);
        assert_eq!(window_starts(128, &cfg), vec![0]);
        assert_eq!(window_starts(200, &cfg), vec![0, 64, 72]);
        assert_eq!(window_starts(256, &cfg), vec![0, 64, 128]);
    }

    #[test]
    fn split_is_deterministic_and_about_a_tenth() {
        let names: Vec<String> = (0..2000).map(|i| format!("clip_{i}.bvh")).collect();
        let v = names.iter().filter(|n| is_validation(n)).count();
        assert!((150..250).contains(&v), "{v}");
        assert_eq!(is_validation("a/b/clip_7.bvh"), is_validation("clip_7.bvh"));
    }
}
