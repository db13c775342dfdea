//! `nemf eval recon`: reconstruction through the prior, window by window.

use std::path::Path;

use serde::Serialize;

use crate::eval::metrics::{self, Recon};
use crate::model::prior::{Prior, PriorError};
use crate::motion::{bvh, dataset};

#[derive(Debug, Serialize)]
pub struct ReconReport {
    pub clips: usize,
    pub windows: usize,
    pub mre_deg: f32,
    pub mpe_cm: f32,
    pub moe_deg: f32,
    pub mte_cm: f32,
    pub fde_cm: f32,
}

#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error(transparent)]
    Dataset(#[from] dataset::DatasetError),
    #[error("{path}:0: {err}")]
    Prior { path: String, err: PriorError },
    #[error("{0}:0: no clip in the folder could be evaluated")]
    Nothing(String),
}

/// Every clip of `dir` is resampled to the model's rate and cut into
/// non-overlapping windows (plus one ending at the last frame); shorter clips
/// are one window. Rotation/position errors are averaged over frames, FDE
/// over windows. Unreadable files are reported on stderr and skipped.
pub fn run(prior: &Prior, dir: &Path, progress: bool) -> Result<ReconReport, EvalError> {
    let files = dataset::list_bvh(dir)?;
    if prior.gmp.is_none() {
        eprintln!("warning: no global motion predictor beside the model: root paths are taken from the clips, so MTE is not measured");
    }
    let wl = prior.window();
    let wcfg = dataset::WindowConfig { len: wl, stride: wl, min_len: 2, fps: prior.meta.fps };
    let bar = if progress { indicatif::ProgressBar::new(files.len() as u64) } else { indicatif::ProgressBar::hidden() };
    let (mut clips, mut windows, mut frames) = (0usize, 0usize, 0usize);
    let mut sum = Recon::default();
    for f in &files {
        bar.inc(1);
        let m = match bvh::load(f) {
            Ok(m) => m,
            Err(e) => {
                bar.println(format!("warning: skipped {e}"));
                continue;
            }
        };
        if let Err(err) = prior.check(&m) {
            return Err(EvalError::Prior { path: f.display().to_string(), err });
        }
        let m = if (m.fps - prior.meta.fps).abs() > 1e-3 { m.resample(prior.meta.fps) } else { m };
        let starts = dataset::window_starts(m.frames(), &wcfg);
        if starts.is_empty() {
            continue;
        }
        let cm = metrics::units_to_cm(&m);
        clips += 1;
        for s in starts {
            let e = (s + wl).min(m.frames());
            let pred = prior.reconstruct_window(&m, s, wl).map_err(|err| EvalError::Prior { path: f.display().to_string(), err })?;
            let gt = m.slice(s, e);
            let r = metrics::recon(&gt, &pred, &prior.meta.features, cm);
            let n = (e - s) as f32;
            sum.mre_deg += r.mre_deg * n;
            sum.mpe_cm += r.mpe_cm * n;
            sum.moe_deg += r.moe_deg * n;
            sum.mte_cm += r.mte_cm * n;
            sum.fde_cm += r.fde_cm;
            frames += e - s;
            windows += 1;
        }
    }
    bar.finish_and_clear();
    if windows == 0 {
        return Err(EvalError::Nothing(dir.display().to_string()));
    }
    let n = frames as f32;
    Ok(ReconReport {
        clips,
        windows,
        mre_deg: sum.mre_deg / n,
        mpe_cm: sum.mpe_cm / n,
        moe_deg: sum.moe_deg / n,
        mte_cm: sum.mte_cm / n,
        fde_cm: sum.fde_cm / windows as f32,
    })
}
