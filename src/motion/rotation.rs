//! Rotation conversions with BVH semantics.
//!
//! BVH lists rotation channels left to right and composes them as
//! `R = R1 · R2 · R3` (intrinsic order), which is what [`EulerOrder`] encodes.

use glam::{Mat3, Quat, Vec3};
use serde::{Deserialize, Serialize};

/// One rotation axis of a BVH channel.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Axis {
    X,
    Y,
    Z,
}

impl Axis {
    pub fn unit(self) -> Vec3 {
        match self {
            Axis::X => Vec3::X,
            Axis::Y => Vec3::Y,
            Axis::Z => Vec3::Z,
        }
    }
    pub fn index(self) -> usize {
        match self {
            Axis::X => 0,
            Axis::Y => 1,
            Axis::Z => 2,
        }
    }
    pub fn letter(self) -> char {
        match self {
            Axis::X => 'X',
            Axis::Y => 'Y',
            Axis::Z => 'Z',
        }
    }
}

/// The six Tait–Bryan orders; `ZXY` means `R = Rz · Rx · Ry`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct EulerOrder(pub [Axis; 3]);

impl EulerOrder {
    pub const ALL: [&'static str; 6] = ["XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"];

    /// Parses an order like `"ZXY"`; `None` unless it is a permutation of XYZ.
    pub fn parse(s: &str) -> Option<Self> {
        let s = s.trim().to_ascii_uppercase();
        let b = s.as_bytes();
        if b.len() != 3 {
            return None;
        }
        let mut axes = [Axis::X; 3];
        for (i, c) in b.iter().enumerate() {
            axes[i] = match c {
                b'X' => Axis::X,
                b'Y' => Axis::Y,
                b'Z' => Axis::Z,
                _ => return None,
            };
        }
        if axes[0] == axes[1] || axes[1] == axes[2] || axes[0] == axes[2] {
            return None;
        }
        Some(EulerOrder(axes))
    }

    pub fn name(&self) -> String {
        self.0.iter().map(|a| a.letter()).collect()
    }

    /// Angles in degrees, one per listed axis, composed left to right.
    pub fn to_quat(&self, deg: [f32; 3]) -> Quat {
        let mut q = Quat::IDENTITY;
        for (axis, a) in self.0.iter().zip(deg) {
            q *= Quat::from_axis_angle(axis.unit(), a.to_radians());
        }
        q
    }

    /// Inverse of [`EulerOrder::to_quat`], degrees. Works in f64 so that
    /// round trips stay well under 1e-3 of a unit even for long chains.
    pub fn from_quat(&self, q: Quat) -> [f32; 3] {
        let m = glam::DMat3::from_quat(glam::DQuat::from_xyzw(q.x as f64, q.y as f64, q.z as f64, q.w as f64));
        let [a0, a1, a2] = self.0;
        let (i, j, k) = (a0.index(), a1.index(), a2.index());
        // Sign of the permutation (i, j, k): +1 for cyclic orders.
        let sign = if (j + 3 - i) % 3 == 1 { 1.0 } else { -1.0 };
        let e = |r: usize, c: usize| m.col(c)[r];
        // For R = Ri(a) Rj(b) Rk(c): R[i][k] = sign·sin b, and the rest of
        // row i gives cos b; atan2 keeps b accurate near ±90° where asin is not.
        let sb = sign * e(i, k);
        let cb = (e(i, i) * e(i, i) + e(i, j) * e(i, j)).sqrt();
        let b = sb.atan2(cb);
        // a from column k while it is well conditioned (0 in gimbal lock),
        // then c from the residual Rk(c) = (Ri(a) Rj(b))ᵀ R, which absorbs
        // any error of a along the locked direction.
        let a = if cb > 1e-6 { (-sign * e(j, k)).atan2(e(k, k)) } else { 0.0 };
        let axis = |ax: Axis, ang: f64| glam::DMat3::from_axis_angle(ax.unit().as_dvec3(), ang);
        let r = (axis(a0, a) * axis(a1, b)).transpose() * m;
        let (p, q) = ((k + 1) % 3, (k + 2) % 3);
        let c = r.col(p)[q].atan2(r.col(p)[p]);
        [a.to_degrees() as f32, b.to_degrees() as f32, c.to_degrees() as f32]
    }
}

/// Continuous 6D form (Zhou et al. 2019): the first two columns of the matrix.
pub fn quat_to_6d(q: Quat) -> [f32; 6] {
    let m = Mat3::from_quat(q);
    let (a, b) = (m.x_axis, m.y_axis);
    [a.x, a.y, a.z, b.x, b.y, b.z]
}

/// Gram–Schmidt back from 6D; degenerate inputs give identity rather than NaN.
pub fn sixd_to_mat(d: &[f32]) -> Mat3 {
    let a = Vec3::new(d[0], d[1], d[2]);
    let b = Vec3::new(d[3], d[4], d[5]);
    let x = a.normalize_or_zero();
    if x == Vec3::ZERO {
        return Mat3::IDENTITY;
    }
    let y = (b - x * x.dot(b)).normalize_or_zero();
    if y == Vec3::ZERO {
        return Mat3::IDENTITY;
    }
    let z = x.cross(y);
    Mat3::from_cols(x, y, z)
}

pub fn sixd_to_quat(d: &[f32]) -> Quat {
    Quat::from_mat3(&sixd_to_mat(d)).normalize()
}

/// Geodesic angle between two rotations, radians in [0, π]. Uses atan2 on
/// the relative rotation: acos of the dot product loses ~1e-4 rad near zero.
pub fn geodesic(a: Quat, b: Quat) -> f32 {
    let d = a.inverse() * b;
    let v = Vec3::new(d.x, d.y, d.z).length();
    2.0 * v.atan2(d.w.abs())
}

/// SLERP along the shorter arc.
pub fn slerp(a: Quat, b: Quat, t: f32) -> Quat {
    let b = if a.dot(b) < 0.0 { -b } else { b };
    a.slerp(b, t).normalize()
}

/// Rotation as a scaled axis (log map), shortest arc.
pub fn quat_to_rotvec(q: Quat) -> Vec3 {
    let q = if q.w < 0.0 { -q } else { q };
    let v = Vec3::new(q.x, q.y, q.z);
    let s = v.length();
    if s < 1e-8 {
        return v * 2.0;
    }
    let angle = 2.0 * s.atan2(q.w);
    v / s * angle
}

pub fn rotvec_to_quat(v: Vec3) -> Quat {
    let a = v.length();
    if a < 1e-8 {
        return Quat::from_xyzw(v.x * 0.5, v.y * 0.5, v.z * 0.5, 1.0).normalize();
    }
    Quat::from_axis_angle(v / a, a)
}

/// Rotation about `up` that best describes where `q` points `forward`.
/// `None` when the forward axis is (nearly) parallel to up.
pub fn heading(q: Quat, forward: Vec3, up: Vec3) -> Option<Quat> {
    let f = q * forward;
    let f = f - up * up.dot(f);
    let base = forward - up * up.dot(forward);
    if f.length() < 1e-4 || base.length() < 1e-4 {
        return None;
    }
    Some(Quat::from_rotation_arc(base.normalize(), f.normalize()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bvh_order_composes_left_to_right() {
        let o = EulerOrder::parse("ZXY").unwrap();
        let q = o.to_quat([30.0, 40.0, 50.0]);
        let expect = Quat::from_rotation_z(30f32.to_radians()) * Quat::from_rotation_x(40f32.to_radians()) * Quat::from_rotation_y(50f32.to_radians());
        assert!(geodesic(q, expect) < 1e-5);
        // A rotation of 90° about Z alone maps X to Y.
        let q = EulerOrder::parse("ZYX").unwrap().to_quat([90.0, 0.0, 0.0]);
        assert!((q * Vec3::X - Vec3::Y).length() < 1e-6);
    }

    #[test]
    fn parse_rejects_bad_orders() {
        assert!(EulerOrder::parse("XXY").is_none());
        assert!(EulerOrder::parse("XY").is_none());
        assert!(EulerOrder::parse("XYW").is_none());
        assert_eq!(EulerOrder::parse("yzx").unwrap().name(), "YZX");
    }

    #[test]
    fn sixd_degenerate_is_identity() {
        assert_eq!(sixd_to_mat(&[0.0; 6]), Mat3::IDENTITY);
        assert_eq!(sixd_to_mat(&[1.0, 0.0, 0.0, 2.0, 0.0, 0.0]), Mat3::IDENTITY);
    }

    #[test]
    fn geodesic_known_angle() {
        let a = Quat::from_rotation_y(0.3);
        let b = Quat::from_rotation_y(1.0);
        assert!((geodesic(a, b) - 0.7).abs() < 1e-5);
        assert!((geodesic(a, -a)).abs() < 1e-3);
    }

    #[test]
    fn heading_of_yaw() {
        let q = Quat::from_rotation_y(0.8) * Quat::from_rotation_x(0.3);
        let h = heading(q, Vec3::Z, Vec3::Y).unwrap();
        assert!(geodesic(h, Quat::from_rotation_y(0.8)) < 1e-4);
        // Pointing straight up has no heading.
        let up = Quat::from_rotation_x(-std::f32::consts::FRAC_PI_2);
        assert!(heading(up, Vec3::Z, Vec3::Y).is_none());
    }
}
