//! The arguments of the measuring subcommands: `eval …` (the prior and
//! its tasks on a data folder) and `bench …` (speed).

use super::*;

#[derive(Subcommand)]
pub enum EvalCmd {
    /// In-betweening benchmark (FID, FS) of NeMF against SLERP (and inertialization in clip mode).
    Inbetween(EvalInbetweenArgs),
    /// FID / Diversity / FS of N random samples from the prior.
    Sample(EvalSampleArgs),
    /// Retargeting round trips and in-betweening on foreign rigs made from DIR's clips (one per style).
    Retarget(EvalRetargetArgs),
    /// Root-path and rotation differences between the default (bf16) and the f32 decode of DIR's windows.
    Precision {
        #[arg(long)]
        data: PathBuf,
        #[arg(long)]
        model: Option<PathBuf>,
        /// Decode at this rate.
        #[arg(long, default_value_t = 30.0)]
        fps: f32,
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

#[derive(Args)]
pub struct EvalRetargetArgs {
    #[arg(long)]
    pub data: PathBuf,
    /// Clips to use (evenly spaced over DIR's sorted files).
    #[arg(long, default_value_t = 20)]
    pub clips: usize,
    /// Also in-between each foreign clip with keys every 20 frames over 121 frames, against SLERP.
    #[arg(long)]
    pub inbetween: bool,
    /// Measure the in-betweens without the foot cleanup (`inbetween --no-foot-cleanup`; for comparison).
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
    /// Also put the clips onto this character's skeleton (a BVH, glTF or FBX of any mapped rig; repeatable): one more row each
    #[arg(long)]
    pub onto: Vec<PathBuf>,
    #[arg(long)]
    pub model: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
}

#[derive(Args)]
pub struct EvalInbetweenArgs {
    #[arg(long)]
    pub data: PathBuf,
    /// `keyframe` (a key every GAP frames) or `clip` (GAP frames missing in the middle).
    #[arg(long, value_enum, default_value_t = Mode::Keyframe)]
    pub mode: Mode,
    /// Comma-separated gaps in frames at the model's rate (default 5,10,15,20 or 10,20,30).
    #[arg(long)]
    pub gaps: Option<String>,
    /// At most this many 128-frame windows, taken round-robin over the clips.
    #[arg(long, default_value_t = 32)]
    pub max_windows: usize,
    #[command(flatten)]
    pub solve: SolveArgs,
    /// Leave the root path as the predictor and the key correction make it
    /// (no re-timing by the stance foot; for comparison).
    #[arg(long)]
    pub no_plant_root: bool,
    /// Solve keys that walk backwards as they are (not played backwards,
    /// where they are a forward walk; for comparison).
    #[arg(long)]
    pub no_reverse_backward: bool,
    /// NeMF's in-betweens without the foot cleanup (for comparison).
    #[arg(long)]
    pub no_foot_cleanup: bool,
    /// Long mode: in-between spans of this many frames (at the model's rate)
    /// instead of one 128-frame window, and report the seams between windows.
    #[arg(long)]
    pub span: Option<usize>,
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Feature extractor (default: the shipped assets/fid.*).
    #[arg(long)]
    pub fid: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
}

#[derive(Args)]
pub struct EvalSampleArgs {
    #[arg(long, default_value_t = 400)]
    pub n: usize,
    /// Codes from the Gaussian fitted to real motions (`data`) or from N(0, I) (`prior`).
    #[arg(long, value_enum, default_value_t = SampleFrom::Data)]
    pub from: SampleFrom,
    #[arg(long, default_value_t = 128)]
    pub frames: usize,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Compare with the windows of these clips instead of the shipped training statistics.
    #[arg(long)]
    pub data: Option<PathBuf>,
    #[arg(long)]
    pub model: Option<PathBuf>,
    #[arg(long)]
    pub fid: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
}

#[derive(Subcommand)]
pub enum BenchCmd {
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
        #[arg(long, value_enum, default_value_t = Preset::Cpu)]
        preset: Preset,
    },
    /// Test-time optimisation speed with the shipped model.
    Tto {
        /// Shot length in frames (30 fps); longer than 128 spans several model windows.
        #[arg(long, default_value_t = 128)]
        frames: usize,
        #[arg(long)]
        model: Option<PathBuf>,
        #[arg(long)]
        json: bool,
    },
    /// Re-navigation speed with the shipped model (a drawn path → converged motion).
    Renav {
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
        /// Also write the timed character (the dense generated body on its
        /// clip) as a .glb, to time the studio with it (View → Mesh / Bones).
        #[arg(long)]
        save_character: Option<PathBuf>,
    },
    /// Forward kinematics of a long 22-joint clip.
    Fk {
        #[arg(long, default_value_t = 10_000)]
        frames: usize,
        #[arg(long, default_value_t = 22)]
        joints: usize,
    },
}
