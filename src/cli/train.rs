//! Training and shipping: `train`, `train-gmp`, `train-fid`, `export`.

use anyhow::Result;

use super::args::{ExportArgs, FitLatentArgs, TrainArgs, TrainFidArgs};
use super::say;
use nemf::model::train::{self as t, TrainConfig};

fn train_args(a: TrainArgs) -> Result<t::TrainArgs> {
    let mut config = TrainConfig::load(a.config.as_deref())?;
    if a.max_windows.is_some() {
        config.max_windows = a.max_windows;
    }
    if a.decoded_from.is_some() {
        config.gmp_decoded_from = a.decoded_from;
    }
    Ok(t::TrainArgs { data: a.data, out: a.out, config, resume: a.resume, init: a.init, run_epochs: a.epochs })
}

pub fn train(a: TrainArgs) -> Result<()> {
    Ok(t::train(train_args(a)?)?)
}

pub fn train_gmp(a: TrainArgs) -> Result<()> {
    Ok(t::train_gmp(train_args(a)?)?)
}

pub fn train_keys(a: TrainArgs) -> Result<()> {
    Ok(t::train_keys(train_args(a)?)?)
}

pub fn train_fid(a: TrainFidArgs) -> Result<()> {
    let args = nemf::eval::fid::FidTrainArgs { data: a.data, out: a.out.clone(), epochs: a.epochs, seed: 0, max_windows: a.max_windows };
    let m = nemf::eval::fid::train(&args)?;
    say(format_args!("feature extractor: best epoch {} (val loss {:.4}), {} reference windows → {}", m.epoch, m.val_loss, m.reference_windows, a.out.display()))
}

pub fn export(a: ExportArgs) -> Result<()> {
    t::export(&a.ckpt, &a.assets, a.which)?;
    eprintln!("exported {} from {} to {}", a.which.name(), a.ckpt.display(), a.assets.display());
    Ok(())
}

pub fn fit_latent(a: FitLatentArgs) -> Result<()> {
    let prior = super::load_prior(Some(&a.model))?;
    let dir = prior.path.parent().map(std::path::Path::to_path_buf).unwrap_or_default();
    if !(a.bandwidth.is_finite() && a.bandwidth >= 0.0) {
        anyhow::bail!("--bandwidth: {} is not a width ≥ 0", a.bandwidth);
    }
    let fit = nemf::eval::latent::fit(&prior, &a.data, (a.bandwidth > 0.0).then_some(a.bandwidth), true)?;
    fit.save(&dir).map_err(|e| anyhow::anyhow!("{}:0: cannot write: {e}", dir.join("latent.safetensors").display()))?;
    let kind = match fit.meta.bandwidth {
        Some(h) => format!("a kernel density (h = {h})"),
        None => "one Gaussian".into(),
    };
    say(format_args!(
        "fitted {kind} over [z_l, z_g] ({} dimensions) to {} training windows → {}",
        fit.dim(),
        fit.meta.windows,
        dir.join("latent.safetensors").display()
    ))
}
