use std::sync::Arc;

use super::*;
use candle_core::{Device, Tensor, Var};

use crate::model::kernels::reduced;

#[test]
fn matches_the_autograd_decoder_values_and_gradients() {
    let mut cfg = Config::cpu(4, vec![None, Some(0), Some(1), Some(1)]);
    cfg.width = 32;
    cfg.z_local = 8;
    cfg.z_global = 4;
    let vm = candle_nn::VarMap::new();
    let dec = Decoder::load(crate::model::init::seeded(&vm, 9), &cfg).unwrap();
    let fast = Arc::new(FastDecoder::new(&dec).unwrap());
    let t = [0.0f32, 0.13, 0.5, 0.91];
    let zl = Var::from_tensor(&Tensor::randn(0f32, 1.0, (1, 8), &Device::Cpu).unwrap()).unwrap();
    let zg = Var::from_tensor(&Tensor::randn(0f32, 1.0, (1, 4), &Device::Cpu).unwrap()).unwrap();
    let tt = Tensor::from_vec(t.to_vec(), (1, 4, 1), &Device::Cpu).unwrap();
    let weights = Tensor::randn(0f32, 1.0, (4, 4 * 6 + 6), &Device::Cpu).unwrap();
    // Autograd reference.
    let zt = dec.z_terms(zl.as_tensor(), zg.as_tensor()).unwrap();
    let out = dec.forward(&tt, &zt).unwrap();
    let cat = Tensor::cat(&[out.local.reshape((4, 24)).unwrap(), out.orient.reshape((4, 6)).unwrap()], 1).unwrap();
    let g1 = (cat.clone() * &weights).unwrap().sum_all().unwrap().backward().unwrap();
    // Fast path.
    let (l, o) = decode(&fast, &t, zl.as_tensor(), zg.as_tensor(), Precision::Exact).unwrap();
    let cat2 = Tensor::cat(&[l.reshape((4, 24)).unwrap(), o.clone()], 1).unwrap();
    let d = (&cat - &cat2).unwrap().abs().unwrap().max_all().unwrap().to_scalar::<f32>().unwrap();
    assert!(d < 1e-4, "values differ by {d}");
    // The inference-only path (display decodes) gives the same values.
    let (zlv, zgv): (Vec<f32>, Vec<f32>) = (zl.as_tensor().flatten_all().unwrap().to_vec1().unwrap(), zg.as_tensor().flatten_all().unwrap().to_vec1().unwrap());
    let (li, oi) = fast.decode(&t, &zlv, &zgv).unwrap();
    let (lv, ov): (Vec<f32>, Vec<f32>) = (l.flatten_all().unwrap().to_vec1().unwrap(), o.flatten_all().unwrap().to_vec1().unwrap());
    let di = li.iter().zip(&lv).chain(oi.iter().zip(&ov)).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
    assert!(di < 1e-5 && li.len() == lv.len() && oi.len() == ov.len(), "inference path differs by {di}");
    // A long decode (past the size where rows split over cores): the
    // packed kernel and the portable path agree.
    let portable = FastDecoder::build(&dec, false).unwrap();
    let long: Vec<f32> = (0..4500).map(|i| i as f32 / 4499.0).collect();
    let (la, oa) = fast.decode(&long, &zlv, &zgv).unwrap();
    let (lb, ob) = portable.decode(&long, &zlv, &zgv).unwrap();
    let dl = la.iter().zip(&lb).chain(oa.iter().zip(&ob)).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
    assert!(dl < 1e-4 && la.len() == 4500 * 24 && oa.len() == 4500 * 6, "packed and portable decodes differ by {dl}");
    // Reduced-precision hidden products (bf16 or 16-bit integers): close
    // to f32, and taken where the path has them.
    let (lf, of) = fast.decode_with(&long, &zlv, &zgv, Precision::Fast).unwrap();
    let df = la.iter().zip(&lf).chain(oa.iter().zip(&of)).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
    assert!(df < 0.05, "reduced-precision decode differs from f32 by {df}");
    assert_eq!(df > 0.0, reduced::available(), "reduced path taken: {}", df > 0.0);
    let (lp, op) = portable.decode_with(&long, &zlv, &zgv, Precision::Fast).unwrap();
    assert!(lp == lb && op == ob, "without packed weights Fast is the f32 path");
    // 150 samples: past the size where blocks of rows go to their own cores.
    let many: Vec<f32> = (0..150).map(|i| i as f32 / 149.0).collect();
    let tm = Tensor::from_vec(many.clone(), (1, 150, 1), &Device::Cpu).unwrap();
    let wm = Tensor::randn(0f32, 1.0, (150, 4 * 6 + 6), &Device::Cpu).unwrap();
    let om = dec.forward(&tm, &dec.z_terms(zl.as_tensor(), zg.as_tensor()).unwrap()).unwrap();
    let cm = Tensor::cat(&[om.local.reshape((150, 24)).unwrap(), om.orient.reshape((150, 6)).unwrap()], 1).unwrap();
    let ga = (cm * &wm).unwrap().sum_all().unwrap().backward().unwrap();
    let gb = (decode_rows(&fast, &many, zl.as_tensor(), zg.as_tensor(), Precision::Exact).unwrap() * &wm).unwrap().sum_all().unwrap().backward().unwrap();
    for v in [&zl, &zg] {
        let (a, b) = (ga.get(v.as_tensor()).unwrap(), gb.get(v.as_tensor()).unwrap());
        let d = (a - b).unwrap().abs().unwrap().max_all().unwrap().to_scalar::<f32>().unwrap();
        let s = a.abs().unwrap().max_all().unwrap().to_scalar::<f32>().unwrap();
        assert!(d < 1e-3 * s.max(1.0), "150 samples: gradients differ by {d} (scale {s})");
    }
    let g2 = (cat2 * &weights).unwrap().sum_all().unwrap().backward().unwrap();
    for v in [&zl, &zg] {
        let a = g1.get(v.as_tensor()).unwrap();
        let b = g2.get(v.as_tensor()).unwrap();
        let d = (a - b).unwrap().abs().unwrap().max_all().unwrap().to_scalar::<f32>().unwrap();
        let s = a.abs().unwrap().max_all().unwrap().to_scalar::<f32>().unwrap();
        assert!(d < 1e-3 * s.max(1.0), "gradients differ by {d} (scale {s})");
    }
}
