use super::*;

#[test]
fn jacobi_diagonalises_a_symmetric_matrix() {
    let a = [4.0, 1.0, 2.0, 1.0, 3.0, 0.5, 2.0, 0.5, 5.0];
    let (vals, v) = sym_eig(&a, 3);
    // A v_k = λ_k v_k for every column.
    for k in 0..3 {
        for i in 0..3 {
            let av: f64 = (0..3).map(|j| a[i * 3 + j] * v[j * 3 + k]).sum();
            assert!((av - vals[k] * v[i * 3 + k]).abs() < 1e-9);
        }
    }
    let s = sqrt_psd(&a, 3);
    let back = matmul(&s, &s, 3);
    for (x, y) in back.iter().zip(&a) {
        assert!((x - y).abs() < 1e-9);
    }
}

#[test]
fn frechet_distance_of_known_gaussians() {
    // Same covariance: only the mean term remains.
    let c = [2.0, 0.3, 0.3, 1.0];
    assert!((frechet(&[0.0, 0.0], &c, &[3.0, 4.0], &c) - 25.0).abs() < 1e-9);
    // Diagonal covariances: Σ (σ₁ − σ₂)².
    let d = frechet(&[0.0, 0.0], &[4.0, 0.0, 0.0, 9.0], &[0.0, 0.0], &[1.0, 0.0, 0.0, 1.0]);
    assert!((d - (1.0 + 4.0)).abs() < 1e-9, "{d}");
    assert!(frechet(&[1.0, 2.0], &c, &[1.0, 2.0], &c).abs() < 1e-9);
}

#[test]
fn features_constant_in_training_are_zeroed() {
    // Dim 0 never varied in training (std at the floor), dim 1 did.
    let norm = Normalizer { mean: vec![0.5, 2.0], std: vec![STD_FLOOR, 4.0] };
    let mut rows = vec![0.5, 2.0, 0.52, 10.0, 0.5, -2.0];
    normalise(&norm, &mut rows);
    assert_eq!(rows, vec![0.0, 0.0, 0.0, 2.0, 0.0, -1.0]);
}

#[test]
fn diversity_is_the_mean_pair_distance() {
    let same = vec![vec![1.0, 1.0]; 10];
    assert_eq!(diversity(&same, 5, 0), 0.0);
    let spread: Vec<Vec<f64>> = (0..10).map(|i| vec![if i % 2 == 0 { 0.0 } else { 3.0 }, 0.0]).collect();
    let d = diversity(&spread, 50, 1);
    assert!(d > 0.5 && d < 3.0, "{d}");
}
