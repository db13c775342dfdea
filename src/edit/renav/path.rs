//! The drawn floor path re-navigation follows: reading and checking a path
//! file, resampling by arc length, lengths and stretches of it, and the
//! redrawn path the studio's warm start and `bench renav` measure.

use super::RenavError;
use crate::motion::skeleton::Motion;

/// The most points a drawn or loaded path may have (a stroke sampled at
/// 1 kHz for 100 s).
pub const MAX_PATH_POINTS: usize = 100_000;
/// The farthest a path point may lie from the origin, in clip units (10 km in
/// centimetres): farther is a broken file, and lengths stay finite.
pub const MAX_PATH_COORD: f32 = 1e6;

/// Why a path file (`[[x, z], ...]`) was refused; names the file.
#[derive(Debug, thiserror::Error)]
pub enum PathFileError {
    #[error("{0}:{1}: expected [[x, z], ...]: {2}")]
    Json(String, usize, String),
    #[error("{0}:0: {1}")]
    Invalid(String, RenavError),
}

/// Parses and checks a path file; `name` names it in errors.
pub fn path_from_json(bytes: &[u8], name: &str) -> Result<Vec<[f32; 2]>, PathFileError> {
    let pts: Vec<[f32; 2]> = serde_json::from_slice(bytes).map_err(|e| PathFileError::Json(name.into(), e.line(), e.to_string()))?;
    check_path(&pts).map_err(|e| PathFileError::Invalid(name.into(), e))?;
    Ok(pts)
}

/// A path the solver accepts: 2 to [`MAX_PATH_POINTS`] finite points within
/// [`MAX_PATH_COORD`] of the origin.
pub fn check_path(path: &[[f32; 2]]) -> Result<(), RenavError> {
    if path.len() < 2 {
        return Err(RenavError::TooFewPoints(path.len()));
    }
    if path.len() > MAX_PATH_POINTS {
        return Err(RenavError::TooManyPoints(path.len()));
    }
    if let Some(i) = path.iter().position(|p| !(p[0].is_finite() && p[1].is_finite())) {
        return Err(RenavError::NonFinite(i));
    }
    if let Some(i) = path.iter().position(|p| p[0].abs().max(p[1].abs()) > MAX_PATH_COORD) {
        return Err(RenavError::TooFar(i, path[i][0].abs().max(path[i][1].abs())));
    }
    Ok(())
}

/// `n` points spaced evenly along the polyline by arc length.
pub fn resample_path(p: &[[f32; 2]], n: usize) -> Vec<[f32; 2]> {
    let mut acc = vec![0f32];
    for w in p.windows(2) {
        let d = ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt();
        acc.push(acc.last().unwrap() + d);
    }
    let total = *acc.last().unwrap();
    (0..n)
        .map(|i| {
            let s = total * i as f32 / (n - 1).max(1) as f32;
            let k = acc.partition_point(|&a| a <= s).clamp(1, p.len() - 1);
            let seg = (acc[k] - acc[k - 1]).max(1e-9);
            let t = ((s - acc[k - 1]) / seg).clamp(0.0, 1.0);
            [p[k - 1][0] + (p[k][0] - p[k - 1][0]) * t, p[k - 1][1] + (p[k][1] - p[k - 1][1]) * t]
        })
        .collect()
}

/// The floor distance `clip`'s root covers over its first `t` frames.
pub fn travel(clip: &Motion, t: usize, root: usize) -> f32 {
    let w = clip.fk();
    (1..t.min(w.frames()))
        .map(|f| {
            let (a, b) = (w.frame_positions(f - 1)[root], w.frame_positions(f)[root]);
            glam::Vec2::new(b.x - a.x, b.z - a.z).length()
        })
        .sum()
}

/// Length of a floor polyline.
pub(super) fn path_length(p: &[[f32; 2]]) -> f32 {
    p.windows(2).map(|w| ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt()).sum()
}

/// The part of polyline `p` between arc lengths `a` and `b`.
pub(super) fn sub_path(p: &[[f32; 2]], a: f32, b: f32) -> Vec<[f32; 2]> {
    let mut acc = 0f32;
    let mut out = vec![];
    let lerp = |u: [f32; 2], v: [f32; 2], t: f32| [u[0] + (v[0] - u[0]) * t, u[1] + (v[1] - u[1]) * t];
    for w in p.windows(2) {
        let d = ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt();
        let (s, e) = (acc, acc + d);
        if e >= a && s <= b && d > 0.0 {
            if out.is_empty() {
                out.push(lerp(w[0], w[1], ((a - s) / d).clamp(0.0, 1.0)));
            }
            if e <= b {
                out.push(w[1]);
            } else {
                out.push(lerp(w[0], w[1], ((b - s) / d).clamp(0.0, 1.0)));
            }
        }
        acc = e;
    }
    out
}

/// `path` with its end dragged aside (to the left of its start-to-end
/// direction) by `amount` of that distance, the drag fading in along the
/// path as the square of the point's index: a stroke redrawn over its
/// second half.
pub fn drag_end(path: &[[f32; 2]], amount: f32) -> Vec<[f32; 2]> {
    let (a, b) = (path[0], path[path.len() - 1]);
    let (dx, dz) = (b[0] - a[0], b[1] - a[1]);
    let n = (path.len() - 1).max(1) as f32;
    path.iter()
        .enumerate()
        .map(|(i, p)| {
            let w = amount * (i as f32 / n).powi(2);
            [p[0] - w * dz, p[1] + w * dx]
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::{drag_end, resample_path};

    #[test]
    fn resampling_spaces_points_by_arc_length() {
        // An L of legs 3 and 1: 5 points land every unit of length.
        let p = resample_path(&[[0.0, 0.0], [3.0, 0.0], [3.0, 1.0]], 5);
        let want = [[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 0.0], [3.0, 1.0]];
        for (a, b) in p.iter().zip(want) {
            assert!((a[0] - b[0]).abs() < 1e-5 && (a[1] - b[1]).abs() < 1e-5, "{a:?} vs {b:?}");
        }
    }

    #[test]
    fn a_dragged_end_moves_the_end_aside_and_keeps_the_start() {
        let p: Vec<[f32; 2]> = (0..=10).map(|i| [0.0, i as f32]).collect();
        let d = drag_end(&p, 0.2);
        assert_eq!(d[0], p[0]);
        // 20 % of the 10-unit start-to-end distance, to the left of +z (−x).
        assert!((d[10][0] + 2.0).abs() < 1e-5 && (d[10][1] - 10.0).abs() < 1e-5, "{:?}", d[10]);
        assert!((d[5][0] + 0.5).abs() < 1e-5, "a quarter of it half way: {:?}", d[5]);
    }
}
