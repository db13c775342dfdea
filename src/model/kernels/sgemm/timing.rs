#[test]
#[ignore]
fn throughput_few_rows() {
    if !super::available() {
        return;
    }
    // 7 rows through 16 different 512 × 512 weights (the decoder at the keys).
    let (m, n, k) = (7, 512, 512);
    let ps: Vec<super::Packed> = (0..16).map(|i| super::Packed::new(&vec![0.01f32 * i as f32; n * k], n, k)).collect();
    let x = vec![0.5f32; m * k];
    let mut y = vec![0f32; m * n];
    for (label, count) in [("one weight (cache)", 1), ("16 weights (streamed)", 16)] {
        let mut best = f64::INFINITY;
        for _ in 0..20 {
            let t = std::time::Instant::now();
            for _ in 0..16 / count {
                for p in &ps[..count] {
                    p.apply(&mut y, false, &x, m, 1);
                }
            }
            best = best.min(t.elapsed().as_secs_f64());
        }
        eprintln!("{label}: {:.3} ms for 16 products, {:.1} GFLOP/s", best * 1e3, 16.0 * 2.0 * (m * n * k) as f64 / best / 1e9);
    }
}

/// 2400 rows of a ReLU-like input (half the columns zero, mostly the
/// same ones in neighbouring rows) on one core, every column against
/// skipping the zeros, on each vector path the CPU has:
/// `cargo test --release --lib sgemm::timing::sparse_throughput -- --ignored --nocapture`.
#[test]
#[ignore]
fn sparse_throughput() {
    use crate::model::kernels::simd::Simd;
    let (m, n, k) = (2400, 512, 512);
    let w: Vec<f32> = (0..n * k).map(|i| ((i * 7919) % 1000) as f32 / 1000.0 - 0.5).collect();
    let x: Vec<f32> = (0..m * k).map(|i| if ((i % k) * 7919 + (i / k) / 40) % 2 == 0 { 0.0 } else { ((i * 31) % 97) as f32 / 97.0 }).collect();
    let mut y = vec![0f32; m * n];
    for path in [Simd::Avx512, Simd::Avx2, Simd::Neon].into_iter().filter(|p| p.supported()) {
        let dense = super::Packed::for_path(&w, n, k, path);
        let sparse = super::Packed::for_path(&w, n, k, path).skipping_zero_inputs();
        for _ in 0..2 {
            for (label, p) in [("every column", &dense), ("skipping zeros", &sparse)] {
                let mut best = f64::INFINITY;
                for _ in 0..10 {
                    let t = std::time::Instant::now();
                    p.apply(&mut y, false, &x, m, 1);
                    best = best.min(t.elapsed().as_secs_f64());
                }
                eprintln!("{path:?} {label}: {:.2} ms", best * 1e3);
            }
        }
    }
}

#[test]
#[ignore]
fn throughput() {
    if !super::available() {
        return;
    }
    let (m, n, k) = (2400, 512, 512);
    let w = vec![0.01f32; n * k];
    let x = vec![0.5f32; m * k];
    let p = super::Packed::new(&w, n, k);
    let mut y = vec![0f32; m * n];
    for threads in [1, 2] {
        let mut best = f64::INFINITY;
        for _ in 0..10 {
            let t = std::time::Instant::now();
            p.apply(&mut y, false, &x, m, threads);
            best = best.min(t.elapsed().as_secs_f64());
        }
        eprintln!("{threads} threads: {:.2} ms, {:.1} GFLOP/s", best * 1e3, 2.0 * (m * n * k) as f64 / best / 1e9);
    }
}
