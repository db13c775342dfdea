//! The `nemf` subcommands: one function per subcommand, in files by topic,
//! and the few helpers they share (loading, the one frame-rate check,
//! printing that survives a closed pipe; saving is `nemf::io::save_motion`).

pub mod args;
mod bench;
mod clip;
mod eval;
mod render;
mod rig;
mod tasks;
mod train;

use std::io::Write as _;
use std::path::Path;

use anyhow::{Result, bail};
use serde::Serialize;

use args::{BenchCmd, Cmd, EvalCmd};
use nemf::motion::Motion;

/// The animation `--animation` picks in every file read (set once, at start).
static ANIMATION: std::sync::OnceLock<nemf::io::AnimationPick> = std::sync::OnceLock::new();

fn animation() -> nemf::io::AnimationPick {
    ANIMATION.get().cloned().unwrap_or_default()
}

/// Runs one subcommand (`None`: the studio); `animation`: `--animation`.
pub fn run(cmd: Option<Cmd>, animation: Option<&str>) -> Result<()> {
    if let Some(a) = animation {
        let _ = ANIMATION.set(nemf::io::AnimationPick::parse(a));
    }
    let Some(cmd) = cmd else {
        return Ok(nemf::app::run_studio(None)?);
    };
    match cmd {
        Cmd::Studio { file } => Ok(nemf::app::run_studio(file)?),
        Cmd::Info(a) => clip::info(a),
        Cmd::Fk(a) => clip::fk(a),
        Cmd::Convert(a) => clip::convert(a),
        Cmd::Train(a) => train::train(a),
        Cmd::TrainGmp(a) => train::train_gmp(a),
        Cmd::TrainKeys(a) => train::train_keys(a),
        Cmd::TrainFid(a) => train::train_fid(a),
        Cmd::FitLatent(a) => train::fit_latent(a),
        Cmd::Export(a) => train::export(a),
        Cmd::Eval { what: EvalCmd::Recon { data, model, json } } => eval::recon(&data, model.as_deref(), json),
        Cmd::Eval { what: EvalCmd::Precision { data, model, fps, json } } => eval::precision(&data, model.as_deref(), fps, json),
        Cmd::Eval { what: EvalCmd::Inbetween(a) } => eval::inbetween(a),
        Cmd::Eval { what: EvalCmd::Sample(a) } => eval::sample(a),
        Cmd::Eval { what: EvalCmd::Retarget(a) } => eval::retarget(a),
        Cmd::Map(a) => rig::map(a),
        Cmd::Retarget(a) => rig::retarget(a),
        Cmd::Mirror(a) => rig::mirror(a),
        Cmd::Inbetween(a) => tasks::inbetween(a),
        Cmd::Keys(a) => tasks::keys(a),
        Cmd::Renavigate(a) => tasks::renavigate(a),
        Cmd::Blend(a) => tasks::blend(a),
        Cmd::Swap(a) => tasks::swap(a),
        Cmd::Sample(a) => tasks::sample(a),
        Cmd::Fit(a) => tasks::fit(a),
        Cmd::Render(a) => render::render(a),
        Cmd::Bench { what } => match what {
            BenchCmd::Load { data } => bench::load(&data),
            BenchCmd::TrainStep { data, batch, frames, preset } => bench::train_step(&data, batch, frames, preset),
            BenchCmd::Tto { frames, model, json } => bench::tto(frames, model.as_deref(), json),
            BenchCmd::Renav { model, json } => bench::renav(model.as_deref(), json),
            BenchCmd::Roundtrip { data } => bench::roundtrip(&data),
            BenchCmd::Render { width, height, frames, save_character } => bench::render(width, height, frames, save_character.as_deref()),
            BenchCmd::Fk { frames, joints } => bench::fk(frames, joints),
        },
    }
}

/// A motion file (BVH, glTF or FBX, by extension; at the file's own rate),
/// the animation `--animation` picks.
fn load(path: &Path) -> Result<Motion> {
    load_at(path, None)
}

/// [`load`] with glTF and FBX sampled at `fps` (None: the file's rate).
fn load_at(path: &Path, fps: Option<f32>) -> Result<Motion> {
    Ok(nemf::io::load_animation(path, fps, &animation())?.0)
}

/// An optional joint map file.
/// Saves by `out`'s extension; a .glb goes onto `character` (the glTF the
/// clip came from) when it can, and says on stderr when it could not.
fn save(m: &Motion, out: &Path, character: Option<&Path>) -> Result<()> {
    if let nemf::io::Saved::PlainBecause(why) = nemf::io::save_motion_on(m, out, None, character)? {
        eprintln!("note: {} has the skeleton only (not the character's file: {why})", out.display());
    }
    Ok(())
}

fn load_map(path: Option<&Path>) -> Result<Option<nemf::rig::MapFile>> {
    match path {
        Some(p) => Ok(Some(nemf::rig::read_map_file(p).map_err(anyhow::Error::msg)?)),
        None => Ok(None),
    }
}

/// The one frame-rate check of every `--fps`-like option.
fn check_fps(flag: &str, fps: f32) -> Result<()> {
    if fps.is_finite() && fps > 0.0 && fps <= 10_000.0 { Ok(()) } else { bail!("{flag}: {fps} is not a frame rate in (0, 10000]") }
}

/// The shipped model unless `--model` names another.
fn load_prior(path: Option<&Path>) -> Result<nemf::model::prior::Prior> {
    Ok(match path {
        Some(p) => nemf::model::prior::Prior::load(p)?,
        None => nemf::model::prior::Prior::load_default()?,
    })
}

/// Says on stderr when in-betweening cannot start from the key encoder
/// (missing, damaged or another model's: the message names the file).
fn warn_without_key_encoder(prior: &nemf::model::prior::Prior, start: nemf::edit::inbetween::Start) {
    if start == nemf::edit::inbetween::Start::Learned
        && let Some(w) = prior.keys().warning()
    {
        eprintln!("warning: {w}");
    }
}

/// Says on stderr when `--from data` falls back to N(0, I).
fn warn_if_unfitted(prior: &nemf::model::prior::Prior, from: nemf::edit::sample::SampleFrom) {
    if from == nemf::edit::sample::SampleFrom::Data && prior.latent.is_none() {
        eprintln!("warning: {} has no fitted latent distribution (`nemf fit-latent`); codes come from N(0, I)", prior.path.display());
    }
}

/// The shipped feature extractor unless `--fid` names another.
fn load_fid(path: Option<&Path>) -> Result<nemf::eval::fid::Extractor> {
    Ok(match path {
        Some(p) => nemf::eval::fid::Extractor::load(p)?,
        None => nemf::eval::fid::Extractor::load_default()?,
    })
}

/// One line on standard output (an error, not a panic, when the pipe closed).
fn say(line: impl std::fmt::Display) -> Result<()> {
    let mut out = std::io::stdout().lock();
    writeln!(out, "{line}")?;
    Ok(out.flush()?)
}

/// A `--json` result: one line of JSON on standard output.
fn say_json<T: Serialize>(v: &T) -> Result<()> {
    say(serde_json::to_string(v)?)
}
