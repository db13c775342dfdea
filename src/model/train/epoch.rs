//! The one epoch loop both networks train with: shuffled batches, Adam,
//! running means of named loss terms, one rule for non-finite losses,
//! validation, checkpoint and a CSV row per epoch.

use std::io::Write as _;
use std::path::Path;
use std::time::Instant;

use candle_core::Tensor;
use candle_nn::VarMap;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use super::checkpoints::{State, save_epoch};
use super::{TrainArgs, TrainError, io_err};
use crate::model::adam::Adam;
use crate::model::checkpoint::ValMetrics;

/// A step whose loss is NaN or infinite is skipped; more than this many in
/// one epoch means training diverged, and it stops (the last checkpoint stays).
pub(super) const MAX_SKIPPED: usize = 20;

/// Running means of an epoch's loss terms, by name.
pub(super) struct Terms {
    names: &'static [&'static str],
    sums: Vec<f64>,
    steps: usize,
}

impl Terms {
    fn new(names: &'static [&'static str]) -> Terms {
        Terms { names, sums: vec![0.0; names.len()], steps: 0 }
    }

    fn add(&mut self, values: &[f32]) {
        for (s, v) in self.sums.iter_mut().zip(values) {
            *s += *v as f64;
        }
        self.steps += 1;
    }

    /// Mean of the term called `name` over the steps taken (0 before any).
    pub fn mean(&self, name: &str) -> f64 {
        let i = self.names.iter().position(|n| *n == name).expect("a term of this network");
        self.sums[i] / self.steps.max(1) as f64
    }

    fn means(&self) -> impl Iterator<Item = f64> + '_ {
        self.names.iter().map(|n| self.mean(n))
    }

    fn describe(&self, values: &[f32]) -> String {
        self.names.iter().zip(values).map(|(n, v)| format!("{n} {v}")).collect::<Vec<_>>().join(", ")
    }
}

/// An epoch's validation, as the loop needs it.
pub(super) struct Validation {
    /// Ranks checkpoints; lower is better.
    pub score: f32,
    pub metrics: ValMetrics,
    /// Values of [`Trainee::VAL_COLUMNS`], in order.
    pub columns: Vec<f64>,
    /// The end of the epoch's log line, e.g. "val MPE 1.60 cm, …".
    pub summary: String,
}

/// What a network supplies to the loop.
pub(super) trait Trainee {
    /// File stem of its weights (`nemf`, `gmp`).
    const STEM: &'static str;
    /// Progress-bar and log prefix.
    const LABEL: &'static str;
    /// Multiplier of the per-epoch shuffling seed (distinct per network).
    const SEED_SALT: u64;
    /// Names of the loss terms a step reports; the first is the total.
    const TERMS: &'static [&'static str];
    /// CSV columns of [`Validation::columns`].
    const VAL_COLUMNS: &'static [&'static str];
    type Meta: Serialize;

    /// Training windows per epoch.
    fn windows(&self) -> usize;
    /// The loss of one batch of windows `idx` at fractional epoch
    /// `progress`: the total to back-propagate and the terms' values.
    fn loss(&self, idx: &[usize], progress: f64, rng: &mut ChaCha8Rng) -> Result<(Tensor, Vec<f32>), TrainError>;
    /// Validation after epoch `epoch` (0-based) with the epoch's training terms.
    fn validate(&self, epoch: usize, train: &Terms) -> Result<Validation, TrainError>;
    /// The description saved beside the weights after `epochs` epochs.
    fn meta(&self, epochs: usize, val: ValMetrics) -> Self::Meta;
    /// Progress-bar message every few steps.
    fn progress(&self, terms: &Terms) -> String {
        format!("loss {:.4}", terms.mean(Self::TERMS[0]))
    }
}

/// Trains `t` epoch by epoch until the configured epoch count (or this run's
/// `run_epochs`), checkpointing after every epoch.
pub(super) fn run<T: Trainee>(t: &T, args: &TrainArgs, varmap: &VarMap, opt: &mut Adam, state: &mut State) -> Result<(), TrainError> {
    let cfg = &args.config;
    let csv = args.out.join("log.csv");
    let header =
        ["epoch", "step"].iter().chain(T::TERMS).chain(T::VAL_COLUMNS).chain(&["windows_per_s", "epoch_s", "skipped"]).copied().collect::<Vec<_>>().join(",");
    let n = t.windows();
    let per_epoch = n.div_ceil(cfg.batch);
    let mut ran = 0;
    while state.epoch < cfg.epochs && args.run_epochs.is_none_or(|r| ran < r) {
        let epoch = state.epoch;
        let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed.wrapping_mul(T::SEED_SALT).wrapping_add(epoch as u64));
        let mut order: Vec<usize> = (0..n).collect();
        order.shuffle(&mut rng);
        let pb = bar(per_epoch, &format!("{} {epoch}", T::LABEL));
        let t0 = Instant::now();
        let mut terms = Terms::new(T::TERMS);
        let mut skipped = 0usize;
        for (bi, idx) in order.chunks(cfg.batch).enumerate() {
            let progress = epoch as f64 + bi as f64 / per_epoch as f64;
            let (total, values) = t.loss(idx, progress, &mut rng)?;
            if !values[0].is_finite() {
                skipped += 1;
                pb.println(format!("warning: non-finite loss at epoch {epoch} batch {bi}: step skipped ({})", terms.describe(&values)));
                if skipped > MAX_SKIPPED {
                    return Err(TrainError::Diverged { epoch, skipped });
                }
                continue;
            }
            opt.apply(&total.backward()?)?;
            state.step += 1;
            terms.add(&values);
            pb.inc(1);
            if bi % 10 == 0 {
                pb.set_message(t.progress(&terms));
            }
        }
        pb.finish_and_clear();
        let train_s = t0.elapsed().as_secs_f64();
        let val = t.validate(epoch, &terms)?;
        let epoch_s = t0.elapsed().as_secs_f64();
        let wps = n as f64 / train_s;
        state.epoch += 1;
        let improved = state.best.is_none_or(|b| val.score < b);
        if improved {
            state.best = Some(val.score);
        }
        let meta = t.meta(state.epoch, val.metrics);
        let dir = save_epoch(&args.out, T::STEM, varmap, opt, &meta, state, improved)?;
        let mut row = vec![state.epoch.to_string(), state.step.to_string()];
        row.extend(terms.means().chain(val.columns.iter().copied()).chain([wps, epoch_s]).map(cell));
        row.push(skipped.to_string());
        append_csv(&csv, &header, &row.join(","))?;
        eprintln!(
            "{} {} done in {epoch_s:.0}s ({wps:.1} windows/s): train {:.4}, {}{} → {}",
            T::LABEL,
            state.epoch,
            terms.mean(T::TERMS[0]),
            val.summary,
            if improved { " (best)" } else { "" },
            dir.display()
        );
        ran += 1;
    }
    Ok(())
}

/// A CSV number: five decimals, or three significant digits in exponent
/// form for small values such as the KL weight.
fn cell(v: f64) -> String {
    if v != 0.0 && v.abs() < 1e-3 { format!("{v:.3e}") } else { format!("{v:.5}") }
}

fn append_csv(path: &Path, header: &str, row: &str) -> Result<(), TrainError> {
    let new = !path.exists();
    let mut f = std::fs::OpenOptions::new().create(true).append(true).open(path).map_err(io_err(path, "open the log"))?;
    if new {
        writeln!(f, "{header}").map_err(io_err(path, "write the log"))?;
    }
    writeln!(f, "{row}").map_err(io_err(path, "write the log"))
}

pub(super) fn bar(n: usize, what: &str) -> indicatif::ProgressBar {
    let b = indicatif::ProgressBar::new(n as u64);
    b.set_style(
        indicatif::ProgressStyle::with_template(&format!("{what} {{bar:30}} {{pos}}/{{len}} [{{elapsed}}<{{eta}}] {{msg}}"))
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    b
}
