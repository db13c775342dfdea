//! The command line as clap types: one struct per subcommand, fixed choices
//! as `ValueEnum`s, so parsing (and its errors) is clap's job, not ours.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand, ValueEnum};

mod measure;
pub use measure::{BenchCmd, EvalCmd, EvalInbetweenArgs, EvalRetargetArgs, EvalSampleArgs};

pub use nemf::edit::sample::SampleFrom;
pub use nemf::eval::tasks::Mode;
pub use nemf::model::nemf::Preset;
pub use nemf::model::train::Stem;

#[derive(Parser)]
#[command(name = "nemf", version, about = "NeMF Studio: motion editing with a neural motion prior")]
pub struct Cli {
    #[command(subcommand)]
    pub cmd: Option<Cmd>,
    /// Which animation of a glTF or FBX file to read (its name, or its index
    /// from 0; default: the first), for every motion file the command reads.
    /// `nemf info FILE` lists them. BVH files are one clip and ignore it.
    #[arg(long, global = true, value_name = "NAME|INDEX")]
    pub animation: Option<String>,
}

#[derive(Subcommand)]
pub enum Cmd {
    /// Joint count, frame count, frame rate and joint names of a motion file (BVH, glTF .gltf/.glb, FBX), and its animations.
    Info(FileArgs),
    /// World joint positions of every frame of a motion file (BVH, glTF, FBX), in the file's units.
    Fk(FileArgs),
    /// Rewrite a motion file (BVH, glTF, FBX) as BVH or glTF (by OUTPUT's extension), optionally resampled or with another Euler order.
    Convert(ConvertArgs),
    /// Train the generative NeMF (resumable; checkpoints in OUT).
    Train(TrainArgs),
    /// Train the global motion predictor (resumable; checkpoints in OUT).
    TrainGmp(TrainArgs),
    /// Train the key encoder that starts in-betweening near the answer (resumable; checkpoints in OUT).
    TrainKeys(TrainArgs),
    /// Train the motion feature extractor used by FID and Diversity.
    TrainFid(TrainFidArgs),
    /// Fit the distribution random codes are drawn from to a model's codes of real motions.
    FitLatent(FitLatentArgs),
    /// Copy a checkpoint's weights (as f16) into the shipped assets folder.
    Export(ExportArgs),
    /// Evaluate the prior: `recon`, `inbetween`, `sample`, `retarget`, `precision` (each `--data DIR`).
    Eval {
        #[command(subcommand)]
        what: EvalCmd,
    },
    /// Which joint of FILE plays which role of the prior's skeleton (presets, automatic matcher, --map overrides).
    Map(MapArgs),
    /// Put IN's motion onto TARGET's skeleton (any two mapped humanoid rigs).
    Retarget(RetargetArgs),
    /// Mirror IN left for right on its own skeleton (any mapped humanoid rig).
    Mirror(MirrorArgs),
    /// Fill the frames between keys with the prior (keys are frames of IN).
    Inbetween(InbetweenArgs),
    /// The fewest key frames of IN from which in-betweening gives IN back within a tolerance (mocap to keys).
    Keys(KeysArgs),
    /// Walk IN's motion along a new floor path (PATH.json: [[x, z], ...] in IN's units).
    Renavigate(RenavigateArgs),
    /// Blend two clips in latent space (α for z_l, --alpha-g for z_g).
    Blend(BlendArgs),
    /// A's local motion (z_l) with B's root orientation (z_g).
    Swap(SwapArgs),
    /// Decode a random latent code into a new motion.
    Sample(SampleArgs),
    /// Single-motion NeMF: overfit one clip, report errors at 30/60/120/240 fps.
    Fit(FitArgs),
    /// Draw frames of a motion to PNG offscreen (same renderer as the studio).
    Render(RenderArgs),
    /// Open the studio (also what `nemf` with no arguments does).
    Studio {
        /// A BVH, glTF, FBX or project (.nemf.json) file to open.
        file: Option<PathBuf>,
    },
    /// Benchmarks: `tto` and `renav` (the editing loop), `load`, `train-step`, `roundtrip`, `render`, `fk`.
    Bench {
        #[command(subcommand)]
        what: BenchCmd,
    },
}

#[derive(Args)]
pub struct FileArgs {
    pub file: PathBuf,
    #[arg(long)]
    pub json: bool,
}

/// The six Euler orders a BVH rotation channel triple can have.
#[derive(Clone, Copy, ValueEnum)]
#[allow(clippy::upper_case_acronyms)]
pub enum Order {
    #[value(name = "XYZ")]
    XYZ,
    #[value(name = "XZY")]
    XZY,
    #[value(name = "YXZ")]
    YXZ,
    #[value(name = "YZX")]
    YZX,
    #[value(name = "ZXY")]
    ZXY,
    #[value(name = "ZYX")]
    ZYX,
}

impl Order {
    pub fn euler(self) -> nemf::motion::rotation::EulerOrder {
        let name = match self {
            Order::XYZ => "XYZ",
            Order::XZY => "XZY",
            Order::YXZ => "YXZ",
            Order::YZX => "YZX",
            Order::ZXY => "ZXY",
            Order::ZYX => "ZYX",
        };
        nemf::motion::rotation::EulerOrder::parse(name).expect("a permutation of XYZ")
    }
}

#[derive(Args)]
pub struct ConvertArgs {
    pub input: PathBuf,
    pub output: PathBuf,
    #[arg(long)]
    pub fps: Option<f32>,
    /// Rotation channel order for every joint, e.g. ZXY.
    #[arg(long, ignore_case = true)]
    pub order: Option<Order>,
}

#[derive(Args)]
pub struct TrainArgs {
    #[arg(long)]
    pub data: PathBuf,
    #[arg(long)]
    pub out: PathBuf,
    /// JSON training config (see `TrainConfig`); defaults otherwise.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Continue from OUT/latest.
    #[arg(long)]
    pub resume: bool,
    /// Start from these weights when not resuming (e.g. assets/nemf.safetensors).
    #[arg(long)]
    pub init: Option<PathBuf>,
    /// Stop after this many epochs in this run.
    #[arg(long)]
    pub epochs: Option<usize>,
    /// Train on at most this many windows (quick runs).
    #[arg(long)]
    pub max_windows: Option<usize>,
    /// train-gmp: also train on this prior's reconstructions (e.g. assets).
    #[arg(long)]
    pub decoded_from: Option<PathBuf>,
}

#[derive(Args)]
pub struct TrainFidArgs {
    #[arg(long)]
    pub data: PathBuf,
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long, default_value_t = 8)]
    pub epochs: usize,
    #[arg(long)]
    pub max_windows: Option<usize>,
}

#[derive(Args)]
pub struct FitLatentArgs {
    /// Clips whose training split (validation clips are left out) gives the codes.
    #[arg(long)]
    pub data: PathBuf,
    /// The model folder; the fit is written beside its weights.
    #[arg(long, default_value = "assets")]
    pub model: PathBuf,
    /// Kernel width h (a training code plus h·L·ε); 0 fits one Gaussian instead.
    #[arg(long, default_value_t = 0.1)]
    pub bandwidth: f64,
}

#[derive(Args)]
pub struct ExportArgs {
    /// Checkpoint folder, e.g. runs/nemf/best.
    pub ckpt: PathBuf,
    /// Which weights the checkpoint holds.
    #[arg(long, value_enum, default_value_t = Stem::Nemf)]
    pub which: Stem,
    #[arg(long, default_value = "assets")]
    pub assets: PathBuf,
}

#[derive(Args)]
pub struct MapArgs {
    pub file: PathBuf,
    /// Roles that replace the detected ones: {"roles": {"hand_l": "MyLeftHand", ...}} (null removes one).
    #[arg(long)]
    pub map: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
}

#[derive(Args)]
pub struct MirrorArgs {
    pub input: PathBuf,
    #[arg(long)]
    pub out: PathBuf,
    /// Joint map of IN (see `nemf map`).
    #[arg(long)]
    pub map: Option<PathBuf>,
    /// The model whose skeleton gives a foreign rig its symmetric reference pose.
    #[arg(long)]
    pub model: Option<PathBuf>,
}

#[derive(Args)]
pub struct RetargetArgs {
    pub input: PathBuf,
    /// A BVH, glTF or FBX file whose skeleton the motion is put onto (its first frame gives the joints without a role).
    #[arg(long)]
    pub onto: PathBuf,
    #[arg(long)]
    pub out: PathBuf,
    /// Joint map of IN (see `nemf map`).
    #[arg(long)]
    pub map: Option<PathBuf>,
    /// Joint map of TARGET.
    #[arg(long)]
    pub onto_map: Option<PathBuf>,
    #[arg(long)]
    pub model: Option<PathBuf>,
}

/// Where an in-between's solve starts and how long it runs (`inbetween`
/// and `eval inbetween`).
#[derive(Args, Clone, Copy)]
pub struct SolveArgs {
    /// Iterations of the solve (default: 100 from the key encoder's start, 600 from SLERP's).
    #[arg(long)]
    pub iters: Option<usize>,
    /// Where the solve starts: the learned key encoder (`learned`; the full
    /// schedule from SLERP where the model has none) or the SLERP's code (`slerp`).
    #[arg(long, value_enum, default_value_t = nemf::edit::inbetween::Start::Learned)]
    pub start: nemf::edit::inbetween::Start,
    /// Iterations of the second stage that fits the keyed root positions
    /// through the global motion predictor (0: off; default 6 after the key
    /// encoder's start, 20 after SLERP's).
    #[arg(long)]
    pub root_iters: Option<usize>,
    /// The root stage takes the predictor's gradient at every N-th
    /// iteration and holds its term linear between (1: exact at each;
    /// default 2).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=1000))]
    pub root_gradient_every: Option<u32>,
}

#[derive(Args)]
pub struct InbetweenArgs {
    pub input: PathBuf,
    /// Comma-separated key frames (whole poses), e.g. 0,20,40: the short
    /// form of --constraints' keys.
    #[arg(long)]
    pub keys: Option<String>,
    /// A JSON file of keys (whole or partial: `{"frame": 60, "joints":
    /// ["Hand_R"]}`), pins (`{"joint", "from", "to", "position": [x, y, z]}`
    /// or `"path"`: one position a frame) and contacts (`{"joint", "from",
    /// "to"}`), in IN's frames, joint names and units.
    #[arg(long)]
    pub constraints: Option<PathBuf>,
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long, default_value_t = 30.0)]
    pub fps: f32,
    /// Also write K−1 alternatives (OUT.alt1.bvh, ...), ranked by energy.
    #[arg(long, default_value_t = 1)]
    pub alternatives: usize,
    #[command(flatten)]
    pub solve: SolveArgs,
    /// Leave the feet as the prior decodes them: no stance-foot pins, no
    /// lift of a foot dragged along the floor (for comparison).
    #[arg(long)]
    pub no_foot_cleanup: bool,
    /// Leave the root path as the predictor and the key correction make it
    /// (no re-timing by the stance foot; for comparison).
    #[arg(long)]
    pub no_plant_root: bool,
    /// Solve keys that walk backwards as they are (not played backwards,
    /// where they are a forward walk; for comparison).
    #[arg(long)]
    pub no_reverse_backward: bool,
    /// Joint map of IN when its skeleton is not the prior's (see `nemf map`).
    #[arg(long)]
    pub map: Option<PathBuf>,
    #[arg(long)]
    pub model: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
}

#[derive(Args)]
pub struct KeysArgs {
    pub input: PathBuf,
    /// Mean joint position error allowed, in centimetres (the clip's units converted).
    #[arg(long, default_value_t = 2.0)]
    pub tolerance: f32,
    /// Longest gap between two keys, in frames (default and at most: one model window).
    #[arg(long)]
    pub max_gap: Option<usize>,
    /// Joint map of IN when its skeleton is not the prior's (see `nemf map`).
    #[arg(long)]
    pub map: Option<PathBuf>,
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Print `{"keys": [frames], "mean_err_cm", "max_err_cm"}`.
    #[arg(long)]
    pub json: bool,
}

#[derive(Args)]
pub struct RenavigateArgs {
    pub input: PathBuf,
    #[arg(long)]
    pub path: PathBuf,
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long, default_value_t = 30.0)]
    pub fps: f32,
    /// Adam iterations (lr halved at 70 % and 90 %, as the studio).
    #[arg(long, default_value_t = nemf::edit::renav::RENAV_ITERS)]
    pub iters: usize,
    /// Leave the feet as the prior decodes them (no stance pins, no lifts).
    #[arg(long)]
    pub no_foot_cleanup: bool,
    /// Seconds over which the root's drift off the path is smoothed before
    /// it is taken out after the solve (the stepping sway stays); 0 keeps
    /// the solve's root as it is.
    #[arg(long, default_value_t = nemf::edit::renav::PATH_FOLLOW_S)]
    pub follow: f32,
    /// Joint map of IN when its skeleton is not the prior's.
    #[arg(long)]
    pub map: Option<PathBuf>,
    #[arg(long)]
    pub model: Option<PathBuf>,
}

#[derive(Args)]
pub struct BlendArgs {
    pub a: PathBuf,
    pub b: PathBuf,
    #[arg(long, default_value_t = 0.5)]
    pub alpha: f32,
    #[arg(long)]
    pub alpha_g: Option<f32>,
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long, default_value_t = 30.0)]
    pub fps: f32,
    /// Joint maps of A and B when not on the prior's skeleton (the result is on A's).
    #[arg(long)]
    pub map: Option<PathBuf>,
    #[arg(long)]
    pub map_b: Option<PathBuf>,
    #[arg(long)]
    pub model: Option<PathBuf>,
}

#[derive(Args)]
pub struct SwapArgs {
    pub a: PathBuf,
    pub b: PathBuf,
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long, default_value_t = 30.0)]
    pub fps: f32,
    /// Joint maps of A and B when not on the prior's skeleton (the result is on A's).
    #[arg(long)]
    pub map: Option<PathBuf>,
    #[arg(long)]
    pub map_b: Option<PathBuf>,
    #[arg(long)]
    pub model: Option<PathBuf>,
}

#[derive(Args)]
pub struct SampleArgs {
    #[arg(long)]
    pub out: PathBuf,
    /// Codes from the Gaussian fitted to real motions (`data`) or from N(0, I) (`prior`).
    #[arg(long, value_enum, default_value_t = SampleFrom::Data)]
    pub from: SampleFrom,
    /// Duration in frames at --fps.
    #[arg(long, default_value_t = 120)]
    pub frames: usize,
    #[arg(long, default_value_t = 30.0)]
    pub fps: f32,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Put the sample onto this file's skeleton (BVH, glTF or FBX).
    #[arg(long)]
    pub onto: Option<PathBuf>,
    /// Joint map of the --onto file.
    #[arg(long)]
    pub onto_map: Option<PathBuf>,
    #[arg(long)]
    pub model: Option<PathBuf>,
}

#[derive(Args)]
pub struct FitArgs {
    pub clip: PathBuf,
    #[arg(long)]
    pub iters: Option<usize>,
    #[arg(long, default_value_t = 5e-4)]
    pub lr: f64,
    /// Use only the first N frames.
    #[arg(long)]
    pub frames: Option<usize>,
    #[arg(long)]
    pub json: bool,
}

#[derive(Args)]
pub struct RenderArgs {
    /// BVH, glTF or FBX motion.
    pub input: PathBuf,
    #[arg(long)]
    pub out: PathBuf,
    /// Frame to draw (0-based).
    #[arg(long, default_value_t = 0)]
    pub frame: usize,
    /// A grid of frames (every --every frames) instead of one.
    #[arg(long)]
    pub sheet: bool,
    /// All sampled frames in one picture, seen from the side (paper-style onion skin).
    #[arg(long)]
    pub onion: bool,
    #[arg(long, default_value_t = 10)]
    pub every: usize,
    /// Tiles per row of --sheet.
    #[arg(long, default_value_t = 6)]
    pub columns: usize,
    /// A second motion (e.g. ground truth) drawn in blue beside IN in orange.
    #[arg(long)]
    pub compare: Option<PathBuf>,
    /// Draw the bones alone (default: the character's skinned mesh, or for
    /// a rig without one a body generated from its bones).
    #[arg(long)]
    pub bones: bool,
    /// Image size; for --sheet the size of one tile.
    #[arg(long)]
    pub width: Option<u32>,
    #[arg(long)]
    pub height: Option<u32>,
    #[arg(long)]
    pub json: bool,
}
