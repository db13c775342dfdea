//! Property tests: every rotation form round-trips.

use glam::{Mat3, Quat, Vec3};
use nemf::motion::rotation::*;
use proptest::prelude::*;

fn quat() -> impl Strategy<Value = Quat> {
    (-1.0f32..1.0, -1.0f32..1.0, -1.0f32..1.0, -1.0f32..1.0)
        .prop_filter("non-zero", |(x, y, z, w)| x * x + y * y + z * z + w * w > 1e-3)
        .prop_map(|(x, y, z, w)| Quat::from_xyzw(x, y, z, w).normalize())
}

proptest! {
    #[test]
    fn euler_round_trip(q in quat(), order in 0usize..6) {
        let o = EulerOrder::parse(EulerOrder::ALL[order]).unwrap();
        let back = o.to_quat(o.from_quat(q));
        prop_assert!(geodesic(q, back) < 1e-3, "{:?} {:?}", q, back);
    }

    #[test]
    fn euler_angles_reproduce(a in -179.0f32..179.0, b in -89.0f32..89.0, c in -179.0f32..179.0, order in 0usize..6) {
        let o = EulerOrder::parse(EulerOrder::ALL[order]).unwrap();
        let q = o.to_quat([a, b, c]);
        let e = o.from_quat(q);
        prop_assert!(geodesic(o.to_quat(e), q) < 1e-3);
    }

    #[test]
    fn sixd_round_trip(q in quat()) {
        let back = sixd_to_quat(&quat_to_6d(q));
        prop_assert!(geodesic(q, back) < 1e-4);
    }

    #[test]
    fn sixd_orthonormalises_noisy_input(q in quat(), n in prop::array::uniform6(-0.1f32..0.1)) {
        let mut d = quat_to_6d(q);
        for i in 0..6 { d[i] += n[i]; }
        let m = sixd_to_mat(&d);
        prop_assert!((m.determinant() - 1.0).abs() < 1e-4);
        let mtm = m.transpose() * m;
        prop_assert!(mtm.abs_diff_eq(Mat3::IDENTITY, 1e-4));
    }

    #[test]
    fn matrix_round_trip(q in quat()) {
        let back = Quat::from_mat3(&Mat3::from_quat(q));
        prop_assert!(geodesic(q, back) < 1e-4);
    }

    #[test]
    fn rotvec_round_trip(q in quat()) {
        let back = rotvec_to_quat(quat_to_rotvec(q));
        prop_assert!(geodesic(q, back) < 1e-4);
        prop_assert!(quat_to_rotvec(q).length() <= std::f32::consts::PI + 1e-4);
    }

    #[test]
    fn geodesic_is_a_metric(a in quat(), b in quat(), c in quat()) {
        prop_assert!((geodesic(a, b) - geodesic(b, a)).abs() < 1e-4);
        prop_assert!(geodesic(a, c) <= geodesic(a, b) + geodesic(b, c) + 1e-3);
        prop_assert!(geodesic(a, b) <= std::f32::consts::PI + 1e-4);
    }

    #[test]
    fn slerp_endpoints_and_midpoint(a in quat(), b in quat(), t in 0.0f32..1.0) {
        prop_assert!(geodesic(slerp(a, b, 0.0), a) < 1e-3);
        prop_assert!(geodesic(slerp(a, b, 1.0), b) < 1e-3);
        let m = slerp(a, b, t);
        let total = geodesic(a, b);
        prop_assert!((geodesic(a, m) - t * total).abs() < 2e-3);
    }

    #[test]
    fn heading_is_a_pure_yaw(q in quat()) {
        if let Some(h) = heading(q, Vec3::Z, Vec3::Y) {
            let axis_angle = h.to_axis_angle();
            prop_assert!(axis_angle.1.abs() < 1e-4 || axis_angle.0.cross(Vec3::Y).length() < 1e-3);
        }
    }
}
