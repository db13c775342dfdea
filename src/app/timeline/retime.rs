//! Retiming a key selection: where each key lands when the selection is
//! scaled in time by dragging one of its ends (the other end stays).

/// Which end of the key selection a scale drag holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Edge {
    Start,
    End,
}

/// Where each selected key goes when the selection `[a, b]` is scaled so
/// that `edge` lands on `to` (the other edge stays).
pub fn scaled_frames(selected: &[usize], edge: Edge, to: usize) -> Vec<(usize, usize)> {
    let (Some(&a), Some(&b)) = (selected.iter().min(), selected.iter().max()) else { return Vec::new() };
    if a == b {
        return Vec::new();
    }
    let span = (b - a) as f64;
    selected
        .iter()
        .map(|&f| {
            let g = match edge {
                Edge::End => a as f64 + (f - a) as f64 * (to.max(a + 1) - a) as f64 / span,
                Edge::Start => b as f64 - (b - f) as f64 * (b - to.min(b - 1)) as f64 / span,
            };
            (f, g.round() as usize)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::{Edge, scaled_frames};

    #[test]
    fn scaling_a_selection_by_an_edge_keeps_the_other_edge() {
        assert_eq!(scaled_frames(&[10, 20, 30], Edge::End, 50), [(10, 10), (20, 30), (30, 50)]);
        assert_eq!(scaled_frames(&[10, 20, 30], Edge::Start, 20), [(10, 20), (20, 25), (30, 30)]);
        // An edge dragged past the other stops one frame short of it.
        assert_eq!(scaled_frames(&[10, 30], Edge::End, 0), [(10, 10), (30, 11)]);
        assert!(scaled_frames(&[10], Edge::End, 40).is_empty());
    }
}
