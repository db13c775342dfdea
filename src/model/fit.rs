//! Single-motion NeMF (§3.2, Table 1): an MLP of PE(t) alone overfits one
//! clip; evaluated at the training rate and at higher rates it never saw.

use std::time::Instant;

use candle_core::{DType, Device, Tensor};
use candle_nn::VarMap;
use glam::Vec3;
use serde::Serialize;

use super::adam::Adam;
use super::loss::{self, Kinematics};
use super::nemf::{Config, Decoder};
use crate::motion::features::{Decomposed, FeatureConfig, ancestors, local_positions};
use crate::motion::rotation::{geodesic, quat_to_6d, sixd_to_quat};
use crate::motion::skeleton::Motion;
use crate::motion::units::units_to_cm;

#[derive(Clone, Debug)]
pub struct FitConfig {
    /// Iterations; the paper's 500 per 32 frames when `None`.
    pub iters: Option<usize>,
    pub lr: f64,
    pub width: usize,
    pub layers: usize,
    pub seed: u64,
}

impl Default for FitConfig {
    fn default() -> Self {
        FitConfig { iters: None, lr: 5e-4, width: 512, layers: 8, seed: 7 }
    }
}

#[derive(Debug, Serialize)]
pub struct FitRow {
    pub fps: f32,
    pub frames: usize,
    pub mre_deg: f32,
    pub mpe_cm: f32,
    pub moe_deg: f32,
}

#[derive(Debug, Serialize)]
pub struct FitReport {
    pub frames: usize,
    pub iters: usize,
    pub seconds: f64,
    pub final_loss: f32,
    pub rows: Vec<FitRow>,
}

#[derive(Debug, thiserror::Error)]
pub enum FitError {
    #[error("clip has {0} frames; fitting needs at least 4")]
    TooShort(usize),
    #[error("model computation failed: {0}")]
    Candle(#[from] candle_core::Error),
    #[error("loss became NaN or infinite at iteration {0}")]
    NonFinite(usize),
}

pub fn fit(m: &Motion, cfg: &FitConfig) -> Result<FitReport, FitError> {
    let n = m.frames();
    if n < 4 {
        return Err(FitError::TooShort(n));
    }
    let fcfg = FeatureConfig::detect(m, Vec3::Y);
    let mut d = Decomposed::from_motion(m, &fcfg);
    d.canonicalize(fcfg.up);
    let j = m.joints();
    let dev = Device::Cpu;
    let mcfg = Config {
        joints: j,
        parents: m.skeleton.parents(),
        window: n,
        z_local: 1,
        z_global: 1,
        enc_channels: vec![],
        root_channels: vec![],
        kernel: 4,
        width: cfg.width,
        local_layers: cfg.layers.saturating_sub(2).max(1),
        global_layers: 2,
        pe_freqs: 7,
    };
    let varmap = VarMap::new();
    let dec = Decoder::load(super::init::seeded(&varmap, cfg.seed), &mcfg)?;
    let cm = units_to_cm(m);
    let kin = Kinematics::new(&m.skeleton, &fcfg, cm)?;
    let gl: Vec<f32> = d.local.iter().flat_map(|q| quat_to_6d(*q)).collect();
    let go = d.root_orient_6d();
    let gt_local = Tensor::from_vec(gl, (n, j, 6), &dev)?;
    let gt_orient = Tensor::from_vec(go, (n, 6), &dev)?;
    let t = Tensor::from_vec((0..n).map(|f| f as f32 / (n - 1) as f32).collect::<Vec<_>>(), (1, n, 1), &dev)?;
    let z = Tensor::zeros((1, 1), DType::F32, &dev)?;
    let mut opt = Adam::new(super::init::named_vars(&varmap), cfg.lr, 0.0)?;
    let iters = cfg.iters.unwrap_or_else(|| (500 * n).div_ceil(32));
    let start = Instant::now();
    let mut last = f32::NAN;
    for it in 0..iters {
        // Step decay: ×0.5 at 60 % and 85 % of the run.
        opt.lr = cfg.lr
            * if it * 100 >= iters * 85 {
                0.25
            } else if it * 100 >= iters * 60 {
                0.5
            } else {
                1.0
            };
        let zt = dec.z_terms(&z, &z)?;
        let out = dec.forward(&t, &zt)?;
        let terms = loss::terms(&kin, &out.local.reshape((n, j, 6))?, &gt_local, &out.orient.reshape((n, 6))?, &gt_orient, None)?;
        let total = terms.total()?;
        last = total.to_scalar::<f32>()?;
        if !last.is_finite() {
            return Err(FitError::NonFinite(it));
        }
        opt.apply(&total.backward()?)?;
    }
    let seconds = start.elapsed().as_secs_f64();
    let mut rows = Vec::new();
    for fps in [30.0f32, 60.0, 120.0, 240.0] {
        let scale = fps / m.fps;
        let gt = m.resample(fps);
        let mut gd = Decomposed::from_motion(&gt, &fcfg);
        gd.canonicalize(fcfg.up);
        let k = gt.frames();
        let times: Vec<f32> = (0..k).map(|i| i as f32 / scale / (n - 1) as f32).collect();
        let tt = Tensor::from_vec(times, (1, k, 1), &dev)?;
        let out = dec.forward(&tt, &dec.z_terms(&z, &z)?)?;
        let pl: Vec<f32> = out.local.flatten_all()?.to_vec1()?;
        let po: Vec<f32> = out.orient.flatten_all()?.to_vec1()?;
        let anc = ancestors(&m.skeleton, fcfg.root);
        let pred_local: Vec<glam::Quat> =
            (0..k * j).map(|i| if anc.contains(&(i % j)) { glam::Quat::IDENTITY } else { sixd_to_quat(&pl[i * 6..i * 6 + 6]) }).collect();
        let pp = local_positions(&pred_local, k, &m.skeleton, &fcfg);
        let gp = local_positions(&gd.local, k, &m.skeleton, &fcfg);
        let body: Vec<usize> = (0..j).filter(|&x| x != fcfg.root && !anc.contains(&x)).collect();
        let (mut rot, mut pos, mut ori) = (0f64, 0f64, 0f64);
        for f in 0..k {
            for &b in &body {
                rot += geodesic(pred_local[f * j + b], gd.local[f * j + b]) as f64;
                pos += (pp[f * j + b] - gp[f * j + b]).length() as f64;
            }
            ori += geodesic(sixd_to_quat(&po[f * 6..f * 6 + 6]), gd.root_orient[f]) as f64;
        }
        let c = (k * body.len()) as f64;
        rows.push(FitRow {
            fps,
            frames: k,
            mre_deg: (rot / c).to_degrees() as f32,
            mpe_cm: (pos / c) as f32 * cm,
            moe_deg: (ori / k as f64).to_degrees() as f32,
        });
    }
    Ok(FitReport { frames: n, iters, seconds, final_loss: last, rows })
}
