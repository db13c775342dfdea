use super::*;

fn reference(w: &[f32], n_out: usize, n_in: usize, x: &[f32], m: usize) -> Vec<f32> {
    let mut y = vec![0f32; m * n_out];
    for r in 0..m {
        for o in 0..n_out {
            y[r * n_out + o] = (0..n_in).map(|i| x[r * n_in + i] as f64 * w[o * n_in + i] as f64).sum::<f64>() as f32;
        }
    }
    y
}

/// Every vector path this CPU supports (AVX-512, AVX2, NEON), each
/// against the plain product.
#[test]
fn matches_a_plain_product_at_ragged_sizes() {
    use crate::model::kernels::simd::Simd;
    let paths: Vec<Simd> = [Simd::Avx512, Simd::Avx2, Simd::Neon].into_iter().filter(|p| p.supported()).collect();
    if paths.is_empty() {
        eprintln!("no vector path here: the packed kernel is not used");
    }
    for path in paths {
        matches_a_plain_product_on(path);
    }
}

/// Inputs with a ReLU's zeros: the tiles that skip them give the full
/// product's result bit for bit, whether a tile's list is short (rows
/// sharing their zeros), too long to use (scattered zeros) or empty.
#[test]
fn skipping_zero_inputs_changes_no_bit() {
    use crate::model::kernels::simd::Simd;
    let mut s = 7u32;
    let mut rnd = || {
        s = s.wrapping_mul(1664525).wrapping_add(1013904223);
        (s >> 8) as f32 / (1 << 24) as f32 - 0.5
    };
    for path in [Simd::Avx512, Simd::Avx2, Simd::Neon].into_iter().filter(|p| p.supported()) {
        for (m, n_out, n_in) in [(40, 70, 512), (13, 33, 19), (7, 512, 512), (1, 6, 100)] {
            let w: Vec<f32> = (0..n_out * n_in).map(|_| rnd()).collect();
            let mut x = vec![0f32; m * n_in];
            for r in 0..m {
                for c in 0..n_in {
                    let v = rnd();
                    // Rows 0..12: zero wherever the column's own draw says
                    // (mostly shared); rows 12..24: scattered zeros;
                    // rows 24..30 all zero; the rest dense.
                    x[r * n_in + c] = match r {
                        0..12 if (c * 7919) % 5 < 3 => 0.0,
                        12..24 if v < 0.0 => 0.0,
                        24..30 => 0.0,
                        _ => v,
                    };
                }
            }
            let dense = Packed::for_path(&w, n_out, n_in, path);
            let sparse = Packed::for_path(&w, n_out, n_in, path).skipping_zero_inputs();
            let want = reference(&w, n_out, n_in, &x, m);
            let (mut a, mut b) = (vec![f32::NAN; m * n_out], vec![f32::NAN; m * n_out]);
            dense.apply(&mut a, false, &x, m, 1);
            sparse.apply(&mut b, false, &x, m, 2);
            assert!(a.iter().zip(&b).all(|(a, b)| a == b), "{path:?} {m}×{n_in}·{n_in}×{n_out}: sparse differs");
            let d = b.iter().zip(&want).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
            assert!(d < 1e-4, "{path:?}: max error {d}");
            let mut c = vec![1f32; m * n_out];
            sparse.apply_small(&mut c, true, &x, m);
            assert!(c.iter().zip(&a).all(|(c, a)| *c == a + 1.0), "{path:?}: accumulated sparse differs");
        }
    }
}

fn matches_a_plain_product_on(path: crate::model::kernels::simd::Simd) {
    let mut s = 1u32;
    let mut rnd = || {
        s = s.wrapping_mul(1664525).wrapping_add(1013904223);
        (s >> 8) as f32 / (1 << 24) as f32 - 0.5
    };
    for (m, n_out, n_in, threads) in [(1, 6, 15, 1), (7, 132, 512, 1), (7, 512, 512, 1), (13, 33, 9, 1), (50, 512, 100, 2), (25, 31, 17, 3)] {
        let w: Vec<f32> = (0..n_out * n_in).map(|_| rnd()).collect();
        let x: Vec<f32> = (0..m * n_in).map(|_| rnd()).collect();
        let want = reference(&w, n_out, n_in, &x, m);
        let p = Packed::for_path(&w, n_out, n_in, path);
        let mut y = vec![f32::NAN; m * n_out];
        p.apply(&mut y, false, &x, m, threads);
        let d = y.iter().zip(&want).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
        assert!(d < 1e-4, "{path:?} {m}×{n_in}·{n_in}×{n_out}: max error {d}");
        // Accumulating adds onto what is there.
        let mut y2 = vec![1f32; m * n_out];
        p.apply(&mut y2, true, &x, m, threads);
        let d = y2.iter().zip(&want).map(|(a, b)| (a - 1.0 - b).abs()).fold(0.0, f32::max);
        assert!(d < 1e-4, "accumulate: max error {d}");
        // Columns split over two cores: the same sums, bit for bit.
        let mut y3 = vec![f32::NAN; m * n_out];
        p.apply_small(&mut y3, false, &x, m);
        assert!(y3.iter().zip(&y).all(|(a, b)| a.to_bits() == b.to_bits()), "{m}×{n_in}·{n_in}×{n_out}: split columns differ");
        // Overlapping rows (a convolution's frames): row r at r·3.
        if n_in > 3 {
            let xo: Vec<f32> = (0..(m - 1) * 3 + n_in).map(|_| rnd()).collect();
            let rows: Vec<f32> = (0..m).flat_map(|r| xo[r * 3..r * 3 + n_in].to_vec()).collect();
            let want = reference(&w, n_out, n_in, &rows, m);
            // Written into columns 2.. of a wider output (row stride n_out + 5).
            let ldy = n_out + 5;
            let mut y4 = vec![7f32; m * ldy];
            p.apply_strided(&mut y4[2..], ldy, false, &xo, 3, m);
            let d = (0..m).flat_map(|r| (0..n_out).map(move |c| (r, c))).map(|(r, c)| (y4[r * ldy + 2 + c] - want[r * n_out + c]).abs()).fold(0.0, f32::max);
            assert!(d < 1e-4, "overlapping rows: max error {d}");
            assert!(
                (0..m).all(|r| y4[r * ldy..r * ldy + 2].iter().chain(&y4[r * ldy + 2 + n_out..(r + 1) * ldy]).all(|&v| v == 7.0)),
                "wrote outside its columns"
            );
        }
        // The transposed packing multiplies by W itself.
        let dy: Vec<f32> = (0..m * n_out).map(|_| rnd()).collect();
        let mut wt = vec![0f32; w.len()];
        for o in 0..n_out {
            for i in 0..n_in {
                wt[i * n_out + o] = w[o * n_in + i];
            }
        }
        let want = reference(&wt, n_in, n_out, &dy, m);
        let mut y3 = vec![0f32; m * n_in];
        Packed::transposed_for(&w, n_out, n_in, path).apply(&mut y3, false, &dy, m, threads);
        let d = y3.iter().zip(&want).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
        assert!(d < 1e-4, "transposed: max error {d}");
    }
}
