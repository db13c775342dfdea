//! Benchmarks of the prior: `eval recon`, `eval inbetween`, `eval sample`.

use std::path::Path;

use anyhow::{Result, bail};

use super::args::{EvalInbetweenArgs, EvalSampleArgs, Mode};
use super::{load, load_fid, load_prior, say, say_json};
use nemf::eval::tasks;

pub fn recon(data: &Path, model: Option<&Path>, json: bool) -> Result<()> {
    let prior = load_prior(model)?;
    let r = nemf::eval::recon::run(&prior, data, !json)?;
    if json {
        return say_json(&r);
    }
    say(format_args!(
        "{} clips, {} windows: MRE {:.2}°, MPE {:.2} cm, MOE {:.2}°, MTE {:.2} cm, FDE {:.2} cm",
        r.clips, r.windows, r.mre_deg, r.mpe_cm, r.moe_deg, r.mte_cm, r.fde_cm
    ))
}

pub fn precision(data: &Path, model: Option<&Path>, fps: f32, json: bool) -> Result<()> {
    if !(fps.is_finite() && (1.0..=1000.0).contains(&fps)) {
        bail!("--fps {fps}: expected a rate between 1 and 1000");
    }
    let mut prior = load_prior(model)?;
    let r = nemf::eval::precision::run(&mut prior, data, fps)?;
    if json {
        return say_json(&r);
    }
    say(format_args!(
        "{} windows at {} fps, default against f32: root {:.3} cm mean, {:.2} cm max ({:.2} cm 95th percentile of windows); rotations {:.4}° mean, {:.3}° max",
        r.windows, r.fps, r.root_mean_cm, r.root_max_cm, r.root_window_p95_cm, r.rot_mean_deg, r.rot_max_deg
    ))
}

/// `--gaps 5,10` (frames), or the mode's defaults.
fn parse_gaps(gaps: Option<&str>, mode: Mode) -> Result<Vec<usize>> {
    let Some(g) = gaps else {
        return Ok(match mode {
            Mode::Keyframe => vec![5, 10, 15, 20],
            Mode::Clip => vec![10, 20, 30],
        });
    };
    g.split(',')
        .map(|v| match v.trim().parse::<usize>() {
            Ok(n) => Ok(n),
            Err(_) => bail!("--gaps: '{v}' is not a frame count"),
        })
        .collect()
}

pub fn inbetween(a: EvalInbetweenArgs) -> Result<()> {
    let gaps = parse_gaps(a.gaps.as_deref(), a.mode)?;
    if gaps.is_empty() || a.max_windows == 0 {
        bail!("--gaps and --max-windows must not be empty or zero");
    }
    let prior = load_prior(a.model.as_deref())?;
    let ex = load_fid(a.fid.as_deref())?;
    let args = tasks::InbetweenArgs {
        mode: a.mode,
        gaps,
        max_windows: a.max_windows,
        iters: a.solve.iters,
        root_iters: a.solve.root_iters,
        root_gradient_every: a.solve.root_gradient_every.map(|n| n as usize),
        start: a.solve.start,
        span: a.span,
        plant_root: !a.no_plant_root,
        foot_cleanup: !a.no_foot_cleanup,
        reverse_backward: !a.no_reverse_backward,
    };
    let r = tasks::inbetween(&prior, &ex, &a.data, &args, !a.json)?;
    if a.json {
        return say_json(&r);
    }
    say(format_args!("{} in-betweening, {} windows", r.mode, r.rows.first().map_or(0, |r| r.windows)))?;
    say(format_args!("{:<16} {:>4} {:>9} {:>9} {:>9} {:>10}", "method", "gap", "FID", "FS cm/f", "pos cm", "key err °"))?;
    for row in &r.rows {
        let k = row.key_err_deg.map_or(String::new(), |k| format!("{k:.2e}"));
        say(format_args!("{:<16} {:>4} {:>9.4} {:>9.4} {:>9.3} {:>10}", row.method.name(), row.gap, row.fid, row.fs, row.pos_err_cm, k))?;
    }
    for (g, fs) in &r.fs_ground_truth {
        say(format_args!("{:<16} {:>4} {:>9} {:>9.4}", "ground truth", g, "-", fs))?;
    }
    for s in &r.seams {
        say(format_args!(
            "seams, gap {}: largest acceleration at window joins / inside windows: NeMF {:.2} (worst {:.2}), ground truth {:.2}",
            s.gap, s.nemf_ratio_mean, s.nemf_ratio_max, s.truth_ratio_mean
        ))?;
    }
    Ok(())
}

pub fn sample(a: EvalSampleArgs) -> Result<()> {
    if a.n < 2 || a.frames < nemf::eval::fid::WINDOW {
        bail!("--n must be ≥ 2 and --frames ≥ {}", nemf::eval::fid::WINDOW);
    }
    let prior = load_prior(a.model.as_deref())?;
    let ex = load_fid(a.fid.as_deref())?;
    super::warn_if_unfitted(&prior, a.from);
    let args = tasks::SampleArgs { n: a.n, frames: a.frames, seed: a.seed, from: a.from };
    let r = tasks::sample(&prior, &ex, &args, a.data.as_deref(), !a.json)?;
    if a.json {
        return say_json(&r);
    }
    say(format_args!(
        "{} samples of {} frames: FID {:.4}, Diversity {:.4}, FS {:.4} cm/frame (reference: {})",
        r.n, r.frames, r.fid, r.diversity, r.fs, r.reference
    ))
}

/// `eval retarget`: round trips per rig style (and in-betweening on them).
pub fn retarget(a: super::args::EvalRetargetArgs) -> Result<()> {
    let prior = load_prior(a.model.as_deref())?;
    let files = nemf::motion::dataset::list_bvh(&a.data)?;
    if files.is_empty() || a.clips == 0 {
        bail!("{}: no BVH files (or --clips 0)", a.data.display());
    }
    let step = (files.len() / a.clips).max(1);
    let picked: Vec<_> = files.into_iter().step_by(step).take(a.clips).collect();
    let cfg = nemf::edit::inbetween::InbetweenConfig {
        plant_root: !a.no_plant_root,
        foot_cleanup: !a.no_foot_cleanup,
        reverse_backward: !a.no_reverse_backward,
        ..Default::default()
    };
    let characters = a
        .onto
        .iter()
        .map(|p| Ok((p.file_stem().map_or_else(|| p.display().to_string(), |s| s.to_string_lossy().into_owned()), load(p)?)))
        .collect::<Result<Vec<_>>>()?;
    let rows = nemf::eval::retarget::evaluate(&prior, &picked, &characters, a.inbetween, &cfg)?;
    if a.json {
        return say_json(&rows);
    }
    for r in &rows {
        say(format_args!(
            "{:<7} preset {:<8} {} clips: round trip {:.3} cm mean, {:.3} cm max; onto the prior {:.2} cm from the original",
            r.style,
            r.preset.as_deref().unwrap_or("-"),
            r.clips,
            r.roundtrip_cm_mean,
            r.roundtrip_cm_max,
            r.onto_prior_cm_mean
        ))?;
        if let Some(i) = &r.inbetween {
            say(format_args!(
                "        in-between ({} clips): keys {:.3} cm max; FS NeMF {:.3} / SLERP {:.3} / data {:.3} (NeMF lower on {}); position error NeMF {:.2} / SLERP {:.2} cm (no worse on {})",
                i.clips, i.key_err_cm_max, i.fs_nemf, i.fs_slerp, i.fs_gt, i.fs_wins, i.pos_err_nemf_cm, i.pos_err_slerp_cm, i.pos_wins
            ))?;
        }
    }
    Ok(())
}
