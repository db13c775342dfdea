//! `nemf`: the command-line front end. Thin: parsing and printing only.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// mimalloc reuses freed tensor buffers; glibc returned them to the OS and
/// page-faulted them back in on every op, which dominated training time.
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;
use nemf::motion::{Motion, bvh, rotation::EulerOrder};

#[derive(Parser)]
#[command(name = "nemf", version, about = "NeMF Studio: motion editing with a neural motion prior")]
struct Cli {
    #[command(subcommand)]
    cmd: Option<Cmd>,
}

#[derive(Subcommand)]
enum Cmd {
    /// Joint count, frame count, frame rate and joint names of a BVH file.
    Info {
        file: PathBuf,
        #[arg(long)]
        json: bool,
    },
    /// World joint positions of every frame, in the file's units.
    Fk {
        file: PathBuf,
        #[arg(long)]
        json: bool,
    },
    /// Rewrite a BVH file, optionally resampled or with another Euler order.
    Convert {
        input: PathBuf,
        output: PathBuf,
        #[arg(long)]
        fps: Option<f32>,
        /// Rotation channel order for every joint, e.g. ZXY.
        #[arg(long)]
        order: Option<String>,
    },
    /// Train the generative NeMF (resumable; checkpoints in OUT).
    Train(TrainCli),
    /// Train the global motion predictor (resumable; checkpoints in OUT).
    TrainGmp(TrainCli),
    /// Train the motion feature extractor used by FID and Diversity.
    TrainFid {
        #[arg(long)]
        data: PathBuf,
        #[arg(long)]
        out: PathBuf,
        #[arg(long, default_value_t = 8)]
        epochs: usize,
        #[arg(long)]
        max_windows: Option<usize>,
    },
    /// Copy a checkpoint's weights (as f16) into the shipped assets folder.
    Export {
        /// Checkpoint folder, e.g. runs/nemf/best.
        ckpt: PathBuf,
        /// `nemf` or `gmp`.
        #[arg(long, default_value = "nemf")]
        which: String,
        #[arg(long, default_value = "assets")]
        assets: PathBuf,
    },
    /// Evaluate the prior: `recon --data DIR`.
    Eval {
        #[command(subcommand)]
        what: EvalCmd,
    },
    /// Fill the frames between keys with the prior (keys are frames of IN).
    Inbetween {
        input: PathBuf,
        /// Comma-separated key frames, e.g. 0,20,40.
        #[arg(long)]
        keys: String,
        #[arg(long)]
        out: PathBuf,
        #[arg(long, default_value_t = 30.0)]
        fps: f32,
        /// Also write K−1 alternatives (OUT.alt1.bvh, ...), ranked by energy.
        #[arg(long, default_value_t = 1)]
        alternatives: usize,
        #[arg(long, default_value_t = 600)]
        iters: usize,
        /// Iterations of the second stage that fits the keyed root positions
        /// through the global motion predictor (0: off).
        #[arg(long, default_value_t = 100)]
        root_iters: usize,
        /// Pin planted feet with two-bone IK after solving.
        #[arg(long)]
        foot_cleanup: bool,
        #[arg(long)]
        model: Option<PathBuf>,
        #[arg(long)]
        json: bool,
    },
    /// Walk IN's motion along a new floor path (PATH.json: [[x, z], ...] in IN's units).
    Renavigate {
        input: PathBuf,
        #[arg(long)]
        path: PathBuf,
        #[arg(long)]
        out: PathBuf,
        #[arg(long, default_value_t = 30.0)]
        fps: f32,
        #[arg(long, default_value_t = 600)]
        iters: usize,
        #[arg(long)]
        model: Option<PathBuf>,
    },
    /// Blend two clips in latent space (α for z_l, --alpha-g for z_g).
    Blend {
        a: PathBuf,
        b: PathBuf,
        #[arg(long, default_value_t = 0.5)]
        alpha: f32,
        #[arg(long)]
        alpha_g: Option<f32>,
        #[arg(long)]
        out: PathBuf,
        #[arg(long, default_value_t = 30.0)]
        fps: f32,
        #[arg(long)]
        model: Option<PathBuf>,
    },
    /// A's local motion (z_l) with B's root orientation (z_g).
    Swap {
        a: PathBuf,
        b: PathBuf,
        #[arg(long)]
        out: PathBuf,
        #[arg(long, default_value_t = 30.0)]
        fps: f32,
        #[arg(long)]
        model: Option<PathBuf>,
    },
    /// Decode a random latent code into a new motion.
    Sample {
        #[arg(long)]
        out: PathBuf,
        /// Duration in frames at --fps.
        #[arg(long, default_value_t = 120)]
        frames: usize,
        #[arg(long, default_value_t = 30.0)]
        fps: f32,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        #[arg(long)]
        model: Option<PathBuf>,
    },
    /// Single-motion NeMF: overfit one clip, report errors at 30/60/120/240 fps.
    Fit {
        clip: PathBuf,
        #[arg(long)]
        iters: Option<usize>,
        #[arg(long, default_value_t = 5e-4)]
        lr: f64,
        /// Use only the first N frames.
        #[arg(long)]
        frames: Option<usize>,
        #[arg(long)]
        json: bool,
    },
    /// Draw frames of a motion to PNG offscreen (same renderer as the studio).
    Render(RenderCli),
    /// Open the studio (also what `nemf` with no arguments does).
    Studio {
        /// A BVH, glTF or project (.nemf.json) file to open.
        file: Option<PathBuf>,
    },
    /// Benchmarks: `load --data DIR` or `fk`.
    Bench {
        #[command(subcommand)]
        what: BenchCmd,
    },
}

#[derive(Subcommand)]
enum EvalCmd {
    /// In-betweening benchmark (FID, FS) of NeMF against SLERP (and inertialization in clip mode).
    Inbetween {
        #[arg(long)]
        data: PathBuf,
        /// `keyframe` (a key every GAP frames) or `clip` (GAP frames missing in the middle).
        #[arg(long, default_value = "keyframe")]
        mode: String,
        /// Comma-separated gaps in frames at the model's rate (default 5,10,15,20 or 10,20,30).
        #[arg(long)]
        gaps: Option<String>,
        /// At most this many 128-frame windows, taken round-robin over the clips.
        #[arg(long, default_value_t = 32)]
        max_windows: usize,
        #[arg(long, default_value_t = 600)]
        iters: usize,
        #[arg(long, default_value_t = 100)]
        root_iters: usize,
        #[arg(long)]
        model: Option<PathBuf>,
        /// Feature extractor (default: the shipped assets/fid.*).
        #[arg(long)]
        fid: Option<PathBuf>,
        #[arg(long)]
        json: bool,
    },
    /// FID / Diversity / FS of N random samples from the prior.
    Sample {
        #[arg(long, default_value_t = 400)]
        n: usize,
        #[arg(long, default_value_t = 128)]
        frames: usize,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Compare with the windows of these clips instead of the shipped training statistics.
        #[arg(long)]
        data: Option<PathBuf>,
        #[arg(long)]
        model: Option<PathBuf>,
        #[arg(long)]
        fid: Option<PathBuf>,
        #[arg(long)]
        json: bool,
    },
    /// Encode and decode every 128-frame window of every clip in DIR.
    Recon {
        #[arg(long)]
        data: PathBuf,
        #[arg(long)]
        model: Option<PathBuf>,
        #[arg(long)]
        json: bool,
    },
}

#[derive(clap::Args)]
struct RenderCli {
    /// BVH or glTF motion.
    input: PathBuf,
    #[arg(long)]
    out: PathBuf,
    /// Frame to draw (0-based).
    #[arg(long, default_value_t = 0)]
    frame: usize,
    /// A grid of frames (every --every frames) instead of one.
    #[arg(long)]
    sheet: bool,
    /// All sampled frames in one picture, seen from the side (paper-style onion skin).
    #[arg(long)]
    onion: bool,
    #[arg(long, default_value_t = 10)]
    every: usize,
    /// Tiles per row of --sheet.
    #[arg(long, default_value_t = 6)]
    columns: usize,
    /// A second motion (e.g. ground truth) drawn in blue beside IN in orange.
    #[arg(long)]
    compare: Option<PathBuf>,
    /// Image size; for --sheet the size of one tile.
    #[arg(long)]
    width: Option<u32>,
    #[arg(long)]
    height: Option<u32>,
    #[arg(long)]
    json: bool,
}

#[derive(clap::Args)]
struct TrainCli {
    #[arg(long)]
    data: PathBuf,
    #[arg(long)]
    out: PathBuf,
    /// JSON training config (see `TrainConfig`); defaults otherwise.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Continue from OUT/latest.
    #[arg(long)]
    resume: bool,
    /// Start from these weights when not resuming (e.g. assets/nemf.safetensors).
    #[arg(long)]
    init: Option<PathBuf>,
    /// Stop after this many epochs in this run.
    #[arg(long)]
    epochs: Option<usize>,
    /// Train on at most this many windows (quick runs).
    #[arg(long)]
    max_windows: Option<usize>,
    /// train-gmp: also train on this prior's reconstructions (e.g. assets).
    #[arg(long)]
    decoded_from: Option<PathBuf>,
}

impl TrainCli {
    fn args(self) -> Result<nemf::model::train::TrainArgs, CliError> {
        let mut config = nemf::model::train::TrainConfig::load(self.config.as_deref())?;
        if self.max_windows.is_some() {
            config.max_windows = self.max_windows;
        }
        if self.decoded_from.is_some() {
            config.gmp_decoded_from = self.decoded_from;
        }
        Ok(nemf::model::train::TrainArgs { data: self.data, out: self.out, config, resume: self.resume, init: self.init, run_epochs: self.epochs })
    }
}

#[derive(Subcommand)]
enum BenchCmd {
    /// Load time of a BVH folder, cold (parsing) and through the cache.
    Load {
        #[arg(long)]
        data: PathBuf,
    },
    /// Time the parts of one training step.
    TrainStep {
        #[arg(long)]
        data: PathBuf,
        #[arg(long, default_value_t = 16)]
        batch: usize,
        #[arg(long, default_value_t = 32)]
        frames: usize,
        #[arg(long, default_value = "cpu")]
        preset: String,
    },
    /// Test-time optimisation speed with the shipped model.
    Tto {
        #[arg(long)]
        model: Option<PathBuf>,
        #[arg(long)]
        json: bool,
    },
    /// BVH import → export → import over a folder: worst world-position error.
    Roundtrip {
        #[arg(long)]
        data: PathBuf,
    },
    /// Offscreen render time of a frame (default 1280×720) of a synthetic walk, with readback.
    Render {
        #[arg(long, default_value_t = 1280)]
        width: u32,
        #[arg(long, default_value_t = 720)]
        height: u32,
        #[arg(long, default_value_t = 20)]
        frames: usize,
    },
    /// Forward kinematics of a long 22-joint clip.
    Fk {
        #[arg(long, default_value_t = 10_000)]
        frames: usize,
        #[arg(long, default_value_t = 22)]
        joints: usize,
    },
}

/// An error printed as `error: FILE:LINE: reason`, exit code 2.
struct CliError(String);

impl<E: std::fmt::Display> From<E> for CliError {
    fn from(e: E) -> Self {
        CliError(e.to_string())
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(CliError(msg)) => {
            let one_line = msg.replace('\n', " ");
            eprintln!("error: {one_line}");
            ExitCode::from(2)
        }
    }
}

fn load(path: &Path) -> Result<Motion, CliError> {
    Ok(bvh::load(path)?)
}

fn check_fps(fps: f32) -> Result<(), CliError> {
    if fps.is_finite() && fps > 0.0 && fps <= 10_000.0 { Ok(()) } else { Err(CliError(format!("--fps: {fps} is not a frame rate in (0, 10000]"))) }
}

/// The shipped model unless `--model` names another.
fn load_prior(path: Option<&Path>) -> Result<nemf::model::prior::Prior, CliError> {
    let p = match path {
        Some(p) => nemf::model::prior::Prior::load(p),
        None => nemf::model::prior::Prior::load_default(),
    };
    p.map_err(|e| CliError(e.to_string()))
}

/// The shipped feature extractor unless `--fid` names another.
fn load_fid(path: Option<&Path>) -> Result<nemf::eval::fid::Extractor, CliError> {
    let e = match path {
        Some(p) => nemf::eval::fid::Extractor::load(p),
        None => nemf::eval::fid::Extractor::load_default(),
    };
    e.map_err(|e| CliError(e.to_string()))
}

/// Indices of joints that have channels (End Sites are never joints here).
fn channel_joints(m: &Motion) -> Vec<usize> {
    (0..m.joints()).filter(|&j| !m.skeleton.joints[j].channels.is_empty()).collect()
}

fn run(cli: Cli) -> Result<(), CliError> {
    let Some(cmd) = cli.cmd else {
        return nemf::app::run_studio(None).map_err(|e| CliError(e.to_string()));
    };
    match cmd {
        Cmd::Studio { file } => nemf::app::run_studio(file).map_err(|e| CliError(e.to_string()))?,
        Cmd::Render(r) => render(r)?,
        Cmd::TrainFid { data, out, epochs, max_windows } => {
            let m = nemf::eval::fid::train(&nemf::eval::fid::FidTrainArgs { data, out: out.clone(), epochs, seed: 0, max_windows })?;
            println!("feature extractor: best epoch {} (val loss {:.4}), {} reference windows → {}", m.epoch, m.val_loss, m.reference_windows, out.display());
        }
        Cmd::Info { file, json } => {
            let m = load(&file)?;
            let idx = channel_joints(&m);
            let names: Vec<&str> = idx.iter().map(|&j| m.skeleton.joints[j].name.as_str()).collect();
            if json {
                let v = serde_json::json!({"joints": idx.len(), "frames": m.frames(), "fps": m.fps, "names": names});
                println!("{v}");
            } else {
                println!("{}: {} joints, {} frames at {} fps ({:.2} s)", file.display(), idx.len(), m.frames(), m.fps, m.frames() as f32 / m.fps);
                println!("joints: {}", names.join(", "));
            }
        }
        Cmd::Fk { file, json } => {
            let m = load(&file)?;
            let idx = channel_joints(&m);
            let w = m.fk();
            let out = std::io::stdout();
            let mut o = std::io::BufWriter::new(out.lock());
            let names: Vec<&str> = idx.iter().map(|&j| m.skeleton.joints[j].name.as_str()).collect();
            if json {
                write!(o, "{{\"names\":{},\"fps\":{},\"positions\":[", serde_json::to_string(&names)?, serde_json::to_string(&m.fps)?)?;
                for f in 0..m.frames() {
                    if f > 0 {
                        o.write_all(b",")?;
                    }
                    o.write_all(b"[")?;
                    let p = w.frame_positions(f);
                    for (k, &j) in idx.iter().enumerate() {
                        let s = if k > 0 { "," } else { "" };
                        write!(o, "{s}[{},{},{}]", num(p[j].x), num(p[j].y), num(p[j].z))?;
                    }
                    o.write_all(b"]")?;
                }
                writeln!(o, "]}}")?;
            } else {
                for f in 0..m.frames() {
                    let p = w.frame_positions(f);
                    let row: Vec<String> = idx.iter().map(|&j| format!("{:.4} {:.4} {:.4}", p[j].x, p[j].y, p[j].z)).collect();
                    writeln!(o, "{}", row.join("  "))?;
                }
            }
        }
        Cmd::Convert { input, output, fps, order } => {
            let order = match order {
                Some(s) => Some(EulerOrder::parse(&s).ok_or_else(|| CliError(format!("--order: '{s}' is not one of {}", EulerOrder::ALL.join(", "))))?),
                None => None,
            };
            if let Some(f) = fps {
                if !(f.is_finite() && f > 0.0 && f <= 10_000.0) {
                    return Err(CliError(format!("--fps: {f} is not a frame rate in (0, 10000]")));
                }
            }
            let in_ext = input.extension().map(|e| e.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
            let m = if in_ext == "glb" || in_ext == "gltf" {
                nemf::io::gltf::load(&input, fps.unwrap_or(30.0))?
            } else {
                load(&input)?
            };
            let m = match fps {
                Some(f) => m.resample(f),
                None => m,
            };
            let ext = output.extension().map(|e| e.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
            match ext.as_str() {
                "bvh" => bvh::save(&m, &output, order).map_err(|e| CliError(format!("{}:0: cannot write: {e}", output.display())))?,
                "glb" => nemf::io::gltf::save_glb(&m, nemf::eval::metrics::units_to_cm(&m), &output).map_err(|e| CliError(format!("{}:0: {e}", input.display())))?,
                _ => return Err(CliError(format!("{}:0: unsupported output format '.{ext}' (use .bvh or .glb)", output.display()))),
            }
        }
        Cmd::Train(t) => nemf::model::train::train(t.args()?).map_err(|e| CliError(format!("{e:#}")))?,
        Cmd::TrainGmp(t) => nemf::model::train::train_gmp(t.args()?).map_err(|e| CliError(format!("{e:#}")))?,
        Cmd::Export { ckpt, which, assets } => {
            nemf::model::train::export(&ckpt, &assets, &which).map_err(|e| CliError(format!("{e:#}")))?;
            eprintln!("exported {} from {} to {}", which, ckpt.display(), assets.display());
        }
        Cmd::Eval { what: EvalCmd::Recon { data, model, json } } => {
            let prior = load_prior(model.as_deref())?;
            let r = nemf::eval::recon::run(&prior, &data, !json)?;
            if json {
                println!("{}", serde_json::to_string(&r)?);
            } else {
                println!(
                    "{} clips, {} windows: MRE {:.2}°, MPE {:.2} cm, MOE {:.2}°, MTE {:.2} cm, FDE {:.2} cm",
                    r.clips, r.windows, r.mre_deg, r.mpe_cm, r.moe_deg, r.mte_cm, r.fde_cm
                );
            }
        }
        Cmd::Eval { what: EvalCmd::Inbetween { data, mode, gaps, max_windows, iters, root_iters, model, fid, json } } => {
            use nemf::eval::tasks::{self, Mode};
            let mode = match mode.as_str() {
                "keyframe" => Mode::Keyframe,
                "clip" => Mode::Clip,
                other => return Err(CliError(format!("--mode: '{other}' is not keyframe or clip"))),
            };
            let gaps = match gaps {
                Some(g) => g.split(',').map(|v| v.trim().parse::<usize>().map_err(|_| CliError(format!("--gaps: '{v}' is not a frame count")))).collect::<Result<Vec<_>, _>>()?,
                None if mode == Mode::Keyframe => vec![5, 10, 15, 20],
                None => vec![10, 20, 30],
            };
            if gaps.is_empty() || max_windows == 0 {
                return Err(CliError("--gaps and --max-windows must not be empty or zero".into()));
            }
            let prior = load_prior(model.as_deref())?;
            let ex = load_fid(fid.as_deref())?;
            let r = tasks::inbetween(&prior, &ex, &data, &tasks::InbetweenArgs { mode, gaps, max_windows, iters, root_iters }, !json)?;
            if json {
                println!("{}", serde_json::to_string(&r)?);
            } else {
                println!("{} in-betweening, {} windows", r.mode, r.rows.first().map_or(0, |r| r.windows));
                println!("{:<16} {:>4} {:>9} {:>9} {:>10}", "method", "gap", "FID", "FS cm/f", "key err °");
                for row in &r.rows {
                    let k = row.key_err_deg.map_or(String::new(), |k| format!("{k:.2e}"));
                    println!("{:<16} {:>4} {:>9.4} {:>9.4} {:>10}", row.method, row.gap, row.fid, row.fs, k);
                }
                for (g, fs) in &r.fs_ground_truth {
                    println!("{:<16} {:>4} {:>9} {:>9.4}", "ground truth", g, "-", fs);
                }
            }
        }
        Cmd::Eval { what: EvalCmd::Sample { n, frames, seed, data, model, fid, json } } => {
            if n < 2 || frames < nemf::eval::fid::WINDOW {
                return Err(CliError(format!("--n must be ≥ 2 and --frames ≥ {}", nemf::eval::fid::WINDOW)));
            }
            let prior = load_prior(model.as_deref())?;
            let ex = load_fid(fid.as_deref())?;
            let r = nemf::eval::tasks::sample(&prior, &ex, n, frames, seed, data.as_deref(), !json)?;
            if json {
                println!("{}", serde_json::to_string(&r)?);
            } else {
                println!("{} samples of {} frames: FID {:.4}, Diversity {:.4}, FS {:.4} cm/frame (reference: {})", r.n, r.frames, r.fid, r.diversity, r.fs, r.reference);
            }
        }
        Cmd::Inbetween { input, keys, out, fps, alternatives, iters, root_iters, foot_cleanup, model, json } => {
            check_fps(fps)?;
            let keys: Vec<usize> = keys
                .split(',')
                .map(|k| k.trim().parse::<usize>().map_err(|_| CliError(format!("--keys: '{k}' is not a frame number"))))
                .collect::<Result<_, _>>()?;
            let m = load(&input)?;
            let prior = load_prior(model.as_deref())?;
            let keys: Vec<nemf::edit::inbetween::Key> = keys.into_iter().map(nemf::edit::inbetween::Key::full).collect();
            let cfg = nemf::edit::inbetween::InbetweenConfig {
                fps,
                alternatives: alternatives.max(1),
                tto: nemf::edit::tto::TtoConfig { iters, ..Default::default() },
                root_iters,
                ..Default::default()
            };
            let cancel = std::sync::atomic::AtomicBool::new(false);
            let r = nemf::edit::inbetween::inbetween(&prior, &m, &keys, &cfg, &cancel, &mut |_| {})
                .map_err(|e| CliError(format!("{}:0: {e}", input.display())))?;
            let mut rows = vec![];
            let cm = nemf::eval::metrics::units_to_cm(&m);
            let feet = nemf::eval::metrics::FootConfig::detect(&[&m], glam::Vec3::Y);
            for (i, s) in r.solutions.iter().enumerate() {
                let path = if i == 0 { out.clone() } else { out.with_extension(format!("alt{i}.bvh")) };
                let spliced = r.splice(&m, i);
                let fs_raw = nemf::eval::metrics::foot_skating(&s.span, &feet, cm);
                let (result, fs) = if foot_cleanup {
                    let cleaned = nemf::edit::footlock::clean(&spliced, &feet, cm, &Default::default());
                    let span = cleaned.slice(r.first * spliced.frames() / m.frames().max(1), cleaned.frames().min((r.last + 1) * spliced.frames() / m.frames().max(1)));
                    let fs = nemf::eval::metrics::foot_skating(&span, &feet, cm);
                    (cleaned, fs)
                } else {
                    (spliced, fs_raw)
                };
                bvh::save(&result, &path, None).map_err(|e| CliError(format!("{}:0: cannot write: {e}", path.display())))?;
                rows.push(serde_json::json!({"file": path.display().to_string(), "energy": s.energy,
                    "key_err_deg_raw": s.key_err_deg_raw, "key_err_deg": s.key_err_deg,
                    "key_err_root_raw": s.key_err_root_raw, "key_err_root": s.key_err_root,
                    "fs_cm": fs_raw, "fs_cm_cleaned": if foot_cleanup { Some(fs) } else { None }}));
            }
            if json {
                println!("{}", serde_json::json!({ "solutions": rows }));
            } else {
                for r in rows {
                    println!("{r}");
                }
            }
        }
        Cmd::Renavigate { input, path, out, fps, iters, model } => {
            check_fps(fps)?;
            let text = std::fs::read_to_string(&path).map_err(|e| CliError(format!("{}:0: cannot read: {e}", path.display())))?;
            let pts: Vec<[f32; 2]> = serde_json::from_str(&text).map_err(|e| CliError(format!("{}:{}: expected [[x, z], ...]: {e}", path.display(), e.line())))?;
            let m = load(&input)?;
            let prior = load_prior(model.as_deref())?;
            let cfg = nemf::edit::renav::RenavConfig { fps, tto: nemf::edit::tto::TtoConfig { iters, ..Default::default() }, ..Default::default() };
            let r = nemf::edit::renav::renavigate(&prior, &m, &pts, &cfg, &std::sync::atomic::AtomicBool::new(false), &mut |_| {})
                .map_err(|e| CliError(format!("{}:0: {e}", path.display())))?;
            bvh::save(&r.motion, &out, None).map_err(|e| CliError(format!("{}:0: cannot write: {e}", out.display())))?;
            let v = serde_json::json!({"file": out.display().to_string(), "energy": r.energy, "iters": r.iters, "path_err": r.path_err});
            println!("{v}");
        }
        Cmd::Blend { a, b, alpha, alpha_g, out, fps, model } => {
            check_fps(fps)?;
            let (ma, mb) = (load(&a)?, load(&b)?);
            let prior = load_prior(model.as_deref())?;
            let m = nemf::edit::blend::blend(&prior, &ma, &mb, alpha, alpha_g.unwrap_or(alpha), fps).map_err(|e| CliError(format!("{}:0: {e}", b.display())))?;
            bvh::save(&m, &out, None).map_err(|e| CliError(format!("{}:0: cannot write: {e}", out.display())))?;
        }
        Cmd::Swap { a, b, out, fps, model } => {
            check_fps(fps)?;
            let (ma, mb) = (load(&a)?, load(&b)?);
            let prior = load_prior(model.as_deref())?;
            let m = nemf::edit::blend::swap(&prior, &ma, &mb, fps).map_err(|e| CliError(format!("{}:0: {e}", b.display())))?;
            bvh::save(&m, &out, None).map_err(|e| CliError(format!("{}:0: cannot write: {e}", out.display())))?;
        }
        Cmd::Sample { out, frames, fps, seed, model } => {
            if frames == 0 || !(fps.is_finite() && fps > 0.0) {
                return Err(CliError("--frames and --fps must be positive".into()));
            }
            let prior = load_prior(model.as_deref())?;
            let m = nemf::edit::sample::sample(&prior, frames, fps, seed).map_err(|e| CliError(format!("{}:0: {e}", prior.path.display())))?;
            bvh::save(&m, &out, None).map_err(|e| CliError(format!("{}:0: cannot write: {e}", out.display())))?;
            eprintln!("wrote {} ({} frames at {} fps)", out.display(), m.frames(), m.fps);
        }
        Cmd::Fit { clip, iters, lr, frames, json } => {
            let m = load(&clip)?;
            let m = match frames {
                Some(n) if n < m.frames() => m.slice(0, n),
                _ => m,
            };
            let cfg = nemf::model::fit::FitConfig { iters, lr, ..Default::default() };
            let r = nemf::model::fit::fit(&m, &cfg).map_err(|e| CliError(format!("{}:0: {e}", clip.display())))?;
            if json {
                println!("{}", serde_json::to_string(&r)?);
            } else {
                println!("fitted {} frames in {} iterations ({:.1} s), final loss {:.5}", r.frames, r.iters, r.seconds, r.final_loss);
                println!("{:>6} {:>7} {:>9} {:>9} {:>9}", "fps", "frames", "MRE °", "MPE cm", "MOE °");
                for row in &r.rows {
                    println!("{:>6} {:>7} {:>9.3} {:>9.3} {:>9.3}", row.fps, row.frames, row.mre_deg, row.mpe_cm, row.moe_deg);
                }
            }
        }
        Cmd::Bench { what } => match what {
            BenchCmd::Load { data } => {
                let r = nemf::eval::bench::load(&data)?;
                println!("{}", serde_json::to_string(&r)?);
            }
            BenchCmd::TrainStep { data, batch, frames, preset } => {
                let r = nemf::model::train::profile_step(&data, batch, frames, &preset).map_err(|e| CliError(format!("{e:#}")))?;
                println!("{r}");
            }
            BenchCmd::Tto { model, json } => {
                let prior = load_prior(model.as_deref())?;
                let r = nemf::eval::bench::tto(&prior)?;
                if json {
                    println!("{}", serde_json::to_string(&r)?);
                } else {
                    println!("{r:?}");
                }
            }
            BenchCmd::Roundtrip { data } => {
                let r = nemf::eval::bench::roundtrip(&data)?;
                println!("{}", serde_json::to_string(&r)?);
            }
            BenchCmd::Render { width, height, frames } => {
                let r = nemf::eval::bench::render(width, height, frames.max(1))?;
                println!("{}", serde_json::to_string(&r)?);
            }
            BenchCmd::Fk { frames, joints } => {
                let r = nemf::eval::bench::fk(frames, joints, 21);
                println!("{}", serde_json::to_string(&r)?);
            }
        },
    }
    Ok(())
}

/// JSON number for a finite f32 (shortest round-trip form).
fn num(v: f32) -> String {
    if v.is_finite() { format!("{v}") } else { "null".into() }
}

fn render(r: RenderCli) -> Result<(), CliError> {
    use nemf::render::sheet::{self, Offscreen, Posed};
    let main = nemf::io::load_motion(&r.input, 30.0).map_err(CliError)?;
    if main.frames() == 0 {
        return Err(CliError(format!("{}:0: the motion has no frames", r.input.display())));
    }
    let compare = match &r.compare {
        Some(p) => {
            let c = nemf::io::load_motion(p, main.fps).map_err(CliError)?;
            if c.frames() == 0 {
                return Err(CliError(format!("{}:0: the motion has no frames", p.display())));
            }
            Some(c)
        }
        None => None,
    };
    if r.sheet && r.onion {
        return Err(CliError("--sheet and --onion: choose one".into()));
    }
    if r.every == 0 {
        return Err(CliError("--every: must be at least 1".into()));
    }
    let multi = r.sheet || r.onion;
    if !multi && r.frame >= main.frames() {
        return Err(CliError(format!("--frame: {} is outside the clip (0..{})", r.frame, main.frames() - 1)));
    }
    let (w, h) = match (r.width, r.height, r.sheet) {
        (Some(w), Some(h), _) => (w, h),
        (Some(w), None, _) => (w, (w * 9 / 16).max(1)),
        (None, Some(h), _) => ((h * 16 / 9).max(1), h),
        (None, None, true) => (320, 320),
        (None, None, false) => (1280, 720),
    };
    let t0 = std::time::Instant::now();
    let mut off = Offscreen::new()?;
    let setup_ms = t0.elapsed().as_secs_f64() * 1e3;
    let posed = Posed::new(&main);
    let posed_cmp = compare.as_ref().map(Posed::new);
    let frames: Vec<usize> = (0..main.frames()).step_by(r.every).collect();
    let t1 = std::time::Instant::now();
    let img = if r.sheet {
        sheet::contact_sheet(&mut off, &posed, posed_cmp.as_ref(), &frames, (w, h), r.columns)?
    } else if r.onion {
        let scene = sheet::onion_scene(&posed, posed_cmp.as_ref(), &frames, w as f32 / h as f32);
        off.render(&scene, w, h)?
    } else {
        let scene = sheet::frame_scene(&posed, posed_cmp.as_ref(), r.frame, w as f32 / h as f32);
        off.render(&scene, w, h)?
    };
    let render_ms = t1.elapsed().as_secs_f64() * 1e3;
    let png = sheet::encode_png(&img)?;
    nemf::io::atomic_write(&r.out, &png).map_err(|e| CliError(format!("{}:0: {e}", r.out.display())))?;
    if r.json {
        println!("{}", serde_json::json!({"out": r.out, "width": img.width(), "height": img.height(), "adapter": off.gpu.adapter, "setup_ms": setup_ms, "render_ms": render_ms}));
    } else {
        println!("wrote {} ({}×{}) on {} in {render_ms:.0} ms (+{setup_ms:.0} ms device setup)", r.out.display(), img.width(), img.height(), off.gpu.adapter);
    }
    Ok(())
}
