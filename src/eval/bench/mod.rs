//! Benchmarks behind `nemf bench`: numbers for closing notes, not tests.

use std::path::Path;
use std::time::Instant;

use glam::{Quat, Vec3};

use crate::motion::dataset::{self, CACHE_NAME};
use crate::motion::skeleton::{Joint, Motion, Skeleton};

mod render;
pub use render::{RenderBench, render, timed_character};

#[derive(Debug, serde::Serialize)]
pub struct LoadBench {
    pub clips: usize,
    pub frames: usize,
    pub failed: usize,
    pub cold_s: f64,
    pub cached_s: f64,
}

/// Loads `dir` once without the cache (parsing every file) and once with it.
pub fn load(dir: &Path) -> Result<LoadBench, dataset::DatasetError> {
    let _ = std::fs::remove_file(dir.join(CACHE_NAME));
    let t = Instant::now();
    let set = dataset::load_dir(dir, true)?;
    let cold_s = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let again = dataset::load_dir(dir, false)?;
    let cached_s = t.elapsed().as_secs_f64();
    if !again.from_cache {
        eprintln!("warning: second load did not come from the cache");
    }
    Ok(LoadBench { clips: set.motions.len(), frames: set.motions.iter().map(|m| m.frames()).sum(), failed: set.failed.len(), cold_s, cached_s })
}

/// A humanoid-sized chain (22 joints) with `frames` frames of varied rotations.
pub fn synthetic_clip(frames: usize, joints: usize) -> Motion {
    let joints_v: Vec<Joint> = (0..joints)
        .map(|j| Joint { name: format!("j{j}"), parent: if j == 0 { None } else { Some((j - 1) / 2) }, offset: Vec3::new(0.0, 10.0, 1.0), channels: vec![] })
        .collect();
    let mut rotations = Vec::with_capacity(frames * joints);
    let mut translations = Vec::with_capacity(frames * joints);
    for f in 0..frames {
        for (j, joint) in joints_v.iter().enumerate() {
            let a = (f * 7 + j * 13) as f32 * 0.01;
            rotations.push(Quat::from_euler(glam::EulerRot::ZXY, a.sin(), a.cos() * 0.5, a * 0.1));
            translations.push(if j == 0 { Vec3::new(f as f32 * 0.1, 90.0, 0.0) } else { joint.offset });
        }
    }
    Motion { skeleton: Skeleton { joints: joints_v, end_sites: vec![] }, fps: 30.0, rotations, translations }
}

#[derive(Debug, serde::Serialize)]
pub struct FkBench {
    pub frames: usize,
    pub joints: usize,
    pub ms_median: f64,
    pub ms_min: f64,
}

pub fn fk(frames: usize, joints: usize, reps: usize) -> FkBench {
    let m = synthetic_clip(frames, joints);
    let mut times: Vec<f64> = (0..reps.max(1))
        .map(|_| {
            let t = Instant::now();
            let w = m.fk();
            std::hint::black_box(&w);
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    times.sort_by(|a, b| a.total_cmp(b));
    FkBench { frames, joints, ms_median: times[times.len() / 2], ms_min: times[0] }
}

#[derive(Debug, serde::Serialize)]
pub struct RoundtripBench {
    pub files: usize,
    pub failed: usize,
    pub frames: usize,
    /// Worst world-position error over every joint and frame, file units.
    pub max_error: f32,
    pub worst_file: String,
    pub seconds: f64,
}

/// Import → export (original channel orders) → import for every file.
pub fn roundtrip(dir: &Path) -> Result<RoundtripBench, dataset::DatasetError> {
    let files = dataset::list_bvh(dir)?;
    let t = Instant::now();
    let mut r = RoundtripBench { files: files.len(), failed: 0, frames: 0, max_error: 0.0, worst_file: String::new(), seconds: 0.0 };
    for f in &files {
        let Ok(m) = crate::motion::bvh::load(f) else {
            r.failed += 1;
            continue;
        };
        let back = match crate::motion::bvh::parse(&crate::motion::bvh::write(&m, None)) {
            Ok(b) => b,
            Err(_) => {
                r.failed += 1;
                continue;
            }
        };
        let (a, b) = (m.fk(), back.fk());
        let e = a.positions.iter().zip(&b.positions).map(|(p, q)| (*p - *q).length()).fold(0.0, f32::max);
        r.frames += m.frames();
        if e > r.max_error {
            r.max_error = e;
            r.worst_file = f.display().to_string();
        }
    }
    r.seconds = t.elapsed().as_secs_f64();
    Ok(r)
}

#[derive(Debug, serde::Serialize)]
pub struct TtoBench {
    /// The kernels' vector path that ran (`NEMF_SIMD`).
    pub simd: crate::model::kernels::simd::Simd,
    /// Where the studio's solves started: the key encoder or SLERP (no encoder).
    pub start: &'static str,
    /// From the key release to the main answer solved, corrected and
    /// spliced (the studio shows it then; its alternatives follow).
    pub first_answer_ms: f64,
    /// Length of the shot (`--frames`).
    pub frames: usize,
    pub first_result_ms: f64,
    pub iters_600_ms: f64,
    pub ms_per_iter: f64,
    pub decode_2400_frames_ms: f64,
    /// What the studio runs when a key is released, start to finish: the
    /// main answer and then its two alternatives (one job), every
    /// stage, each answer decoded, corrected and spliced at the playback rate (30 fps).
    pub converged_ms: f64,
    /// Its stages in order; a stage lasts from its first report to the
    /// next stage's (an answer's decode and correction count in its last stage).
    pub stages: Vec<StageTime>,
    /// Model windows covering the keys.
    pub windows: usize,
    /// The same solve after one key in the middle changes its pose: only the
    /// windows holding that key are solved again, a one-window shot from the
    /// codes of the answer it changes (the worker's warm start).
    pub edit_converged_ms: f64,
    pub edit_windows_solved: usize,
}

/// Distinct windows named in stage names ("…, window 2/3 (…)"); 1 when none is.
fn stage_windows(stages: &[StageTime]) -> usize {
    let mut seen: Vec<&str> = stages.iter().filter_map(|s| s.name.split(", window ").nth(1)).map(|w| w.split(' ').next().unwrap_or("")).collect();
    seen.sort_unstable();
    seen.dedup();
    seen.len().max(usize::from(!stages.is_empty()))
}

#[derive(Debug, serde::Serialize)]
pub struct StageTime {
    /// e.g. "main solve (answer 1/3)".
    pub name: String,
    pub iterations: usize,
    pub ms: f64,
}

/// Times the stages of a task from its progress reports. Answers may run at
/// once, so reports interleave: a stage lasts from its first report to the
/// first report of the same answer's next stage; an answer's last stage to
/// its own last report, or to the end for the last stage to report (so an
/// answer's decode and correction count there when it finishes last).
struct StageClock {
    start: Instant,
    /// (stage, first report, last report), ms, in the order first seen.
    seen: Vec<(crate::edit::tto::Stage, f64, f64)>,
}

type StageKey = (&'static str, usize, Option<crate::edit::tto::WindowMark>);

fn stage_key(s: &crate::edit::tto::Stage) -> StageKey {
    (s.name, s.answer, s.window)
}

impl StageClock {
    fn new() -> StageClock {
        StageClock { start: Instant::now(), seen: Vec::new() }
    }

    fn report(&mut self, s: &crate::edit::tto::Stage) {
        let now = self.start.elapsed().as_secs_f64() * 1e3;
        match self.seen.iter_mut().find(|(l, _, _)| stage_key(l) == stage_key(s)) {
            Some(e) => e.2 = now,
            None => self.seen.push((*s, now, now)),
        }
    }

    fn first_report_ms(&self) -> Option<f64> {
        self.seen.first().map(|(_, t, _)| *t)
    }

    /// Total ms and the stages, named "main solve (answer 1/3)" where a task has several answers.
    fn finish(self) -> (f64, Vec<StageTime>) {
        let total = self.start.elapsed().as_secs_f64() * 1e3;
        let last_to_report = self.seen.iter().enumerate().max_by(|a, b| a.1.2.total_cmp(&b.1.2)).map(|(k, _)| k);
        let stages = (0..self.seen.len())
            .map(|k| {
                let (s, start, last) = self.seen[k];
                let next_of_answer = self.seen[k + 1..].iter().find(|(n, _, _)| (n.answer, n.window) == (s.answer, s.window)).map(|n| n.1);
                let end = match next_of_answer {
                    Some(e) => e,
                    None if Some(k) == last_to_report => total,
                    None => last,
                };
                let mut name = if s.answers > 1 { format!("{} (answer {}/{})", s.name, s.answer + 1, s.answers) } else { s.name.to_string() };
                if let Some(w) = s.window {
                    name.push_str(&format!(", window {}/{} (frames {}–{})", w.index + 1, w.count, w.first, w.last));
                }
                StageTime { name, iterations: s.iters, ms: end - start }
            })
            .collect();
        (total, stages)
    }
}

/// The studio's solve on key release (see `app::studio::jobs`): timed per stage.
fn converged(
    prior: &crate::model::prior::Prior,
    clip: &crate::motion::Motion,
    keys: &[crate::edit::inbetween::Key],
    cache: Option<std::sync::Arc<std::sync::Mutex<crate::edit::inbetween::WindowCache>>>,
    warm: Option<crate::edit::inbetween::WarmStart>,
) -> Result<(f64, Vec<StageTime>, f64, crate::edit::inbetween::WarmStart), crate::edit::inbetween::InbetweenError> {
    use crate::edit::inbetween::InbetweenConfig;
    use crate::edit::tto::TtoConfig;
    let iters = 600;
    let tto = TtoConfig { iters, report_every: 10, milestones: vec![iters / 3, 2 * iters / 3], ..TtoConfig::default() };
    // As the studio: the main answer, shown when solved, then its two
    // alternatives, in one job.
    let cfg = InbetweenConfig { fps: 30.0, alternatives: 3, tto, cache, warm, ..InbetweenConfig::default() };
    let cancel = std::sync::atomic::AtomicBool::new(false);
    let mut clock = StageClock::new();
    let t0 = Instant::now();
    let mut first_answer = 0.0;
    let r = crate::edit::tasks::inbetween_main_first(prior, clip, None, keys, &cfg, &cancel, &mut |p| clock.report(&p.stage), &mut |r| {
        std::hint::black_box(r.splice(clip, 0));
        first_answer = t0.elapsed().as_secs_f64() * 1e3;
    })?;
    let spliced: Vec<_> = (1..r.solutions.len()).map(|i| r.splice(clip, i)).collect();
    std::hint::black_box(&spliced);
    let (total, stages) = clock.finish();
    Ok((total, stages, first_answer, r.solutions[0].codes.clone()))
}

/// A clip of `frames` frames from the prior: 128-frame samples end to end
/// (the benchmark times the solve; the joins need not be smooth).
fn long_clip(prior: &crate::model::prior::Prior, frames: usize) -> Result<crate::motion::Motion, crate::model::prior::PriorError> {
    let mut clip = crate::edit::sample::sample(prior, frames.min(128), prior.meta.fps, 11)?;
    let mut seed = 12;
    while clip.frames() < frames {
        let more = crate::edit::sample::sample(prior, (frames - clip.frames()).min(128), prior.meta.fps, seed)?;
        clip.rotations.extend(more.rotations);
        clip.translations.extend(more.translations);
        seed += 1;
    }
    Ok(clip)
}

/// In-betweening of a clip of `frames` frames (128: one model window) with
/// keys every 20 frames, through the shipped model. The clip is sampled from
/// the prior so the benchmark needs no data; first_result_ms is the time from
/// the request to the first progress report (initial encode + first energy
/// evaluation).
pub fn tto(prior: &crate::model::prior::Prior, frames: usize) -> Result<TtoBench, crate::edit::inbetween::InbetweenError> {
    use crate::edit::inbetween::{InbetweenConfig, Key};
    use crate::edit::tasks::inbetween;
    // An edit in a running studio: its worker warmed up after loading the model.
    crate::edit::warm::warm_up(prior);
    let clip = long_clip(prior, frames.max(2))?;
    let keys: Vec<Key> = (0..clip.frames()).step_by(20).map(Key::full).collect();
    // The full 600-iteration schedule from SLERP's code (without the root
    // stage): the loop's speed, comparable across models.
    let cfg = InbetweenConfig { root_iters: 0, start: crate::edit::inbetween::Start::Slerp, ..Default::default() };
    let cancel = std::sync::atomic::AtomicBool::new(false);
    let t = Instant::now();
    let mut first = None;
    let r = inbetween(prior, &clip, None, &keys, &cfg, &cancel, &mut |_| {
        if first.is_none() {
            first = Some(t.elapsed().as_secs_f64() * 1e3);
        }
    })?;
    let total = t.elapsed().as_secs_f64() * 1e3;
    let iters = r.solutions[0].iters.max(1);
    let (zl, zg) = crate::edit::sample::random_codes(prior, 1, 5)?;
    let mut best = f64::INFINITY;
    for _ in 0..5 {
        let t = Instant::now();
        let d = prior.decode(&zl, &zg, 2400, 240.0)?;
        std::hint::black_box(&d);
        best = best.min(t.elapsed().as_secs_f64() * 1e3);
    }
    let cache = std::sync::Arc::new(std::sync::Mutex::new(crate::edit::inbetween::WindowCache::default()));
    let (converged_ms, stages, first_answer_ms, codes) = converged(prior, &clip, &keys, Some(cache.clone()), None)?;
    // An edit in the middle: one key takes another frame's pose; only the
    // windows holding it are solved again (the others come from the cache).
    let mut edited = clip.clone();
    let mid = keys[keys.len() / 2].frame;
    edited.copy_frame_from(mid, &clip, (mid + 7).min(clip.frames() - 1));
    let windows = stage_windows(&stages);
    // As the studio's worker: the edit starts warm from the answer it changes.
    let (edit_ms, edit_stages, _, _) = converged(prior, &edited, &keys, Some(cache), (frames <= prior.window()).then_some(codes))?;
    Ok(TtoBench {
        simd: crate::model::kernels::simd::level(),
        start: if matches!(prior.keys(), crate::model::prior::KeyEncoderState::Ready(_)) { "learned" } else { "slerp" },
        first_answer_ms,
        frames: clip.frames(),
        first_result_ms: first.unwrap_or(total),
        iters_600_ms: total,
        ms_per_iter: total / iters as f64,
        decode_2400_frames_ms: best,
        converged_ms,
        stages,
        windows,
        edit_converged_ms: edit_ms,
        edit_windows_solved: stage_windows(&edit_stages),
    })
}

#[derive(Debug, serde::Serialize)]
pub struct RenavBench {
    /// The kernels' vector path that ran (`NEMF_SIMD`).
    pub simd: crate::model::kernels::simd::Simd,
    /// From the request to the first streamed report.
    pub first_result_ms: f64,
    /// The whole re-navigation the studio runs when a path is drawn (300
    /// iterations, decoded at 30 fps).
    pub converged_ms: f64,
    pub stages: Vec<StageTime>,
    /// Mean floor distance of the result's root path to the drawn path (cm).
    pub path_err_cm: f64,
    /// The path redrawn (its end dragged aside by 15 % of its length): the
    /// re-solve from the walk it replaces, as the studio runs it.
    pub edit_converged_ms: f64,
    pub edit_iterations: usize,
    pub edit_path_err_cm: f64,
}

/// Re-navigation of a 128-frame clip sampled from the prior along a quarter
/// circle as long as its own root path, with the studio's settings.
pub fn renav(prior: &crate::model::prior::Prior) -> Result<RenavBench, crate::edit::renav::RenavError> {
    use crate::edit::renav::{RenavConfig, renavigate};
    // An edit in a running studio: its worker warmed up after loading the model.
    crate::edit::warm::warm_up(prior);
    let clip = crate::edit::sample::sample(prior, 128, prior.meta.fps, 11)?;
    let w = clip.fk();
    let root = prior.meta.features.root;
    let floor: Vec<glam::Vec2> = (0..w.frames()).map(|f| glam::Vec2::new(w.frame_positions(f)[root].x, w.frame_positions(f)[root].z)).collect();
    let length = floor.windows(2).map(|p| (p[1] - p[0]).length()).sum::<f32>().max(50.0 / prior.meta.cm_per_unit);
    let r = length / std::f32::consts::FRAC_PI_2;
    let path: Vec<[f32; 2]> =
        (0..=32).map(|i| i as f32 / 32.0 * std::f32::consts::FRAC_PI_2).map(|a| [floor[0].x + r * (1.0 - a.cos()), floor[0].y + r * a.sin()]).collect();
    // The studio's settings.
    let cfg = RenavConfig { fps: 30.0, ..RenavConfig::default() };
    let cancel = std::sync::atomic::AtomicBool::new(false);
    let mut clock = StageClock::new();
    let out = renavigate(prior, &clip, &path, &cfg, &cancel, &mut |p| clock.report(&p.stage))?;
    let first = clock.first_report_ms();
    let (total, stages) = clock.finish();
    let first = first.unwrap_or(total);
    // The end of the path dragged aside, the drag fading in along it.
    let redrawn = crate::edit::renav::drag_end(&path, 0.15);
    let warm = RenavConfig { warm: out.codes.clone(), ..cfg };
    let t = Instant::now();
    let edit = renavigate(prior, &clip, &redrawn, &warm, &cancel, &mut |_| {})?;
    Ok(RenavBench {
        simd: crate::model::kernels::simd::level(),
        first_result_ms: first,
        converged_ms: total,
        stages,
        path_err_cm: (out.path_err * prior.meta.cm_per_unit) as f64,
        edit_converged_ms: t.elapsed().as_secs_f64() * 1e3,
        edit_iterations: edit.iters,
        edit_path_err_cm: (edit.path_err * prior.meta.cm_per_unit) as f64,
    })
}

#[cfg(test)]
mod stage_clock_tests {
    use super::StageClock;
    use crate::edit::tto::Stage;

    #[test]
    fn stages_follow_each_other_and_name_their_answer() {
        let main = Stage { name: "main solve", iters: 600, answer: 0, answers: 2, done_before: 0, total: 1400, window: None, done_all: None, reversed: false };
        let root = Stage { name: "root path", iters: 100, done_before: 600, ..main };
        let second = Stage { answer: 1, done_before: 700, ..main };
        let mut c = StageClock::new();
        for s in [main, main, root, root, second] {
            c.report(&s);
        }
        assert!(c.first_report_ms().is_some());
        let (total, stages) = c.finish();
        let names: Vec<&str> = stages.iter().map(|s| s.name.as_str()).collect();
        assert_eq!(names, ["main solve (answer 1/2)", "root path (answer 1/2)", "main solve (answer 2/2)"]);
        assert_eq!(stages.iter().map(|s| s.iterations).collect::<Vec<_>>(), [600, 100, 600]);
        let sum: f64 = stages.iter().map(|s| s.ms).sum();
        assert!(stages.iter().all(|s| s.ms >= 0.0) && sum <= total + 1e-9);
        // Answers solved at once: their reports interleave, each stage is listed once.
        let root2 = Stage { answer: 1, done_before: 1300, ..root };
        let mut c = StageClock::new();
        for s in [main, second, main, second, root, second, root2, root, root2] {
            c.report(&s);
        }
        let (total, stages) = c.finish();
        let names: Vec<&str> = stages.iter().map(|s| s.name.as_str()).collect();
        assert_eq!(names, ["main solve (answer 1/2)", "main solve (answer 2/2)", "root path (answer 1/2)", "root path (answer 2/2)"]);
        assert!(stages.iter().all(|s| s.ms >= 0.0 && s.ms <= total + 1e-9));
        let single = Stage { name: "re-navigation", iters: 300, answers: 1, total: 300, ..Stage::default() };
        let mut c = StageClock::new();
        c.report(&single);
        assert_eq!(c.finish().1[0].name, "re-navigation", "one answer: no suffix");
    }
}
