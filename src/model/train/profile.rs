//! `nemf bench train-step`: where the time of one VAE training step goes.

use std::path::Path;
use std::time::Instant;

use candle_nn::VarMap;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::TrainError;
use super::vae::make_batch;
use crate::model::adam::Adam;
use crate::model::data;
use crate::model::init;
use crate::model::loss::{self, Kinematics};
use crate::model::nemf::{self, Nemf, Preset};
use crate::motion::dataset::WindowConfig;

/// Times the parts of one training step (for `nemf bench train-step`).
pub fn profile_step(data: &Path, batch: usize, frames: usize, preset: Preset) -> Result<serde_json::Value, TrainError> {
    let wcfg = WindowConfig::default();
    let prep = data::prepare(data, &wcfg, None)?;
    let dx = prep.train.x_dim();
    let norm = data::fit_norm(&prep.train.x, &prep.train.valid, wcfg.len, dx);
    let d = data::to_tensors(&prep.train, &norm)?;
    let mcfg = preset.config(prep.skeleton.len(), prep.skeleton.parents());
    let varmap = VarMap::new();
    let model = Nemf::load(init::seeded(&varmap, 1), &mcfg)?;
    let kin = Kinematics::new(&prep.skeleton, &prep.features, prep.cm_per_unit)?;
    let mut opt = Adam::new(init::named_vars(&varmap), 1e-4, 1e-4)?;
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut times = [0f64; 6];
    let reps = 6;
    let mut mags = serde_json::Map::new();
    for r in 0..reps {
        let idx: Vec<usize> = (r * batch..(r + 1) * batch).collect();
        let t = Instant::now();
        let bt = make_batch(&d, &idx, frames, &mut rng)?;
        let t1 = t.elapsed().as_secs_f64();
        let (ml, ll, mg, lg) = model.encode(&bt.x, &bt.root)?;
        let t2 = t.elapsed().as_secs_f64();
        let out = model.decode(&bt.t, &ml, &mg)?;
        let t3 = t.elapsed().as_secs_f64();
        let terms = loss::terms(
            &kin,
            &out.local.reshape((batch * frames, mcfg.joints, 6))?,
            &bt.gt_local,
            &out.orient.reshape((batch * frames, 6))?,
            &bt.gt_orient,
            None,
        )?;
        let total = (terms.total()? + ((nemf::kl(&ml, &ll)? + nemf::kl(&mg, &lg)?)? * 1e-5)?)?;
        let _ = total.to_scalar::<f32>()?;
        let t4 = t.elapsed().as_secs_f64();
        let g = total.backward()?;
        let t5 = t.elapsed().as_secs_f64();
        opt.apply(&g)?;
        let t6 = t.elapsed().as_secs_f64();
        if r > 0 {
            for (k, v) in [t1, t2 - t1, t3 - t2, t4 - t3, t5 - t4, t6 - t5].iter().enumerate() {
                times[k] += v * 1e3 / (reps - 1) as f64;
            }
        }
        if r == reps - 1 {
            let t = Instant::now();
            let _ = (ml.sum_all()? + mg.sum_all()?)?.backward()?;
            mags.insert("enc_backward_ms".into(), serde_json::json!(t.elapsed().as_secs_f64() * 1e3));
            let (zl, zg) = (ml.detach(), mg.detach());
            let out = model.decode(&bt.t, &zl, &zg)?;
            let t = Instant::now();
            let _ = (out.local.sum_all()? + out.orient.sum_all()?)?.backward()?;
            mags.insert("dec_backward_ms".into(), serde_json::json!(t.elapsed().as_secs_f64() * 1e3));
            let terms = loss::terms(
                &kin,
                &out.local.reshape((batch * frames, mcfg.joints, 6))?.detach(),
                &bt.gt_local,
                &out.orient.reshape((batch * frames, 6))?,
                &bt.gt_orient,
                None,
            )?;
            let lv = candle_core::Var::from_tensor(&out.local.reshape((batch * frames, mcfg.joints, 6))?.detach())?;
            let terms2 = loss::terms(&kin, lv.as_tensor(), &bt.gt_local, &out.orient.reshape((batch * frames, 6))?.detach(), &bt.gt_orient, None)?;
            let t = Instant::now();
            let _ = terms2.total()?.backward()?;
            mags.insert("loss_backward_ms".into(), serde_json::json!(t.elapsed().as_secs_f64() * 1e3));
            let _ = terms;
        }
        if r == 0 {
            for (n, x) in [("mu_l", &ml), ("logvar_l", &ll), ("mu_g", &mg), ("logvar_g", &lg)] {
                mags.insert(n.into(), serde_json::json!(x.abs()?.max_all()?.to_scalar::<f32>()?));
            }
        }
    }
    Ok(serde_json::json!({
        "batch": batch, "frames": frames,
        "ms": {"batch": times[0], "encode": times[1], "decode": times[2], "loss": times[3], "backward": times[4], "adam": times[5]},
        "windows_per_s": batch as f64 * 1e3 / times.iter().sum::<f64>(),
        "diagnostics": mags,
    }))
}
