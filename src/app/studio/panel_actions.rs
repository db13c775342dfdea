//! The latent panel's actions (blend, swap, sample, takes, alternatives,
//! joining clips) and the path canvas's, turned into document edits and
//! worker jobs: the panels of the side bar, as `actions` is the menus'.

use glam::Vec3;

use super::StudioApp;
use crate::app::latent::LatentAction;
use crate::app::trajectory::PathAction;
use crate::edit::inbetween::Key;

impl StudioApp {
    pub fn apply_latent(&mut self, a: LatentAction) {
        match a {
            LatentAction::Blend(s) => {
                self.record_once();
                self.doc.latent = s;
                self.changed();
                self.solve_live(StudioApp::solve_blend);
            }
            LatentAction::BlendCommitted(s) => {
                self.record_once();
                self.edit_recorded = false;
                self.doc.latent = s;
                self.changed();
                self.solve_blend();
            }
            LatentAction::Swap => self.solve_swap(),
            LatentAction::Sample(seed) => {
                self.edit(|d| d.latent.seed = seed.wrapping_add(1));
                let fps = self.doc.settings.rate;
                self.submit(crate::worker::Job::Sample { frames: (8.0 * fps) as usize, fps, seed }, format!("sample (seed {seed})"));
            }
            LatentAction::PickTake(i) => {
                if let Some(t) = self.doc.takes.get(i).cloned() {
                    self.cancel_job();
                    self.edit(|d| d.result = Some(t));
                }
            }
            LatentAction::PickAlternative(i) => {
                self.edit(|d| {
                    if let Some(r) = d.result.as_mut()
                        && let Some(m) = r.alternatives.get(i)
                    {
                        r.motion = m.clone();
                    }
                });
            }
            LatentAction::JoinClips(gap) => self.join_clips(gap),
            LatentAction::KeepResultAsClip => {
                if let Some(r) = self.doc.result.clone() {
                    self.edit(|d| {
                        let n = d.clips.len();
                        let i = d.add_clip(format!("{} {n}", r.kind), None, (*r.motion).clone());
                        d.switch_to(i);
                    });
                    self.after_load();
                }
            }
        }
    }

    /// Clip in-betweening: A, `gap` frames the prior fills, then B, as a new
    /// clip keyed on both sides of the gap.
    fn join_clips(&mut self, gap: usize) {
        let l = self.doc.latent.clone();
        let (Some(a), Some(b)) = (self.doc.clips.get(l.a).cloned(), self.doc.clips.get(l.b).cloned()) else { return };
        let cfg = crate::motion::features::FeatureConfig::detect(&a.motion, Vec3::Y);
        let Some((joined, span)) = crate::edit::compose::join(&a.motion, &b.motion, gap, &cfg) else {
            self.error = Some(format!("cannot join '{}' and '{}': they need the same skeleton and at least 2 frames", a.name, b.name));
            return;
        };
        // Context keys on both sides, within the model's window.
        let window = ((127.0 / 30.0) * joined.fps).floor() as usize;
        let ctx = ((window.saturating_sub(gap)) / 2).min((0.5 * joined.fps) as usize).max(1);
        let first = span.start.saturating_sub(ctx);
        let last = (span.end + ctx - 1).min(joined.frames() - 1);
        self.edit(|d| {
            let i = d.add_clip(format!("{} + {}", a.name, b.name), None, joined);
            d.switch_to(i);
            d.keys = (first..span.start).chain(span.end..=last).map(Key::full).collect();
            d.result = None;
        });
        self.after_load();
        self.seek(span.start);
        self.solve_inbetween();
    }

    pub(super) fn apply_path(&mut self, a: PathAction) {
        match a {
            PathAction::Changed(p) => {
                self.record_once();
                self.doc.path = p;
                self.changed();
                self.solve_live(StudioApp::solve_renav);
            }
            PathAction::Committed(p) => {
                self.record_once();
                self.edit_recorded = false;
                self.doc.path = p;
                self.changed();
                self.solve_renav();
            }
            PathAction::Clear => self.edit(|d| d.path.clear()),
        }
    }
}
