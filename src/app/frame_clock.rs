//! The studio's own frame rate while it redraws continuously (playback):
//! the median interval between the last frames, so an animator can see
//! what a heavier character or a larger window costs, and so can we.

use std::collections::VecDeque;
use std::time::Instant;

/// Intervals kept: about a second at 60 fps.
const KEPT: usize = 60;

#[derive(Default)]
pub struct FrameClock {
    last: Option<Instant>,
    intervals: VecDeque<f32>,
}

impl FrameClock {
    /// Counts a frame drawn at `now`; `continuous` says whether frames are
    /// coming back to back (playing): an idle gap is not a frame time.
    pub fn tick(&mut self, now: Instant, continuous: bool) {
        if let Some(t) = self.last.filter(|_| continuous) {
            if self.intervals.len() == KEPT {
                self.intervals.pop_front();
            }
            self.intervals.push_back((now - t).as_secs_f32() * 1e3);
        }
        if !continuous {
            self.intervals.clear();
        }
        self.last = Some(now);
    }

    /// Median milliseconds between frames, once ten frames were timed back to back.
    pub fn median_ms(&self) -> Option<f32> {
        if self.intervals.len() < 10 {
            return None;
        }
        let mut v: Vec<f32> = self.intervals.iter().copied().collect();
        v.sort_by(f32::total_cmp);
        Some(v[v.len() / 2])
    }

    /// "frame 16.7 ms (60 fps)", or what to do to get a reading.
    pub fn text(&self) -> String {
        match self.median_ms() {
            Some(ms) => format!("frame {ms:.1} ms ({:.0} fps)", 1e3 / ms.max(1e-3)),
            None => "frame time: shown while playing".to_string(),
        }
    }
}

#[cfg(test)]
mod tests {
    use std::time::{Duration, Instant};

    use super::FrameClock;

    #[test]
    fn the_median_interval_of_back_to_back_frames_ignores_idle_gaps() {
        let mut c = FrameClock::default();
        let t0 = Instant::now();
        c.tick(t0, false);
        for i in 1..=20 {
            // Every fifth frame slow: the median stays at 20 ms.
            let ms = if i % 5 == 0 { 100 } else { 20 };
            let prev = t0 + Duration::from_millis((1..i).map(|k| if k % 5 == 0 { 100 } else { 20 }).sum());
            c.tick(prev + Duration::from_millis(ms), true);
        }
        assert_eq!(c.median_ms().map(|m| m.round()), Some(20.0));
        assert!(c.text().starts_with("frame 20.0 ms (50 fps)"), "{}", c.text());
        // Pausing forgets the intervals: an idle gap is not a frame time.
        c.tick(t0 + Duration::from_secs(60), false);
        assert_eq!(c.median_ms(), None);
    }
}
