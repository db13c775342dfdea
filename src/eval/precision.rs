//! `nemf eval precision`: how far the default decode (bf16 products, or
//! 16-bit integer ones on the AVX2 path) lands from the f32 one on real
//! windows — the measurement behind decoding every frame, the root
//! predictor's input included, in the reduced arithmetic.

use std::path::Path;

use serde::Serialize;

use crate::eval::metrics;
use crate::eval::recon::EvalError;
use crate::model::fastdec::Precision;
use crate::model::prior::Prior;
use crate::motion::{bvh, dataset, rotation};

#[derive(Debug, Serialize)]
pub struct PrecisionReport {
    pub windows: usize,
    pub fps: f32,
    /// Root position differences over every frame (cm).
    pub root_mean_cm: f64,
    pub root_max_cm: f32,
    /// The 95th percentile over windows of each window's largest difference.
    pub root_window_p95_cm: f32,
    /// Joint and root rotation differences over every frame (degrees).
    pub rot_mean_deg: f64,
    pub rot_max_deg: f32,
}

/// Encodes every model window of DIR's clips (as `eval recon`) and decodes it
/// at `fps` twice, in f32 and in the default precision, comparing root paths
/// and rotations.
pub fn run(prior: &mut Prior, dir: &Path, fps: f32) -> Result<PrecisionReport, EvalError> {
    let files = dataset::list_bvh(dir)?;
    let was = prior.precision;
    let r = compare(prior, &files, dir, fps);
    prior.precision = was;
    r
}

fn compare(prior: &mut Prior, files: &[std::path::PathBuf], dir: &Path, fps: f32) -> Result<PrecisionReport, EvalError> {
    let wl = prior.window();
    let wcfg = dataset::WindowConfig { len: wl, stride: wl, min_len: 2, fps: prior.meta.fps };
    let (mut root_sum, mut root_n, mut root_max, mut rot_sum, mut rot_n, mut rot_max) = (0f64, 0usize, 0f32, 0f64, 0usize, 0f32);
    let mut per_window = Vec::new();
    for f in files {
        let Ok(m) = bvh::load(f) else { continue };
        if let Err(err) = prior.check(&m) {
            return Err(EvalError::Prior { path: f.display().to_string(), err });
        }
        let m = if (m.fps - prior.meta.fps).abs() > 1e-3 { m.resample(prior.meta.fps) } else { m };
        let cm = metrics::units_to_cm(&m);
        for s in dataset::window_starts(m.frames(), &wcfg) {
            let e = (s + wl).min(m.frames());
            let (d, _) = dataset::window(&m, s, e, wl, &prior.meta.features);
            let err = |err| EvalError::Prior { path: f.display().to_string(), err };
            let (zl, zg) = prior.encode(std::slice::from_ref(&d)).map_err(err)?;
            let frames = ((e - s - 1) as f32 / prior.meta.fps * fps).round() as usize + 1;
            prior.precision = Precision::Exact;
            let a = prior.decode(&zl, &zg, frames, fps).map_err(err)?.remove(0);
            prior.precision = Precision::Fast;
            let b = prior.decode(&zl, &zg, frames, fps).map_err(err)?.remove(0);
            let mut wmax = 0f32;
            for (x, y) in a.root_pos.iter().zip(&b.root_pos) {
                let d = (*x - *y).length() * cm;
                root_sum += d as f64;
                root_n += 1;
                wmax = wmax.max(d);
            }
            root_max = root_max.max(wmax);
            per_window.push(wmax);
            for (x, y) in a.local.iter().zip(&b.local).chain(a.root_orient.iter().zip(&b.root_orient)) {
                let d = rotation::geodesic(*x, *y).to_degrees();
                rot_sum += d as f64;
                rot_n += 1;
                rot_max = rot_max.max(d);
            }
        }
    }
    if per_window.is_empty() {
        return Err(EvalError::Nothing(dir.display().to_string()));
    }
    per_window.sort_by(|a, b| a.total_cmp(b));
    let p95 = per_window[((per_window.len() - 1) as f32 * 0.95).round() as usize];
    Ok(PrecisionReport {
        windows: per_window.len(),
        fps,
        root_mean_cm: root_sum / root_n.max(1) as f64,
        root_max_cm: root_max,
        root_window_p95_cm: p95,
        rot_mean_deg: rot_sum / rot_n.max(1) as f64,
        rot_max_deg: rot_max,
    })
}
