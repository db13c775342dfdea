//! How well motion survives the trip onto the prior's skeleton and back, and
//! how in-betweening does on foreign rigs: real clips rebuilt as Mixamo-, CMU-,
//! SMPL-like and unlabelled rigs ([`crate::rig::synth`]), and put onto the
//! skeletons of characters the caller gives (a Mixamo character's glTF),
//! measured per style or character.

use std::path::PathBuf;
use std::sync::atomic::AtomicBool;

use serde::Serialize;

use crate::edit::baselines::slerp_inbetween;
use crate::edit::inbetween::{InbetweenConfig, Key};
use crate::eval::metrics::{FootConfig, foot_skating, units_to_cm};
use crate::model::prior::Prior;
use crate::motion::skeleton::Motion;
use crate::rig::synth::{self, Style};
use crate::rig::{JointMap, Rig};

/// One style's numbers (the `--json` rows of `nemf eval retarget`).
#[derive(Clone, Debug, Default, Serialize)]
pub struct StyleRow {
    pub style: String,
    pub preset: Option<String>,
    pub clips: usize,
    /// Mapped joints' world positions after onto-the-prior-and-back (cm).
    pub roundtrip_cm_mean: f32,
    pub roundtrip_cm_max: f32,
    /// The clip on the prior's skeleton against the original training-rig
    /// clip it was made from, floor offset removed (cm, mapped joints).
    pub onto_prior_cm_mean: f32,
    /// In-betweening (keys every 20 frames over 121), when asked for.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub inbetween: Option<InbetweenRow>,
}

#[derive(Clone, Debug, Default, Serialize)]
pub struct InbetweenRow {
    pub clips: usize,
    /// Largest world position error at the keys over every joint (cm).
    pub key_err_cm_max: f32,
    /// Foot skating (cm/frame) and mean per-joint position error against
    /// the clip (cm) over the in-between frames: NeMF, SLERP, ground truth.
    pub fs_nemf: f32,
    pub fs_slerp: f32,
    pub fs_gt: f32,
    pub pos_err_nemf_cm: f32,
    pub pos_err_slerp_cm: f32,
    /// Files where NeMF skates less than SLERP, and where its position error is no worse.
    pub fs_wins: usize,
    pub pos_wins: usize,
    /// The files where NeMF skates more than SLERP, with both numbers and the data's.
    pub fs_losses: Vec<FsLoss>,
}

#[derive(Clone, Debug, Default, Serialize)]
pub struct FsLoss {
    pub file: String,
    pub fs_nemf: f32,
    pub fs_slerp: f32,
    pub fs_gt: f32,
}

#[derive(Debug, thiserror::Error)]
pub enum RetargetEvalError {
    #[error("{0}: {1}")]
    Clip(String, String),
    #[error("no clip in the data is on the prior's skeleton with at least 121 frames")]
    NoClips,
}

/// Mean per-joint world distance (cm) between two clips over frames `range`.
fn pos_err(a: &Motion, b: &Motion, cm: f32) -> f32 {
    let (wa, wb) = (a.fk(), b.fk());
    let n = wa.positions.len().min(wb.positions.len());
    (0..n).map(|i| (wa.positions[i] - wb.positions[i]).length()).sum::<f32>() / n.max(1) as f32 * cm
}

/// Where the clips are put for one row.
enum Target<'a> {
    /// The training rig itself.
    Native,
    Synth(Style),
    /// A character's skeleton (its name, a clip on it): the clips are
    /// retargeted onto it ([`crate::edit::foreign::onto`]).
    Character(&'a str, &'a Motion),
}

/// `characters`: more rows, one per (name, clip on that character's rig).
pub fn evaluate(
    prior: &Prior,
    files: &[PathBuf],
    characters: &[(String, Motion)],
    with_inbetween: bool,
    cfg: &InbetweenConfig,
) -> Result<Vec<StyleRow>, RetargetEvalError> {
    let mut clips = vec![];
    for f in files {
        let m = crate::io::load_motion(f, None).map_err(|e| RetargetEvalError::Clip(f.display().to_string(), e.to_string()))?;
        if m.skeleton.same_topology(&prior.meta.skeleton) && m.frames() >= 121 {
            clips.push((f.display().to_string(), m.resample(prior.meta.fps)));
        }
    }
    if clips.is_empty() {
        return Err(RetargetEvalError::NoClips);
    }
    let mut rows = vec![];
    // The training rig itself first (no retargeting): the in-between numbers
    // of the other rows are to be read against it.
    let targets = std::iter::once(Target::Native).chain(Style::ALL.map(Target::Synth)).chain(characters.iter().map(|(n, c)| Target::Character(n, c)));
    for target in targets {
        let label = match &target {
            Target::Native => "native".to_string(),
            Target::Synth(s) => s.name().to_string(),
            Target::Character(n, _) => n.to_string(),
        };
        let mut row = StyleRow { style: label.clone(), ..Default::default() };
        let mut ib = InbetweenRow::default();
        let (mut rt_sum, mut rt_n, mut op_sum) = (0f64, 0usize, 0f64);
        for (name, m) in &clips {
            let m = m.slice(0, 121);
            let err = |e: String| RetargetEvalError::Clip(name.clone(), format!("{label}: {e}"));
            let f = match &target {
                Target::Native => m.clone(),
                Target::Synth(s) => synth::foreign(&m, *s),
                Target::Character(_, c) => crate::edit::foreign::onto(prior, &m, c, None).map_err(|e| err(e.to_string()))?,
            };
            let map = JointMap::resolve(&f.skeleton, None).map_err(|e| err(e.to_string()))?;
            row.preset = map.preset.clone();
            let rig = Rig::new(&f, map.clone(), &prior.meta.skeleton).map_err(|e| err(e.to_string()))?;
            let cm = units_to_cm(&f);
            let on = rig.to_prior(&f);
            let back = rig.to_user(&on, &f);
            let (wb, wf) = (back.fk(), f.fk());
            let mapped: Vec<usize> = map.roles.values().copied().collect();
            for fr in 0..f.frames() {
                for &j in &mapped {
                    let e = (wb.frame_positions(fr)[j] - wf.frame_positions(fr)[j]).length() * cm;
                    rt_sum += e as f64;
                    rt_n += 1;
                    row.roundtrip_cm_max = row.roundtrip_cm_max.max(e);
                }
            }
            let (wo, wm) = (on.fk(), m.fk());
            let dy = wo.frame_positions(0)[1].y - wm.frame_positions(0)[1].y;
            let mut s = 0f64;
            for fr in 0..m.frames() {
                for j in 1..m.joints() {
                    s += (wo.frame_positions(fr)[j] - wm.frame_positions(fr)[j] - glam::Vec3::Y * dy).length() as f64;
                }
            }
            op_sum += s / (m.frames() * (m.joints() - 1)) as f64;
            row.clips += 1;
            if with_inbetween {
                let keys: Vec<Key> = (0..=120).step_by(20).map(Key::full).collect();
                let r = crate::edit::tasks::inbetween(prior, &f, None, &keys, cfg, &AtomicBool::new(false), &mut |_| {}).map_err(|e| err(e.to_string()))?;
                let feet = FootConfig::detect(&[&f], glam::Vec3::Y);
                let out = r.splice(&f, 0);
                let slerp = slerp_inbetween(&f, &(0..=120).step_by(20).collect::<Vec<_>>()).map_err(|e| err(e.to_string()))?;
                let w = out.fk();
                let wf = f.fk();
                for k in (0..=120).step_by(20) {
                    for j in 0..f.joints() {
                        ib.key_err_cm_max = ib.key_err_cm_max.max((w.frame_positions(k)[j] - wf.frame_positions(k)[j]).length() * cm);
                    }
                }
                let (fs_n, fs_s) = (foot_skating(&out, &feet, cm), foot_skating(&slerp, &feet, cm));
                let (pe_n, pe_s) = (pos_err(&out, &f, cm), pos_err(&slerp, &f, cm));
                ib.fs_nemf += fs_n;
                ib.fs_slerp += fs_s;
                let fs_gt = foot_skating(&f, &feet, cm);
                ib.fs_gt += fs_gt;
                if fs_n >= fs_s {
                    ib.fs_losses.push(FsLoss { file: name.clone(), fs_nemf: fs_n, fs_slerp: fs_s, fs_gt });
                }
                ib.pos_err_nemf_cm += pe_n;
                ib.pos_err_slerp_cm += pe_s;
                ib.fs_wins += usize::from(fs_n < fs_s);
                ib.pos_wins += usize::from(pe_n <= pe_s);
                ib.clips += 1;
            }
        }
        row.roundtrip_cm_mean = (rt_sum / rt_n.max(1) as f64) as f32;
        row.onto_prior_cm_mean = (op_sum / row.clips.max(1) as f64) as f32;
        if with_inbetween {
            let n = ib.clips.max(1) as f32;
            ib.fs_nemf /= n;
            ib.fs_slerp /= n;
            ib.fs_gt /= n;
            ib.pos_err_nemf_cm /= n;
            ib.pos_err_slerp_cm /= n;
            row.inbetween = Some(ib);
        }
        rows.push(row);
    }
    Ok(rows)
}
