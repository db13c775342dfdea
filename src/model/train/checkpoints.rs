//! Resumable checkpoints: `OUT/epoch-N/` written completely before
//! `OUT/latest` points at it, `OUT/best` beside it, and where a run starts
//! from (resume, `--init`, or fresh).

use std::path::{Path, PathBuf};

use candle_nn::VarMap;
use serde::{Deserialize, Serialize};

use super::{TrainArgs, TrainError, io_err, json_err};
use crate::model::adam::Adam;
use crate::model::checkpoint;

/// Counters saved with every checkpoint.
#[derive(Serialize, Deserialize)]
pub(super) struct State {
    pub epoch: usize,
    pub step: usize,
    pub best: Option<f32>,
}

fn latest(out: &Path) -> Option<PathBuf> {
    let name = std::fs::read_to_string(out.join("latest")).ok()?;
    let p = out.join(name.trim());
    p.is_dir().then_some(p)
}

/// Writes `OUT/epoch-N/` completely, then points `OUT/latest` at it and
/// removes older epoch folders.
fn commit_checkpoint(out: &Path, epoch: usize, write: impl FnOnce(&Path) -> Result<(), TrainError>) -> Result<PathBuf, TrainError> {
    let name = format!("epoch-{epoch:04}");
    let dir = out.join(&name);
    let tmp = out.join(format!(".{name}.tmp"));
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp).map_err(io_err(&tmp, "create the folder"))?;
    write(&tmp)?;
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::rename(&tmp, &dir).map_err(io_err(&dir, "move the checkpoint into place"))?;
    let latest = out.join("latest");
    crate::atomic_file::write(&latest, name.as_bytes()).map_err(io_err(&latest, "write"))?;
    for e in std::fs::read_dir(out).map_err(io_err(out, "list the folder"))?.flatten() {
        let n = e.file_name().to_string_lossy().into_owned();
        if n.starts_with("epoch-") && n != name {
            let _ = std::fs::remove_dir_all(e.path());
        }
    }
    Ok(dir)
}

/// Where a run continues from: `OUT/latest` when resuming, and the
/// description of the weights it starts from (resumed or `--init`).
pub(super) fn starting_point<M: for<'de> Deserialize<'de>>(args: &TrainArgs, stem: &str) -> Result<(Option<PathBuf>, Option<M>), TrainError> {
    std::fs::create_dir_all(&args.out).map_err(io_err(&args.out, "create the folder"))?;
    let resume_dir = if args.resume { latest(&args.out) } else { None };
    let meta = match (&resume_dir, &args.init) {
        (Some(d), _) => Some(checkpoint::read_json(&d.join(format!("{stem}.json")))?),
        (None, Some(p)) => Some(checkpoint::read_json(&checkpoint::pair(p, stem).1)?),
        _ => None,
    };
    Ok((resume_dir, meta))
}

/// Loads weights, optimiser moments and counters from a checkpoint, or only
/// weights from `--init`.
pub(super) fn restore(
    args: &TrainArgs,
    resume_dir: &Option<PathBuf>,
    stem: &str,
    varmap: &VarMap,
    opt: &mut Adam,
    state: &mut State,
) -> Result<(), TrainError> {
    if let Some(d) = resume_dir {
        checkpoint::load_into(varmap, &d.join(format!("{stem}.safetensors")))?;
        let sp = d.join("state.json");
        *state = serde_json::from_str(&std::fs::read_to_string(&sp).map_err(io_err(&sp, "read"))?).map_err(json_err(&sp))?;
        opt.load_state(&checkpoint::read_tensors(&d.join("opt.safetensors"))?, state.step)?;
        eprintln!("resumed from {} (epoch {})", d.display(), state.epoch);
    } else if let Some(p) = &args.init {
        checkpoint::load_into(varmap, &checkpoint::pair(p, stem).0)?;
        eprintln!("initialised from {}", p.display());
    }
    Ok(())
}

/// Writes the epoch's checkpoint (and `OUT/best` when it improved).
pub(super) fn save_epoch<M: Serialize>(
    out: &Path,
    stem: &str,
    varmap: &VarMap,
    opt: &Adam,
    meta: &M,
    state: &State,
    improved: bool,
) -> Result<PathBuf, TrainError> {
    let weights = format!("{stem}.safetensors");
    let json = format!("{stem}.json");
    let write_model = |d: &Path| -> Result<(), TrainError> {
        let w = d.join(&weights);
        checkpoint::save_tensors(&checkpoint::varmap_tensors(varmap), &w, false).map_err(io_err(&w, "write"))?;
        let j = d.join(&json);
        checkpoint::write_json(&j, meta).map_err(io_err(&j, "write"))
    };
    let dir = commit_checkpoint(out, state.epoch, |d| {
        write_model(d)?;
        let o = d.join("opt.safetensors");
        checkpoint::save_tensors(&opt.state(), &o, false).map_err(io_err(&o, "write"))?;
        let s = d.join("state.json");
        std::fs::write(&s, serde_json::to_string(state).expect("counters serialise")).map_err(io_err(&s, "write"))
    })?;
    if improved {
        let best = out.join("best");
        std::fs::create_dir_all(&best).map_err(io_err(&best, "create the folder"))?;
        write_model(&best)?;
    }
    Ok(dir)
}
