//! `nemf bench …`: speed measurements, each printed as one JSON line.

use std::path::Path;

use anyhow::Result;

use super::args::Preset;
use super::{load_prior, say, say_json};
use nemf::eval::bench;

pub fn load(data: &Path) -> Result<()> {
    say_json(&bench::load(data)?)
}

pub fn train_step(data: &Path, batch: usize, frames: usize, preset: Preset) -> Result<()> {
    say(nemf::model::train::profile_step(data, batch, frames, preset)?)
}

pub fn tto(frames: usize, model: Option<&Path>, json: bool) -> Result<()> {
    if !(2..=18_000).contains(&frames) {
        anyhow::bail!("--frames: {frames} is not in 2..=18000 (10 minutes at 30 fps)");
    }
    let prior = load_prior(model)?;
    let r = bench::tto(&prior, frames)?;
    if json { say_json(&r) } else { say(format_args!("{r:?}")) }
}

pub fn renav(model: Option<&Path>, json: bool) -> Result<()> {
    let prior = load_prior(model)?;
    let r = bench::renav(&prior)?;
    if json { say_json(&r) } else { say(format_args!("{r:?}")) }
}

pub fn roundtrip(data: &Path) -> Result<()> {
    say_json(&bench::roundtrip(data)?)
}

pub fn render(width: u32, height: u32, frames: usize, save_character: Option<&Path>) -> Result<()> {
    if let Some(path) = save_character {
        let (m, body) = bench::timed_character();
        nemf::io::gltf::save_glb_with(&m, nemf::motion::units::units_to_cm(&m), Some(&body), path)?;
    }
    say_json(&bench::render(width, height, frames.max(1))?)
}

pub fn fk(frames: usize, joints: usize) -> Result<()> {
    say_json(&bench::fk(frames, joints, 21))
}
