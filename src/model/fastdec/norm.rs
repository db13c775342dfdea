//! The decoder's per-row LayerNorm arithmetic, in 16 lanes so the sums
//! vectorise.

/// row += z, then LayerNorm (no saved statistics) and ReLU, in place.
/// Sums run in 16 lanes so they vectorise (a single running f32 sum
/// cannot be reordered by the compiler).
pub(super) fn norm_relu(row: &mut [f32], z: &[f32], gamma: &[f32], beta: &[f32]) {
    let (mean, iv) = add_and_stats(row, z);
    for ((x, g), b) in row.iter_mut().zip(gamma).zip(beta) {
        *x = ((*x - mean) * iv * g + b).max(0.0);
    }
}

/// row += z; returns (mean, 1/σ) of the result, ε = 1e-5.
pub(super) fn add_and_stats(row: &mut [f32], z: &[f32]) -> (f32, f32) {
    const L: usize = 16;
    let w = row.len();
    let mut s = [0f32; L];
    let split = w - w % L;
    for (c, zc) in row[..split].chunks_exact_mut(L).zip(z[..split].chunks_exact(L)) {
        for i in 0..L {
            c[i] += zc[i];
            s[i] += c[i];
        }
    }
    let mut tail = 0f32;
    for (x, zz) in row[split..].iter_mut().zip(&z[split..]) {
        *x += zz;
        tail += *x;
    }
    let mean = (s.iter().sum::<f32>() + tail) / w as f32;
    let mut v = [0f32; L];
    for c in row[..split].chunks_exact(L) {
        for i in 0..L {
            let d = c[i] - mean;
            v[i] += d * d;
        }
    }
    let tail: f32 = row[split..].iter().map(|x| (x - mean) * (x - mean)).sum();
    let var = (v.iter().sum::<f32>() + tail) / w as f32;
    (mean, 1.0 / (var + 1e-5).sqrt())
}

/// Σ over rows of a row-major (rows × w) matrix, row by row (contiguous reads).
pub(super) fn column_sums(x: &[f32], w: usize) -> Vec<f32> {
    let mut sum = vec![0f32; w];
    for row in x.chunks_exact(w) {
        for (s, v) in sum.iter_mut().zip(row) {
            *s += v;
        }
    }
    sum
}
