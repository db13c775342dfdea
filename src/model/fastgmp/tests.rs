use super::*;
use crate::model::gmp::GmpConfig;
use candle_core::{Device, Tensor};

/// Both paths on the same input, for tests.
fn compare(g: &Gmp, x: &Tensor) -> Result<Option<f32>> {
    let Some(f) = FastGmp::new(g)? else { return Ok(None) };
    let (_, t, _) = x.dims3()?;
    let want: Vec<f32> = g.forward(x)?.flatten_all()?.to_vec1()?;
    let got = f.forward(&x.flatten_all()?.to_vec1()?, t, Precision::Exact);
    Ok(Some(want.iter().zip(&got).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max)))
}

#[test]
fn matches_the_candle_predictor() {
    let parents = vec![None, Some(0), Some(1), Some(1), Some(0)];
    let mut cfg = GmpConfig::cpu(5, parents);
    cfg.conv_channels = vec![24, 16];
    cfg.kernel = 5;
    let vm = candle_nn::VarMap::new();
    let g = Gmp::load(crate::model::init::seeded(&vm, 3), &cfg).unwrap();
    let x = Tensor::randn(0f32, 1.0, (1, 37, 5 * 15), &Device::Cpu).unwrap();
    match compare(&g, &x).unwrap() {
        Some(d) => assert!(d < 1e-3, "predictor outputs differ by {d}"),
        None => eprintln!("no AVX-512 here: the candle predictor is used"),
    }
}

#[test]
fn prelu_slope_is_the_branch_on_the_sign() {
    for y in [-2.5f32, -1e-30, -0.0, 0.0, 1e-30, 3.0, f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
        let want = if y >= 0.0 { 1.0 } else { 0.25 };
        assert_eq!(prelu_slope(y, 0.25).to_bits(), (want as f32).to_bits(), "y = {y}");
    }
}

#[test]
fn input_gradient_matches_autograd() {
    let parents = vec![None, Some(0), Some(1), Some(1), Some(0)];
    let mut cfg = GmpConfig::cpu(5, parents);
    cfg.conv_channels = vec![24, 16];
    cfg.kernel = 5;
    let vm = candle_nn::VarMap::new();
    let g = Gmp::load(crate::model::init::seeded(&vm, 4), &cfg).unwrap();
    let Some(f) = FastGmp::new(&g).unwrap() else {
        eprintln!("no AVX-512 here: the candle predictor is used");
        return;
    };
    let f = Arc::new(f);
    // Seeded normal values, so the bf16 bounds below are checked on the
    // same inputs every run.
    use rand::SeedableRng;
    use rand_distr::Distribution;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let mut normal = |shape: (usize, usize, usize)| {
        let v: Vec<f32> = (0..shape.0 * shape.1 * shape.2).map(|_| rand_distr::StandardNormal.sample(&mut rng)).collect();
        Tensor::from_vec(v, shape, &Device::Cpu).unwrap()
    };
    // Long enough that the convolutions split rows over cores.
    for t in [37, 150] {
        let x = candle_core::Var::from_tensor(&normal((1, t, 5 * 15))).unwrap();
        let w = normal((1, t, 4));
        let a = (g.forward(x.as_tensor()).unwrap() * &w).unwrap().sum_all().unwrap().backward().unwrap();
        let y = forward(&f, x.as_tensor(), Precision::Exact).unwrap();
        let dv = (&y - g.forward(x.as_tensor()).unwrap()).unwrap().abs().unwrap().max_all().unwrap().to_scalar::<f32>().unwrap();
        assert!(dv < 1e-3, "T = {t}: values differ by {dv}");
        let b = (y * &w).unwrap().sum_all().unwrap().backward().unwrap();
        let (ga, gb) = (a.get(x.as_tensor()).unwrap(), b.get(x.as_tensor()).unwrap());
        let d = (ga - gb).unwrap().abs().unwrap().max_all().unwrap().to_scalar::<f32>().unwrap();
        let s = ga.abs().unwrap().max_all().unwrap().to_scalar::<f32>().unwrap();
        assert!(s > 1e-3 && d < 1e-3 * s.max(1.0), "T = {t}: input gradients differ by {d} (scale {s})");
        // Reduced-precision products (bf16 or 16-bit integers): values and
        // gradients close to f32's as a whole (relative L2: single elements
        // of a gradient through GroupNorm can lose more than three digits),
        // and taken where the path has them.
        let rel = |a: &Tensor, b: &Tensor| -> f32 {
            let d = (a - b).unwrap().sqr().unwrap().sum_all().unwrap().to_scalar::<f32>().unwrap().sqrt();
            d / a.sqr().unwrap().sum_all().unwrap().to_scalar::<f32>().unwrap().sqrt().max(1e-12)
        };
        let yt = g.forward(x.as_tensor()).unwrap();
        let yf = forward(&f, x.as_tensor(), Precision::Fast).unwrap();
        let rv = rel(&yt, &yf);
        assert!(rv < 0.02, "T = {t}: reduced-precision values differ by {rv} (relative L2)");
        assert_eq!(rv > 1e-5, crate::model::kernels::reduced::available(), "T = {t}: reduced path taken where it exists ({rv})");
        let c = (yf * &w).unwrap().sum_all().unwrap().backward().unwrap();
        let rg = rel(ga, c.get(x.as_tensor()).unwrap());
        eprintln!("T = {t}: reduced-precision relative L2 error: values {rv:.2e}, input gradient {rg:.2e}");
        // Measured over 30 random draws: 0.8–5.6 % (this small random net's
        // GroupNorm over few channels amplifies rounding more than the
        // trained predictor does; `nemf eval precision` measures that).
        assert!(rg < 0.1, "T = {t}: reduced-precision input gradients differ by {rg} (relative L2)");
    }
}

/// The shipped predictor's forward and input gradient at one model window
/// (what re-navigation and the root stage run every iteration), beside the
/// decoder's in `fastdec::timing`:
/// `cargo test --release --lib fastgmp::tests::timing -- --ignored --nocapture`.
#[test]
#[ignore]
fn timing() {
    let prior = crate::model::prior::Prior::load_default().expect("shipped model");
    let Some(f) = prior.fast_gmp.clone() else {
        eprintln!("no packed kernel here: the candle predictor is used");
        return;
    };
    let t = prior.window();
    let x: Vec<f32> = (0..t * f.n_in).map(|i| ((i * 7919) % 101) as f32 / 50.0 - 1.0).collect();
    for precision in [Precision::Exact, Precision::Fast] {
        let best = (0..10)
            .map(|_| {
                let s = std::time::Instant::now();
                let (y, saved) = f.forward_saving(&x, t, precision);
                std::hint::black_box(f.backward(&saved, &vec![1e-3; y.len()]));
                s.elapsed().as_secs_f64() * 1e3
            })
            .fold(f64::INFINITY, f64::min);
        eprintln!(
            "{{\"precision\": \"{precision:?}\", \"simd\": \"{}\", \"gmp_fwd_bwd_{t}_frames_ms\": {best:.2}}}",
            crate::model::kernels::simd::level().name()
        );
    }
}
