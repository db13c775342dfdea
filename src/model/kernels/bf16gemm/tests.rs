use super::*;

fn rnd(s: &mut u32) -> f32 {
    *s = s.wrapping_mul(1664525).wrapping_add(1013904223);
    (*s >> 8) as f32 / (1 << 24) as f32 - 0.5
}

#[test]
fn rounding_is_to_nearest_even() {
    assert_eq!(to_bf16(1.0), 0x3f80);
    // 1 + 2⁻⁸ lies halfway between 1 and 1 + 2⁻⁷: ties go to the even one.
    assert_eq!(from_bf16(to_bf16(1.0 + 1.0 / 256.0)), 1.0);
    assert_eq!(from_bf16(to_bf16(1.0 + 3.0 / 256.0)), 1.0 + 4.0 / 256.0);
    assert_eq!(from_bf16(to_bf16(-2.5)), -2.5);
    assert!(from_bf16(to_bf16(f32::NAN)).is_nan());
    assert_eq!(from_bf16(to_bf16(f32::INFINITY)), f32::INFINITY);
    let mut s = 3;
    for _ in 0..1000 {
        let v = rnd(&mut s) * 100.0;
        let r = from_bf16(to_bf16(v));
        assert!((r - v).abs() <= v.abs() / 256.0, "{v} → {r}");
    }
}

#[test]
fn vector_conversion_matches_the_scalar_one() {
    let mut s = 5;
    for n in [1usize, 31, 32, 33, 64, 100, 512] {
        let x: Vec<f32> = (0..n).map(|_| rnd(&mut s) * 10.0).collect();
        let mut got = vec![0u32; n.div_ceil(2)];
        convert_row(&x, &mut got);
        let want: Vec<u32> = (0..n.div_ceil(2)).map(|i| pair(x[2 * i], x.get(2 * i + 1).copied().unwrap_or(0.0))).collect();
        assert_eq!(got, want, "{n} values");
    }
}

/// Against the plain product of the bf16-rounded operands in f64: the
/// kernel's only departure from it is the order of its f32 sums.
#[test]
fn matches_a_plain_product_of_the_rounded_values() {
    if !available() {
        eprintln!("no AVX512_BF16 here: the bf16 kernel is not used");
        return;
    }
    let mut s = 1;
    for (m, n_out, n_in) in [
        (1, 6, 15),
        (7, 132, 512),
        (12, 512, 512),
        (13, 33, 9),
        (50, 512, 100),
        (25, 31, 17),
        (32, 64, 32),
        (77, 512, 512),
        (96, 96, 64),
        (40, 32, 544),
        (70, 132, 512),
        (33, 6, 64),
    ] {
        let w: Vec<f32> = (0..n_out * n_in).map(|_| rnd(&mut s)).collect();
        let x: Vec<f32> = (0..m * n_in).map(|_| rnd(&mut s)).collect();
        let r = |v: f32| from_bf16(to_bf16(v)) as f64;
        let mut want = vec![0f32; m * n_out];
        let mut plain = vec![0f32; m * n_out];
        for i in 0..m {
            for o in 0..n_out {
                want[i * n_out + o] = (0..n_in).map(|d| r(x[i * n_in + d]) * r(w[o * n_in + d])).sum::<f64>() as f32;
                plain[i * n_out + o] = (0..n_in).map(|d| x[i * n_in + d] as f64 * w[o * n_in + d] as f64).sum::<f64>() as f32;
            }
        }
        let p = PackedBf16::new(&w, n_out, n_in);
        // The tile kernels where this CPU has them (row-sized tiles below
        // 16 rows, blocks from 16), and the vector kernel alone.
        for amx in [false, true] {
            if amx && !(crate::model::kernels::amx::available() && p.tiles_fit() && m >= FEW_MIN) {
                continue;
            }
            assert_eq!(p.kernel(m, amx) == Kernel::Vector, !amx, "{m} rows, tiles {amx}: kernel {:?}", p.kernel(m, amx));
            let mut y = vec![f32::NAN; m * n_out];
            p.product(&mut y, n_out, false, &x, n_in, m, amx);
            let d = y.iter().zip(&want).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
            assert!(d < 1e-4, "{m}×{n_in}·{n_in}×{n_out}, tiles {amx}: max error {d} against the rounded product");
            let mut y2 = vec![1f32; m * n_out];
            p.product(&mut y2, n_out, true, &x, n_in, m, amx);
            let d = y2.iter().zip(&y).map(|(a, b)| (a - 1.0 - b).abs()).fold(0.0, f32::max);
            assert!(d < 1e-5, "tiles {amx}: accumulate: max error {d}");
            // Rows of y further apart than its width: only the first
            // n_out of each row are written.
            let ldy = n_out + 7;
            let mut y5 = vec![-3f32; m * ldy];
            p.product(&mut y5, ldy, false, &x, n_in, m, amx);
            for i in 0..m {
                assert!(y5[i * ldy..i * ldy + n_out].iter().zip(&y[i * n_out..(i + 1) * n_out]).all(|(a, b)| a == b), "tiles {amx}: row {i} strided");
                assert!(y5[i * ldy + n_out..(i + 1) * ldy].iter().all(|&v| v == -3.0), "tiles {amx}: row {i} gap written");
            }
        }
        let mut y = vec![f32::NAN; m * n_out];
        p.apply(&mut y, false, &x, m);
        let d = y.iter().zip(&want).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
        assert!(d < 1e-4, "{m}×{n_in}·{n_in}×{n_out}: max error {d} against the rounded product");
        // Few rows (columns split over two threads, or the tile path):
        // the same sums as `apply`.
        let mut ys = vec![f32::NAN; m * n_out];
        p.apply_small(&mut ys, false, &x, m);
        let mut yv = vec![f32::NAN; m * n_out];
        p.product(&mut yv, n_out, false, &x, n_in, m, crate::model::kernels::amx::available());
        assert!(ys.iter().zip(&yv).all(|(a, b)| a.to_bits() == b.to_bits()), "{m}×{n_in}·{n_in}×{n_out}: apply_small differs");
        // And how far that is from the f32 product: bf16's 8 bits.
        let e = y.iter().zip(&plain).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
        assert!(e < 0.02 * (n_in as f32).sqrt() * 0.25, "{m}×{n_in}: {e} from the f32 product");
        // Overlapping rows: row r at r·3 (a convolution's frames).
        if n_in > 3 {
            let xo: Vec<f32> = (0..(m - 1) * 3 + n_in).map(|_| rnd(&mut s)).collect();
            let mut y3 = vec![f32::NAN; m * n_out];
            p.apply_strided(&mut y3, n_out, false, &xo, 3, m);
            let rows: Vec<f32> = (0..m).flat_map(|i| xo[i * 3..i * 3 + n_in].to_vec()).collect();
            let mut y4 = vec![f32::NAN; m * n_out];
            p.apply(&mut y4, false, &rows, m);
            assert!(y3.iter().zip(&y4).all(|(a, b)| a.to_bits() == b.to_bits()), "{m}×{n_in}: overlapping rows differ");
        }
        let mut y2 = vec![1f32; m * n_out];
        p.apply(&mut y2, true, &x, m);
        let d = y2.iter().zip(&y).map(|(a, b)| (a - 1.0 - b).abs()).fold(0.0, f32::max);
        assert!(d < 1e-5, "accumulate: max error {d}");
    }
}

/// Two inputs side by side give the product of the map made by
/// `concat` on their concatenation, to the bit, on both paths.
#[test]
fn concatenated_inputs_match_one_wide_input() {
    if !available() {
        return;
    }
    let mut s = 11;
    for (m, n_out, n1, n2) in [(5, 64, 512, 15), (70, 512, 512, 15), (33, 96, 64, 40)] {
        let w1: Vec<f32> = (0..n_out * n1).map(|_| rnd(&mut s)).collect();
        let w2: Vec<f32> = (0..n_out * n2).map(|_| rnd(&mut s)).collect();
        let x1: Vec<f32> = (0..m * n1).map(|_| rnd(&mut s)).collect();
        let x2: Vec<f32> = (0..m * n2).map(|_| rnd(&mut s)).collect();
        let p = PackedBf16::concat(&w1, n1, &w2, n2, n_out);
        let wide = p.n_in;
        assert_eq!(wide % 32, 0);
        let x: Vec<f32> = (0..m)
            .flat_map(|r| {
                x1[r * n1..(r + 1) * n1].iter().chain(&x2[r * n2..(r + 1) * n2]).copied().chain(std::iter::repeat_n(0.0, wide - n1 - n2)).collect::<Vec<_>>()
            })
            .collect();
        let mut want = vec![0f32; m * n_out];
        p.apply(&mut want, false, &x, m);
        let mut got = vec![f32::NAN; m * n_out];
        p.apply_concat(&mut got, false, &x1, n1, &x2, n2, m);
        assert!(got.iter().zip(&want).all(|(a, b)| a.to_bits() == b.to_bits()), "{m} rows, {n1} + {n2}");
        // And the rounded product of the two maps.
        let r = |v: f32| from_bf16(to_bf16(v)) as f64;
        for i in [0, m / 2, m - 1] {
            for o in [0, n_out - 1] {
                let e: f64 =
                    (0..n1).map(|d| r(x1[i * n1 + d]) * r(w1[o * n1 + d])).sum::<f64>() + (0..n2).map(|d| r(x2[i * n2 + d]) * r(w2[o * n2 + d])).sum::<f64>();
                assert!((got[i * n_out + o] as f64 - e).abs() < 1e-4, "row {i} column {o}");
            }
        }
    }
}

/// One thread, 2400 rows through a 512 × 512 map: the vector kernel and
/// the tile path (`cargo test --release -- --ignored bf16_throughput
/// --nocapture`).
#[test]
#[ignore]
fn bf16_throughput() {
    if !available() {
        return;
    }
    let (m, n, k) = (2400, 512, 512);
    let mut s = 9;
    let w: Vec<f32> = (0..n * k).map(|_| rnd(&mut s)).collect();
    let x: Vec<f32> = (0..m * k).map(|_| rnd(&mut s)).collect();
    let p = PackedBf16::new(&w, n, k);
    let mut y = vec![0f32; m * n];
    for amx in [false, true] {
        if amx && !crate::model::kernels::amx::available() {
            continue;
        }
        let mut best = f64::INFINITY;
        for _ in 0..10 {
            let t = std::time::Instant::now();
            p.product(&mut y, n, false, &x, k, m, amx);
            best = best.min(t.elapsed().as_secs_f64());
        }
        eprintln!("tiles {amx}: {:.2} ms, {:.1} GFLOP/s", best * 1e3, 2.0 * (m * n * k) as f64 / best / 1e9);
    }
    // 7 rows through 16 different weights (an optimisation step's
    // products at the keys), streamed from memory as there.
    let ps: Vec<PackedBf16> = (0..16).map(|i| PackedBf16::new(&vec![0.01f32 * i as f32; n * k], n, k)).collect();
    let (x7, mut y7) = (vec![0.5f32; 7 * k], vec![0f32; 7 * n]);
    let mut best = f64::INFINITY;
    for _ in 0..20 {
        let t = std::time::Instant::now();
        for p in &ps {
            p.apply(&mut y7, false, &x7, 7);
        }
        best = best.min(t.elapsed().as_secs_f64());
    }
    eprintln!("7 rows, 16 weights streamed: {:.3} ms for 16 products, {:.1} GFLOP/s", best * 1e3, 16.0 * 2.0 * (7 * n * k) as f64 / best / 1e9);
}

/// Inputs with a ReLU's zeros on the vector kernel: skipping the pairs that
/// are zero in every row of a tile changes no bit of the product, whether a
/// tile's list is short, too long to use or empty.
#[test]
fn skipping_zero_inputs_changes_no_bit() {
    if !available() {
        eprintln!("no AVX512_BF16 here: the bf16 kernel is not used");
        return;
    }
    let mut s = 9;
    for (m, n_out, n_in) in [(40, 70, 512), (13, 33, 19), (7, 512, 512), (1, 6, 100)] {
        let w: Vec<f32> = (0..n_out * n_in).map(|_| rnd(&mut s)).collect();
        let mut x = vec![0f32; m * n_in];
        for r in 0..m {
            for c in 0..n_in {
                let v = rnd(&mut s);
                // Rows 0..12 share their zeros, 12..24 scatter them, 24..30
                // are all zero, the rest dense.
                x[r * n_in + c] = match r {
                    0..12 if (c / 2 * 7919) % 5 < 3 => 0.0,
                    12..24 if v < 0.0 => 0.0,
                    24..30 => 0.0,
                    _ => v,
                };
            }
        }
        let dense = PackedBf16::new(&w, n_out, n_in);
        let sparse = PackedBf16::new(&w, n_out, n_in).skipping_zero_inputs();
        let (mut a, mut b) = (vec![f32::NAN; m * n_out], vec![f32::NAN; m * n_out]);
        // The vector kernel, as on a CPU without the tile unit.
        dense.product(&mut a, n_out, false, &x, n_in, m, false);
        sparse.product(&mut b, n_out, false, &x, n_in, m, false);
        assert!(a.iter().zip(&b).all(|(a, b)| a.to_bits() == b.to_bits()), "{m}×{n_in}·{n_in}×{n_out}: sparse differs");
    }
}

/// The vector kernel on 2400 rows of a ReLU-like input (half the columns
/// zero, mostly the same ones in neighbouring rows), with and without
/// skipping the zeros:
/// `cargo test --release --lib bf16gemm::tests::sparse_throughput -- --ignored --nocapture`.
#[test]
#[ignore]
fn sparse_throughput() {
    if !available() {
        return;
    }
    let (m, n, k) = (2400, 512, 512);
    let mut s = 3;
    let w: Vec<f32> = (0..n * k).map(|_| rnd(&mut s)).collect();
    let x: Vec<f32> = (0..m * k).map(|i| if ((i % k) / 2 * 7919 + (i / k) / 40) % 2 == 0 { 0.0 } else { rnd(&mut s).abs() }).collect();
    let dense = PackedBf16::new(&w, n, k);
    let sparse = PackedBf16::new(&w, n, k).skipping_zero_inputs();
    let mut y = vec![0f32; m * n];
    for (label, p) in [("every pair", &dense), ("skipping zero pairs", &sparse)] {
        let mut best = f64::INFINITY;
        for _ in 0..10 {
            let t = std::time::Instant::now();
            p.product(&mut y, n, false, &x, k, m, false);
            best = best.min(t.elapsed().as_secs_f64());
        }
        eprintln!("{label}: {:.2} ms on one core", best * 1e3);
    }
}
