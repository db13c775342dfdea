use super::{PackedI16, cpu_has_it, range_for};

/// A small deterministic generator (xorshift), values in [−1, 1).
fn values(n: usize, seed: u64) -> Vec<f32> {
    let mut s = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1;
    (0..n)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 40) as f32 / (1u64 << 23) as f32 - 1.0
        })
        .collect()
}

/// The plain product of the same rounding: weights per column and inputs
/// per row to ±M (ties to even), integer sums in i64, scaled in f32 in the
/// kernel's order.
fn reference(w: &[f32], n_out: usize, n_in: usize, x: &[f32], ldx: usize, m: usize, y0: Option<&[f32]>) -> Vec<f32> {
    let range = range_for(n_in.next_multiple_of(2));
    let quant = |v: &[f32]| -> (Vec<i64>, f32, f32) {
        let top = v.iter().fold(0f32, |a, b| a.max(b.abs()));
        if top == 0.0 {
            return (vec![0; v.len()], 0.0, 0.0);
        }
        let inv = range as f32 / top;
        (v.iter().map(|x| ((x * inv).round_ties_even() as i64).clamp(-(range as i64), range as i64)).collect(), inv, top / range as f32)
    };
    let cols: Vec<(Vec<i64>, f32)> = (0..n_out).map(|o| quant(&w[o * n_in..(o + 1) * n_in])).map(|(q, _, s)| (q, s)).collect();
    let mut y = vec![0f32; m * n_out];
    for r in 0..m {
        let (q, _, rs) = quant(&x[r * ldx..r * ldx + n_in]);
        for (o, (wq, cs)) in cols.iter().enumerate() {
            let acc: i64 = q.iter().zip(wq).map(|(a, b)| a * b).sum();
            assert!(acc.abs() <= i32::MAX as i64);
            let v = (acc as i32 as f32) * (cs * rs);
            y[r * n_out + o] = y0.map_or(v, |y0| y0[r * n_out + o] + v);
        }
    }
    y
}

/// Inputs as a ReLU leaves them: about half exactly zero, neighbouring rows
/// zero mostly in the same columns, some rows all zero.
fn relu_rows(m: usize, ldx: usize, seed: u64) -> Vec<f32> {
    let mut x = values(m * ldx + 64, seed);
    let mask = values(ldx + 64, seed + 1);
    for (i, v) in x.iter_mut().enumerate() {
        let (r, c) = (i / ldx, i % ldx);
        if mask[c] < 0.0 || *v < -0.8 || r % 7 == 5 {
            *v = 0.0;
        } else {
            *v = v.abs() * 3.0;
        }
    }
    x
}

#[test]
fn matches_the_plain_product_of_the_same_rounding_bit_for_bit() {
    if !cpu_has_it() {
        eprintln!("no AVX2: nothing to check");
        return;
    }
    for (n_out, n_in, m, seed) in [(40, 37, 13, 1u64), (512, 512, 12, 2), (16, 2, 1, 3), (33, 129, 7, 4), (132, 512, 6, 5), (7, 960, 5, 6)] {
        let w = values(n_out * n_in, seed + 100);
        for sparse in [false, true] {
            let p = PackedI16::new(&w, n_out, n_in);
            let p = if sparse { p.skipping_zero_inputs() } else { p };
            let x = relu_rows(m, n_in, seed);
            let dense_x = values(m * n_in, seed + 7);
            for x in [&x, &dense_x] {
                let want = reference(&w, n_out, n_in, x, n_in, m, None);
                let mut y = vec![f32::NAN; m * n_out];
                p.apply(&mut y, false, x, m);
                assert_eq!(
                    y.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                    want.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                    "{n_out}×{n_in}, {m} rows, sparse {sparse}"
                );
                // Accumulating, and split over two threads.
                let y0 = values(m * n_out, seed + 9);
                let want = reference(&w, n_out, n_in, x, n_in, m, Some(&y0));
                let mut y = y0.clone();
                p.apply_small(&mut y, true, x, m);
                assert_eq!(y, want, "{n_out}×{n_in} accumulated, sparse {sparse}");
            }
        }
    }
}

#[test]
fn overlapping_rows_and_strided_outputs() {
    if !cpu_has_it() {
        return;
    }
    // A convolution's rows: row r starts ni values after row r − 1 and reads k·ni.
    let (ni, k, m, n_out) = (11, 5, 9, 20);
    let n_in = ni * k;
    let w = values(n_out * n_in, 31);
    let x = values((m + k) * ni, 32);
    let p = PackedI16::new(&w, n_out, n_in);
    let want = reference(&w, n_out, n_in, &x, ni, m, None);
    let ldy = n_out + 3;
    let mut y = vec![0f32; m * ldy];
    p.apply_strided(&mut y, ldy, false, &x, ni, m);
    for r in 0..m {
        assert_eq!(&y[r * ldy..r * ldy + n_out], &want[r * n_out..(r + 1) * n_out], "row {r}");
        assert!(y[r * ldy + n_out..(r + 1) * ldy].iter().all(|v| *v == 0.0), "row {r}'s padding untouched");
    }
}

#[test]
fn close_to_the_f32_product() {
    if !cpu_has_it() {
        return;
    }
    let (n_out, n_in, m) = (512, 512, 24);
    let w = values(n_out * n_in, 41);
    let x = relu_rows(m, n_in, 42);
    let mut y = vec![0f32; m * n_out];
    PackedI16::new(&w, n_out, n_in).skipping_zero_inputs().apply(&mut y, false, &x, m);
    for r in 0..m {
        for o in 0..n_out {
            let (mut exact, mut mag) = (0f64, 0f64);
            for i in 0..n_in {
                exact += x[r * n_in + i] as f64 * w[o * n_in + i] as f64;
                mag += (x[r * n_in + i] as f64 * w[o * n_in + i] as f64).abs();
            }
            // Each operand within half a step of 1/M of its row's or
            // column's largest: a few 1e-4 of the terms' magnitude.
            assert!((y[r * n_out + o] as f64 - exact).abs() <= 1e-3 * mag + 1e-6, "({r}, {o}): {} against {exact} (Σ|terms| {mag})", y[r * n_out + o]);
        }
    }
}

#[test]
fn non_finite_rows_give_nan_and_zero_rows_zero() {
    if !cpu_has_it() {
        return;
    }
    let (n_out, n_in) = (20, 8);
    let w = values(n_out * n_in, 51);
    let mut x = vec![0f32; 3 * n_in];
    x[n_in + 2] = f32::INFINITY;
    x[2 * n_in + 1] = 1.0;
    x[2 * n_in + 3] = f32::NAN;
    for p in [PackedI16::new(&w, n_out, n_in), PackedI16::new(&w, n_out, n_in).skipping_zero_inputs()] {
        let mut y = vec![1f32; 3 * n_out];
        p.apply(&mut y, false, &x, 3);
        assert!(y[..n_out].iter().all(|v| *v == 0.0), "a zero row");
        assert!(y[n_out..].iter().all(|v| v.is_nan()), "rows with an infinity or a NaN: {y:?}");
    }
}

#[test]
fn no_sum_can_overflow() {
    for depth in [2, 512, 514, 2640, 4950, 1 << 16] {
        let m = range_for(depth) as i64;
        assert!(depth as i64 * m * m <= i32::MAX as i64 && m <= i16::MAX as i64, "depth {depth}");
        assert!(depth as i64 * (m + 1) * (m + 1) > i32::MAX as i64 || m == i16::MAX as i64, "depth {depth}: the range could be larger");
    }
    assert_eq!(range_for(512), 2047);
}

/// The input of `sgemm::timing::sparse_throughput` through the 16-bit
/// kernel, every column against skipping the zeros, on one core:
/// `cargo test --release --lib i16gemm::tests::sparse_throughput -- --ignored --nocapture`.
#[test]
#[ignore]
fn sparse_throughput() {
    if !cpu_has_it() {
        return;
    }
    let (m, n, k) = (2400, 512, 512);
    let w: Vec<f32> = (0..n * k).map(|i| ((i * 7919) % 1000) as f32 / 1000.0 - 0.5).collect();
    let x: Vec<f32> = (0..m * k).map(|i| if ((i % k) * 7919 + (i / k) / 40) % 2 == 0 { 0.0 } else { ((i * 31) % 97) as f32 / 97.0 }).collect();
    let mut y = vec![0f32; m * n];
    let dense = PackedI16::new(&w, n, k);
    let sparse = PackedI16::new(&w, n, k).skipping_zero_inputs();
    for _ in 0..2 {
        for (label, p) in [("every column", &dense), ("skipping zeros", &sparse)] {
            let mut best = f64::INFINITY;
            for _ in 0..10 {
                let t = std::time::Instant::now();
                p.apply(&mut y, false, &x, m);
                best = best.min(t.elapsed().as_secs_f64());
            }
            eprintln!("i16 {label}: {:.2} ms", best * 1e3);
        }
    }
}
