//! The length unit of a clip, guessed from the body it moves: every layer
//! that measures in centimetres (metrics, the foot cleanup, training data,
//! glTF's metres) converts through this one guess.

use super::skeleton::Motion;

/// Guesses the unit of a clip from the body's height at frame 0: metres,
/// millimetres, centimetres, or inches (CMU-style rigs) when a body 40–90
/// units tall also has a skeleton 45–95 units across — a person in inches,
/// where a centimetre rig crouching at frame 0 still measures ~170 across.
pub fn units_to_cm(m: &Motion) -> f32 {
    if m.frames() == 0 {
        return 1.0;
    }
    let w = m.fk();
    let ys: Vec<f32> = w.frame_positions(0).iter().map(|p| p.y).collect();
    let h = ys.iter().cloned().fold(f32::MIN, f32::max) - ys.iter().cloned().fold(f32::MAX, f32::min);
    if h < 5.0 {
        100.0
    } else if h > 500.0 {
        0.1
    } else if (40.0..90.0).contains(&h) && (45.0..95.0).contains(&span(&m.skeleton)) {
        2.54
    } else {
        1.0
    }
}

/// The longest path between two ends of the skeleton along its bones
/// (offsets and end sites): about a person's height or arm span, whatever
/// the pose and rest convention.
fn span(s: &super::Skeleton) -> f32 {
    let n = s.len();
    // Longest path from each joint down to an end, and the best through it.
    let mut down = vec![0f32; n];
    let mut best = 0f32;
    let mut top2 = vec![(0f32, 0f32); n];
    let push = |t: &mut (f32, f32), v: f32| {
        if v > t.0 {
            *t = (v, t.0);
        } else if v > t.1 {
            t.1 = v;
        }
    };
    for e in &s.end_sites {
        if e.parent < n {
            push(&mut top2[e.parent], e.offset.length());
        }
    }
    // Children come after their parents (BVH order): children first here.
    for j in (0..n).rev() {
        down[j] = top2[j].0;
        best = best.max(top2[j].0 + top2[j].1);
        if let Some(p) = s.joints[j].parent.filter(|&p| p < j) {
            push(&mut top2[p], down[j] + s.joints[j].offset.length());
        }
    }
    best
}
