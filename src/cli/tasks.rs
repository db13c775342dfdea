//! The editing tasks from the command line: `inbetween`, `renavigate`,
//! `blend`, `swap`, `sample`, and the single-motion `fit`.

use std::sync::atomic::AtomicBool;

use anyhow::{Context as _, Result, bail};
use serde::Serialize;

use super::args::{BlendArgs, FitArgs, InbetweenArgs, KeysArgs, RenavigateArgs, SampleArgs, SwapArgs};
use super::{check_fps, load, load_map, load_prior, save, say, say_json};
use nemf::edit::inbetween::{InbetweenConfig, Key};
use nemf::eval::metrics;

/// One written in-between (the `--json` contract of `nemf inbetween`).
#[derive(Serialize)]
struct SolutionJson {
    file: String,
    energy: f32,
    key_err_deg_raw: f32,
    key_err_deg: f32,
    key_err_root_raw: f32,
    key_err_root: f32,
    /// Foot skating of the written span (cm/frame).
    fs_cm: f32,
    /// With pins: the largest distance of a pinned effector from its pin (cm).
    #[serde(skip_serializing_if = "Option::is_none")]
    pin_err_cm: Option<f32>,
    /// With contacts: the largest distance a planted effector moves (cm).
    #[serde(skip_serializing_if = "Option::is_none")]
    contact_drift_cm: Option<f32>,
}

#[derive(Serialize)]
struct InbetweenJson {
    solutions: Vec<SolutionJson>,
}

fn parse_keys(keys: &str) -> Result<Vec<Key>> {
    keys.split(',')
        .map(|k| match k.trim().parse::<usize>() {
            Ok(f) => Ok(Key::full(f)),
            Err(_) => bail!("--keys: '{k}' is not a frame number"),
        })
        .collect()
}

pub fn inbetween(a: InbetweenArgs) -> Result<()> {
    check_fps("--fps", a.fps)?;
    let mut keys = a.keys.as_deref().map(parse_keys).transpose()?.unwrap_or_default();
    let m = load(&a.input)?;
    let constraints = match &a.constraints {
        Some(p) => nemf::edit::constraints::Constraints::load(p, &m)?,
        None if a.keys.is_none() => bail!("give the keys: --keys 0,20,40 or --constraints FILE.json"),
        None => Default::default(),
    };
    keys.extend(constraints.keys.iter().cloned());
    keys.sort_by_key(|k| k.frame);
    if let Some(w) = keys.windows(2).find(|w| w[0].frame == w[1].frame) {
        bail!("frame {} is keyed twice (--keys and --constraints, or twice in one)", w[0].frame);
    }
    let constraints = nemf::edit::constraints::Constraints { keys: keys.clone(), ..constraints };
    let map = load_map(a.map.as_deref())?;
    let prior = load_prior(a.model.as_deref())?;
    super::warn_without_key_encoder(&prior, a.solve.start);
    let cfg = InbetweenConfig {
        fps: a.fps,
        alternatives: a.alternatives.max(1),
        start: a.solve.start,
        plant_root: !a.no_plant_root,
        foot_cleanup: !a.no_foot_cleanup,
        reverse_backward: !a.no_reverse_backward,
        ..Default::default()
    }
    .iterations(a.solve.iters)
    .root_iterations(a.solve.root_iters)
    .root_gradient(a.solve.root_gradient_every.map(|n| n as usize));
    let r = nemf::edit::tasks::inbetween(&prior, &m, map.as_ref(), &keys, &cfg, &AtomicBool::new(false), &mut |_| {})
        .with_context(|| format!("{}:0", a.input.display()))?;
    let cm = metrics::units_to_cm(&m);
    let feet = metrics::FootConfig::detect(&[&m], glam::Vec3::Y);
    let mut rows = vec![];
    for (i, s) in r.solutions.iter().enumerate() {
        let ext = a.out.extension().map_or_else(|| "bvh".into(), |e| e.to_string_lossy().into_owned());
        let path = if i == 0 { a.out.clone() } else { a.out.with_extension(format!("alt{i}.{ext}")) };
        let mut spliced = r.splice(&m, i);
        let fit = constraints.holds_anything().then(|| {
            constraints.hold(&mut spliced, m.fps);
            constraints.fit(&spliced, m.fps)
        });
        let span = r.spliced_range(m.frames(), spliced.frames());
        let fs = metrics::foot_skating(&spliced.slice(span.start, span.end), &feet, cm);
        save(&spliced, &path, Some(&a.input))?;
        rows.push(SolutionJson {
            file: path.display().to_string(),
            energy: s.energy,
            key_err_deg_raw: s.key_err_deg_raw,
            key_err_deg: s.key_err_deg,
            key_err_root_raw: s.key_err_root_raw,
            key_err_root: s.key_err_root,
            fs_cm: fs,
            pin_err_cm: fit.map(|f| f.pin_err * cm),
            contact_drift_cm: fit.map(|f| f.contact_drift * cm),
        });
    }
    if a.json {
        return say_json(&InbetweenJson { solutions: rows });
    }
    for row in &rows {
        say(serde_json::to_string(row)?)?;
    }
    Ok(())
}

pub fn keys(a: KeysArgs) -> Result<()> {
    if !(a.tolerance.is_finite() && a.tolerance > 0.0) {
        bail!("--tolerance: {} is not a positive number of centimetres", a.tolerance);
    }
    let m = load(&a.input)?;
    let map = load_map(a.map.as_deref())?;
    let prior = load_prior(a.model.as_deref())?;
    super::warn_without_key_encoder(&prior, nemf::edit::inbetween::Start::Learned);
    let cfg = nemf::edit::reduce::ReduceConfig { tolerance_cm: a.tolerance, max_gap: a.max_gap, ..Default::default() };
    let bar = (!a.json).then(|| indicatif::ProgressBar::new(m.frames() as u64));
    let r = nemf::edit::reduce::reduce(&prior, &m, map.as_ref(), &cfg, &AtomicBool::new(false), &mut |f, _| {
        if let Some(b) = &bar {
            b.set_position(f as u64);
        }
    })
    .with_context(|| format!("{}:0", a.input.display()))?;
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    if a.json {
        return say_json(&r);
    }
    let frames: Vec<String> = r.keys.iter().map(usize::to_string).collect();
    say(format!(
        "{} keys for {} frames ({:.1} frames per key): {}\nmean error {:.2} cm, largest {:.2} cm",
        r.keys.len(),
        m.frames(),
        m.frames() as f32 / r.keys.len() as f32,
        frames.join(","),
        r.mean_err_cm,
        r.max_err_cm
    ))
}

/// The `--json` line of `nemf renavigate`.
#[derive(Serialize)]
struct RenavJson {
    file: String,
    energy: f32,
    iters: usize,
    path_err: f32,
}

pub fn renavigate(a: RenavigateArgs) -> Result<()> {
    check_fps("--fps", a.fps)?;
    if !(a.follow.is_finite() && (0.0..=10.0).contains(&a.follow)) {
        bail!("--follow: {} is not a number of seconds in [0, 10]", a.follow);
    }
    let bytes = std::fs::read(&a.path).with_context(|| format!("{}:0: cannot read", a.path.display()))?;
    let pts = nemf::edit::renav::path_from_json(&bytes, &a.path.display().to_string())?;
    let m = load(&a.input)?;
    let map = load_map(a.map.as_deref())?;
    let prior = load_prior(a.model.as_deref())?;
    let cfg = nemf::edit::renav::RenavConfig {
        fps: a.fps,
        tto: nemf::edit::renav::tto_schedule(a.iters),
        foot_cleanup: !a.no_foot_cleanup,
        path_follow_s: a.follow,
        ..Default::default()
    };
    let r = nemf::edit::tasks::renavigate(&prior, &m, map.as_ref(), &pts, &cfg, &AtomicBool::new(false), &mut |_| {})
        .with_context(|| format!("{}:0", a.path.display()))?;
    save(&r.motion, &a.out, Some(&a.input))?;
    say_json(&RenavJson { file: a.out.display().to_string(), energy: r.energy, iters: r.iters, path_err: r.path_err })
}

pub fn blend(a: BlendArgs) -> Result<()> {
    check_fps("--fps", a.fps)?;
    let (ma, mb) = (load(&a.a)?, load(&a.b)?);
    let (map_a, map_b) = (load_map(a.map.as_deref())?, load_map(a.map_b.as_deref())?);
    let prior = load_prior(a.model.as_deref())?;
    let m = nemf::edit::tasks::blend(&prior, &ma, &mb, [map_a.as_ref(), map_b.as_ref()], a.alpha, a.alpha_g.unwrap_or(a.alpha), a.fps)
        .with_context(|| format!("{}:0", a.b.display()))?;
    save(&m, &a.out, Some(&a.a))
}

pub fn swap(a: SwapArgs) -> Result<()> {
    check_fps("--fps", a.fps)?;
    let (ma, mb) = (load(&a.a)?, load(&a.b)?);
    let (map_a, map_b) = (load_map(a.map.as_deref())?, load_map(a.map_b.as_deref())?);
    let prior = load_prior(a.model.as_deref())?;
    let m = nemf::edit::tasks::swap(&prior, &ma, &mb, [map_a.as_ref(), map_b.as_ref()], a.fps).with_context(|| format!("{}:0", a.b.display()))?;
    save(&m, &a.out, Some(&a.a))
}

pub fn sample(a: SampleArgs) -> Result<()> {
    if a.frames == 0 {
        bail!("--frames: must be positive");
    }
    check_fps("--fps", a.fps)?;
    let prior = load_prior(a.model.as_deref())?;
    super::warn_if_unfitted(&prior, a.from);
    let target = a.onto.as_deref().map(load).transpose()?;
    let onto_map = load_map(a.onto_map.as_deref())?;
    let m = nemf::edit::sample::sample_from(&prior, a.frames, a.fps, a.seed, a.from).with_context(|| format!("{}:0", prior.path.display()))?;
    let m = match (&target, &a.onto) {
        (Some(t), Some(p)) => nemf::edit::foreign::onto(&prior, &m, t, onto_map.as_ref()).with_context(|| format!("{}:0", p.display()))?,
        _ => m,
    };
    save(&m, &a.out, a.onto.as_deref())?;
    eprintln!("wrote {} ({} frames at {} fps)", a.out.display(), m.frames(), m.fps);
    Ok(())
}

pub fn fit(a: FitArgs) -> Result<()> {
    let m = load(&a.clip)?;
    let m = match a.frames {
        Some(n) if n < m.frames() => m.slice(0, n),
        _ => m,
    };
    let cfg = nemf::model::fit::FitConfig { iters: a.iters, lr: a.lr, ..Default::default() };
    let r = nemf::model::fit::fit(&m, &cfg).with_context(|| format!("{}:0", a.clip.display()))?;
    if a.json {
        return say_json(&r);
    }
    say(format_args!("fitted {} frames in {} iterations ({:.1} s), final loss {:.5}", r.frames, r.iters, r.seconds, r.final_loss))?;
    say(format_args!("{:>6} {:>7} {:>9} {:>9} {:>9}", "fps", "frames", "MRE °", "MPE cm", "MOE °"))?;
    for row in &r.rows {
        say(format_args!("{:>6} {:>7} {:>9.3} {:>9.3} {:>9.3}", row.fps, row.frames, row.mre_deg, row.mpe_cm, row.moe_deg))?;
    }
    Ok(())
}
