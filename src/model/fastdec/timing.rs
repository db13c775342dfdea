use super::Precision;

/// The pieces `screenshots/jax_decoder_bench.py` times in JAX, here:
/// `cargo test --release --lib fastdec::timing -- --ignored --nocapture`.
#[test]
#[ignore]
fn decoder_pieces() {
    let prior = crate::model::prior::Prior::load_default().expect("shipped model");
    let dec = &prior.fast;
    let (zl, zg) = (vec![0.1f32; prior.meta.config.z_local], vec![0.1f32; prior.meta.config.z_global]);
    let best = |reps: usize, f: &mut dyn FnMut()| {
        (0..reps)
            .map(|_| {
                let t = std::time::Instant::now();
                f();
                t.elapsed().as_secs_f64() * 1e3
            })
            .fold(f64::INFINITY, f64::min)
    };
    let keys: Vec<f32> = (0..=120).step_by(20).map(|f| f as f32 / 127.0).collect();
    let out = dec.cfg.joints * 6 + 6;
    // NEMF_DECODE=exact or fast times one of them (for a profile).
    let only = std::env::var("NEMF_DECODE").ok();
    for precision in [Precision::Exact, Precision::Fast].into_iter().filter(|p| only.as_deref().is_none_or(|o| format!("{p:?}").eq_ignore_ascii_case(o))) {
        eprintln!("{precision:?}:");
        let ms_keys = best(3, &mut || {
            for _ in 0..600 {
                let (y, saved) = dec.forward(&keys, &zl, &zg, true, precision).unwrap();
                std::hint::black_box(dec.backward(&saved, &vec![1e-3; y.len()], keys.len(), precision).unwrap());
            }
        });
        let t128: Vec<f32> = (0..128).map(|f| f as f32 / 127.0).collect();
        let ms_128 = best(10, &mut || {
            let (_, saved) = dec.forward(&t128, &zl, &zg, true, precision).unwrap();
            std::hint::black_box(dec.backward(&saved, &vec![1e-3; 128 * out], 128, precision).unwrap());
        });
        let t64: Vec<f32> = (0..64).map(|f| f as f32 / 127.0).collect();
        let ms_64 = best(10, &mut || {
            let (_, saved) = dec.forward(&t64, &zl, &zg, true, precision).unwrap();
            std::hint::black_box(dec.backward(&saved, &vec![1e-3; 64 * out], 64, precision).unwrap());
        });
        let zlt = candle_core::Tensor::from_vec(zl.clone(), (1, zl.len()), &candle_core::Device::Cpu).unwrap();
        let zgt = candle_core::Tensor::from_vec(zg.clone(), (1, zg.len()), &candle_core::Device::Cpu).unwrap();
        let (vl, vg) = (candle_core::Var::from_tensor(&zlt).unwrap(), candle_core::Var::from_tensor(&zgt).unwrap());
        let ms_op = best(10, &mut || {
            let y = super::decode_rows(dec, &t128, vl.as_tensor(), vg.as_tensor(), precision).unwrap();
            std::hint::black_box(y.sum_all().unwrap().backward().unwrap());
        });
        eprintln!("64 rows one thread fwd+bwd {ms_64:.2} ms; 128 rows through the op {ms_op:.2} ms");
        let t2400: Vec<f32> = (0..2400).map(|f| f as f32 / 2399.0).collect();
        let ms_2400 = best(5, &mut || {
            std::hint::black_box(dec.decode_with(&t2400, &zl, &zg, precision).unwrap());
        });
        eprintln!(
            "{{\"decoder_fwd_bwd_7_keys_x600_ms\": {ms_keys:.1}, \"fwd_bwd_128_frames_ms\": {ms_128:.2}, \"decode_2400_frames_field_ms\": {ms_2400:.1}}}"
        );
    }
}

/// The 2400-frame display decode alone, 50 times, for a profile:
/// `perf record` on `cargo test --release --lib fastdec::timing::long_decode -- --ignored`.
#[test]
#[ignore]
fn long_decode() {
    let prior = crate::model::prior::Prior::load_default().expect("shipped model");
    let (zl, zg) = (vec![0.1f32; prior.meta.config.z_local], vec![0.1f32; prior.meta.config.z_global]);
    let t2400: Vec<f32> = (0..2400).map(|f| f as f32 / 2399.0).collect();
    let precision = if std::env::var("NEMF_DECODE").is_ok_and(|v| v == "exact") { Precision::Exact } else { Precision::Fast };
    let mut best = f64::INFINITY;
    for _ in 0..50 {
        let t = std::time::Instant::now();
        std::hint::black_box(prior.fast.decode_with(&t2400, &zl, &zg, precision).unwrap());
        best = best.min(t.elapsed().as_secs_f64() * 1e3);
    }
    eprintln!("2400-frame field, {precision:?}: best of 50 {best:.1} ms");
}
