//! `nemf`: the command-line front end. Thin: parsing and printing only.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use nemf::motion::{Motion, bvh, rotation::EulerOrder};

#[derive(Parser)]
#[command(name = "nemf", version, about = "NeMF Studio: motion editing with a neural motion prior")]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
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
    /// Benchmarks: `load --data DIR` or `fk`.
    Bench {
        #[command(subcommand)]
        what: BenchCmd,
    },
}

#[derive(Subcommand)]
enum BenchCmd {
    /// Load time of a BVH folder, cold (parsing) and through the cache.
    Load {
        #[arg(long)]
        data: PathBuf,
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

/// Indices of joints that have channels (End Sites are never joints here).
fn channel_joints(m: &Motion) -> Vec<usize> {
    (0..m.joints()).filter(|&j| !m.skeleton.joints[j].channels.is_empty()).collect()
}

fn run(cli: Cli) -> Result<(), CliError> {
    match cli.cmd {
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
            let m = load(&input)?;
            let m = match fps {
                Some(f) => m.resample(f),
                None => m,
            };
            let ext = output.extension().map(|e| e.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
            match ext.as_str() {
                "bvh" => bvh::save(&m, &output, order).map_err(|e| CliError(format!("{}:0: cannot write: {e}", output.display())))?,
                _ => return Err(CliError(format!("{}:0: unsupported output format '.{ext}' (use .bvh)", output.display()))),
            }
        }
        Cmd::Bench { what } => match what {
            BenchCmd::Load { data } => {
                let r = nemf::eval::bench::load(&data)?;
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
