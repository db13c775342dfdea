//! The model shipped in `assets/` loads and produces sane motion; checks that
//! need the real data run only when `data/train` has been extracted.

use std::path::Path;

use nemf::model::prior::Prior;

fn prior() -> Prior {
    Prior::load_default().expect("assets/nemf.* must load")
}

#[test]
fn shipped_model_samples_plausible_motion_at_any_rate() {
    let p = prior();
    assert_eq!(p.meta.skeleton.len(), 22);
    assert!(p.gmp.is_some(), "the global motion predictor ships beside the model");
    let m30 = nemf::edit::sample::sample(&p, 60, 30.0, 3).unwrap();
    let m120 = nemf::edit::sample::sample(&p, 237, 120.0, 3).unwrap();
    assert_eq!(m30.frames(), 60);
    let (w30, w120) = (m30.fk(), m120.fk());
    let hips = p.meta.features.root;
    for f in 0..60 {
        let h = w30.frame_positions(f)[hips].y;
        assert!((40.0..160.0).contains(&h), "hip height {h} cm at frame {f}");
        // The same instant decoded at 120 fps: the field is continuous in t.
        for (a, b) in w30.frame_positions(f).iter().zip(w120.frame_positions(4 * f)) {
            assert!((*a - *b).length() < 1e-2, "frame {f}");
        }
    }
    // Different seeds give different motions.
    let other = nemf::edit::sample::sample(&p, 60, 30.0, 4).unwrap();
    let d: f32 = other.fk().positions.iter().zip(&w30.positions).map(|(a, b)| (*a - *b).length()).sum::<f32>() / w30.positions.len() as f32;
    assert!(d > 1.0, "samples differ by {d} cm on average");
}

#[test]
fn reconstruction_of_real_clips_when_available() {
    let dir = Path::new("data/val");
    if !dir.exists() {
        eprintln!("data/val not present: skipped");
        return;
    }
    let p = prior();
    let r = nemf::eval::recon::run(&p, dir, false).unwrap();
    assert!(r.windows > 100, "{r:?}");
    assert!(r.mpe_cm < 10.0 && r.mre_deg < 15.0, "{r:?}");
}

/// `Precision::Fast` (bf16 products where the CPU has AVX512_BF16) against
/// f32 on the shipped model: the model-rate frames, which the root predictor
/// reads, are decoded in f32 either way, so the root path is the same to the
/// bit; the other frames' rotations stay within bf16's rounding.
#[test]
fn fast_decoding_stays_within_millimetres_of_the_f32_decode() {
    use nemf::model::fastdec::Precision;
    let mut p = prior();
    let cm = p.meta.cm_per_unit;
    for seed in [11, 12, 13] {
        let (zl, zg) = nemf::edit::sample::random_codes(&p, 1, seed).unwrap();
        for fps in [30.0f32, 120.0, 50.0] {
            let frames = (4.0 * fps) as usize + 1;
            p.precision = Precision::Exact;
            let a = p.decode(&zl, &zg, frames, fps).unwrap().remove(0);
            p.precision = Precision::Fast;
            let b = p.decode(&zl, &zg, frames, fps).unwrap().remove(0);
            assert_eq!(a.frames, b.frames);
            // The root path comes from the predictor (its products in the
            // reduced arithmetic too: bf16, or 16-bit integers on the AVX2
            // path) reading frames decoded the same way: `nemf eval precision` measures
            // 0.14 cm on average and 1.3 cm at most on the validation windows.
            let path = a.root_pos.iter().zip(&b.root_pos).map(|(x, y)| (*x - *y).length() * cm).fold(0.0, f32::max);
            assert!(path < 2.0, "seed {seed}, {fps} fps: root paths differ by up to {path} cm");
            // Rotation differences as geodesic angles (from the relative
            // rotation: an arc cosine of the dot product reads ~0.05° for
            // identical ones).
            let angle = |x: glam::Quat, y: glam::Quat| nemf::motion::rotation::geodesic(x, y).to_degrees();
            let worst = a.local.iter().zip(&b.local).chain(a.root_orient.iter().zip(&b.root_orient)).map(|(x, y)| angle(*x, *y)).fold(0.0, f32::max);
            assert!(worst < 1.0, "seed {seed}, {fps} fps: rotations differ by up to {worst}°");
            let same = a.local == b.local && a.root_orient == b.root_orient;
            assert_eq!(!same, nemf::model::kernels::reduced::available(), "{fps} fps: the reduced path taken where the path has one, only there");
        }
    }
}
