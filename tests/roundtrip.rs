//! BVH export round trips: import → export → import keeps world positions.

mod common;

use nemf::motion::bvh;
use nemf::motion::rotation::EulerOrder;

#[test]
fn export_import_keeps_world_positions_in_original_orders() {
    let m = common::walk(90, 30.0);
    let text = bvh::write(&m, None);
    let back = bvh::parse(&text).unwrap();
    assert_eq!(back.skeleton.names(), m.skeleton.names());
    for (a, b) in m.skeleton.joints.iter().zip(&back.skeleton.joints) {
        assert_eq!(a.channels, b.channels, "{} keeps its channel order", a.name);
    }
    assert_eq!(back.skeleton.end_sites, m.skeleton.end_sites);
    let err = common::max_position_error(&m, &back);
    assert!(err < 1e-3, "max error {err}");
    // Second round trip is stable too.
    let again = bvh::parse(&bvh::write(&back, None)).unwrap();
    assert!(common::max_position_error(&m, &again) < 1e-3);
}

#[test]
fn export_in_every_order() {
    let m = common::walk(40, 30.0);
    for name in EulerOrder::ALL {
        let o = EulerOrder::parse(name).unwrap();
        let back = bvh::parse(&bvh::write(&m, Some(o))).unwrap();
        assert!(back.skeleton.joints.iter().all(|j| j.rotation_order() == o));
        let err = common::max_position_error(&m, &back);
        assert!(err < 1e-3, "{name}: {err}");
    }
}

#[test]
fn gimbal_lock_poses_round_trip() {
    let mut m = common::walk(10, 30.0);
    // ±90° on the middle axis of ZXY for every joint.
    for (i, q) in m.rotations.iter_mut().enumerate() {
        let s = if i % 2 == 0 { 1.0 } else { -1.0 };
        *q = glam::Quat::from_rotation_z(0.4) * glam::Quat::from_rotation_x(s * std::f32::consts::FRAC_PI_2) * glam::Quat::from_rotation_y(0.3);
    }
    let back = bvh::parse(&bvh::write(&m, None)).unwrap();
    let err = common::max_position_error(&m, &back);
    assert!(err < 1e-3, "{err}");
}

#[test]
fn save_is_atomic_and_leaves_no_temp_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("out.bvh");
    let m = common::walk(5, 30.0);
    bvh::save(&m, &path, None).unwrap();
    bvh::save(&m, &path, None).unwrap();
    let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(names.len(), 1, "{names:?}");
    assert_eq!(bvh::load(&path).unwrap().frames(), 5);
}
