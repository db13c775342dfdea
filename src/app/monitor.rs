//! The job monitor: what the worker is doing, as a status line and the
//! energy curve of the running optimisation (egui_plot).

use egui::Color32;

use crate::edit::tto::Stage;

/// The running job: status line, one progress bar over all its stages,
/// and the energy curve with a marker where each stage begins.
#[derive(Default)]
pub struct JobMonitor {
    pub status: String,
    pub busy: bool,
    pub losses: Vec<[f64; 2]>,
    pub last_error: Option<String>,
    /// Share of the running job done (0..=1), when it reports stages.
    pub progress: Option<f32>,
    /// Where each stage starts on the curve's x axis, and its label.
    stage_marks: Vec<(f64, String)>,
}

impl JobMonitor {
    pub fn new(status: &str) -> JobMonitor {
        JobMonitor { status: status.into(), ..JobMonitor::default() }
    }

    /// A new job starts: empty curve, no progress yet.
    pub fn clear(&mut self) {
        self.losses.clear();
        self.stage_marks.clear();
        self.progress = None;
    }

    /// Adds a reported (iteration, energy) of `stage`; the x axis counts
    /// iterations over the whole job, so stages and answers follow each other.
    /// Answers solved at once report in turns: each keeps its own stretch of
    /// the axis, the curve stays ordered by x and each stage gets one mark.
    pub fn push(&mut self, iter: usize, loss: f32, stage: &Stage) {
        let x = (stage.done_before + iter) as f64;
        let label = if stage.name.is_empty() { "stage" } else { stage.name };
        let at = stage.done_before as f64;
        if !self.stage_marks.iter().any(|(m, _)| *m == at) {
            let i = self.stage_marks.partition_point(|(m, _)| *m < at);
            self.stage_marks.insert(i, (at, format!("{label} {}", stage.answer + 1)));
        }
        if loss.is_finite() {
            let i = self.losses.partition_point(|p| p[0] <= x);
            self.losses.insert(i, [x, loss as f64]);
        }
        // Answers solved together report out of turn: the bar only moves on.
        let p = stage.fraction(iter);
        self.progress = Some(self.progress.map_or(p, |q| q.max(p)));
    }

    /// The job ended (done, failed, cancelled or superseded): its status line stays, nothing runs.
    pub fn finish(&mut self, status: String) {
        self.busy = false;
        self.progress = None;
        self.status = status;
    }

    pub fn ui(&mut self, ui: &mut egui::Ui) {
        ui.label(&self.status);
        if let Some(p) = self.progress {
            ui.add(egui::ProgressBar::new(p).show_percentage());
        }
        let line = egui_plot::Line::new("energy", egui_plot::PlotPoints::from(self.losses.clone()));
        let marks: Vec<egui_plot::VLine> = self.stage_marks.iter().map(|(x, name)| egui_plot::VLine::new(name.clone(), *x)).collect();
        // The energy's own numbers mean nothing to a user (they are often
        // negative): the curve shows how the solve settles, lower is better.
        egui_plot::Plot::new("loss")
            .height(140.0)
            .allow_scroll(false)
            .show_axes([true, false])
            .x_axis_label("iteration (all stages)")
            .y_axis_label("energy: lower is better")
            .show(ui, |p| {
                p.line(line);
                for m in marks {
                    p.vline(m);
                }
            });
        if let Some(e) = &self.last_error {
            ui.colored_label(Color32::LIGHT_RED, e);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn progress_runs_over_all_stages_and_answers() {
        let mut m = JobMonitor::new("ready");
        let main = Stage { name: "main solve", iters: 600, answer: 0, answers: 2, done_before: 0, total: 1400, window: None, done_all: None, reversed: false };
        m.push(300, 1.0, &main);
        assert!((m.progress.unwrap() - 300.0 / 1400.0).abs() < 1e-6);
        let root = Stage { name: "root path", iters: 100, done_before: 600, ..main };
        m.push(50, 0.5, &root);
        let second = Stage { answer: 1, done_before: 700, ..main };
        m.push(600, 0.4, &second);
        assert!((m.progress.unwrap() - 1300.0 / 1400.0).abs() < 1e-6);
        assert_eq!(m.losses.iter().map(|p| p[0]).collect::<Vec<_>>(), vec![300.0, 650.0, 1300.0], "one x axis for the whole job");
        assert_eq!(m.stage_marks.len(), 3);
        assert_eq!(main.describe(340), "main solve 340/600 (answer 1/2)");
        m.finish("in-between: done".into());
        assert!(!m.busy && m.progress.is_none());
        // Two answers solved at once: their reports interleave.
        let mut m = JobMonitor::new("ready");
        let (a, b) = (Stage { done_all: Some(100), ..main }, Stage { done_all: Some(300), ..second });
        m.push(100, 1.0, &a);
        m.push(200, 0.9, &b);
        assert!((m.progress.unwrap() - 300.0 / 1400.0).abs() < 1e-6, "the bar counts both answers");
        m.push(150, 0.8, &Stage { done_all: Some(350), ..main });
        assert_eq!(m.losses.iter().map(|p| p[0]).collect::<Vec<_>>(), vec![100.0, 150.0, 900.0], "each answer keeps its stretch, in order");
        assert!((m.progress.unwrap() - 350.0 / 1400.0).abs() < 1e-6);
        // A late report of less done leaves the bar where it is.
        m.push(10, 0.8, &Stage { done_all: None, ..main });
        assert!((m.progress.unwrap() - 350.0 / 1400.0).abs() < 1e-6, "the bar never goes back: {:?}", m.progress);
        assert_eq!(m.stage_marks.len(), 2);
    }
}
