//! The job monitor: what the worker is doing, as a status line and the
//! energy curve of the running optimisation (egui_plot).

use egui::Color32;

/// The running optimisation: loss curve (egui_plot) and what the worker does.
#[derive(Default)]
pub struct JobMonitor {
    pub status: String,
    pub busy: bool,
    pub losses: Vec<[f64; 2]>,
    pub last_error: Option<String>,
    /// Iterations of earlier stages/alternatives, so the curve runs on.
    base: usize,
    last_iter: usize,
}

impl JobMonitor {
    pub fn new(status: &str) -> JobMonitor {
        JobMonitor { status: status.into(), ..JobMonitor::default() }
    }

    pub fn clear(&mut self) {
        self.losses.clear();
        self.base = 0;
        self.last_iter = 0;
    }

    /// Adds a reported (iteration, energy); a restart at a lower iteration
    /// (the next alternative or the root stage) continues the x axis.
    pub fn push(&mut self, iter: usize, loss: f32) {
        if iter < self.last_iter {
            self.base += self.last_iter;
        }
        self.last_iter = iter;
        if loss.is_finite() {
            self.losses.push([(self.base + iter) as f64, loss as f64]);
        }
    }

    pub fn ui(&mut self, ui: &mut egui::Ui) {
        ui.label(&self.status);
        let line = egui_plot::Line::new("energy", egui_plot::PlotPoints::from(self.losses.clone()));
        egui_plot::Plot::new("loss").height(140.0).allow_scroll(false).x_axis_label("iteration (all stages)").y_axis_label("energy").show(ui, |p| p.line(line));
        if let Some(e) = &self.last_error {
            ui.colored_label(Color32::LIGHT_RED, e);
        }
    }
}
