//! An orbit camera around a target point (Y up), as in Blender's viewport.

use glam::{Mat4, Vec3};

#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct OrbitCamera {
    pub target: Vec3,
    /// Radians around +Y; 0 looks along −Z from the +Z side.
    pub yaw: f32,
    /// Radians above the horizon.
    pub pitch: f32,
    pub distance: f32,
    pub fov_y: f32,
}

/// The view presets: from the front (+Z), the side (+X), above.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StandardView {
    Front,
    Side,
    Top,
}

/// What the pipelines need from a camera for one frame.
#[derive(Clone, Copy, Debug)]
pub struct CameraMatrices {
    pub view_proj: Mat4,
    pub eye: Vec3,
}

impl Default for OrbitCamera {
    fn default() -> Self {
        OrbitCamera { target: Vec3::new(0.0, 90.0, 0.0), yaw: 0.6, pitch: 0.25, distance: 450.0, fov_y: 40f32.to_radians() }
    }
}

impl OrbitCamera {
    pub fn eye(&self) -> Vec3 {
        let (sy, cy) = self.yaw.sin_cos();
        let (sp, cp) = self.pitch.sin_cos();
        self.target + Vec3::new(sy * cp, sp, cy * cp) * self.distance
    }

    pub fn matrices(&self, aspect: f32) -> CameraMatrices {
        let eye = self.eye();
        let view = Mat4::look_at_rh(eye, self.target, Vec3::Y);
        // Near/far follow the distance so both centimetre and metre scenes keep depth precision.
        let near = (self.distance * 0.01).max(1e-3);
        let far = self.distance * 100.0 + 1.0;
        let proj = Mat4::perspective_rh(self.fov_y, aspect.max(1e-3), near, far);
        CameraMatrices { view_proj: proj * view, eye }
    }

    /// Drag in pixels → rotation (a full viewport width is about one turn).
    pub fn orbit(&mut self, dx: f32, dy: f32) {
        self.yaw -= dx * 0.01;
        self.pitch = (self.pitch + dy * 0.01).clamp(-1.45, 1.45);
    }

    /// Drag in pixels → move the target in the view plane, so the point under the cursor follows it.
    pub fn pan(&mut self, dx: f32, dy: f32, viewport_height: f32) {
        let per_pixel = 2.0 * self.distance * (self.fov_y * 0.5).tan() / viewport_height.max(1.0);
        let eye = self.eye();
        let forward = (self.target - eye).normalize_or_zero();
        let right = forward.cross(Vec3::Y).normalize_or_zero();
        let up = right.cross(forward);
        self.target += (-right * dx + up * dy) * per_pixel;
    }

    /// Wheel steps → multiplicative zoom.
    pub fn zoom(&mut self, steps: f32) {
        self.distance = (self.distance * 0.9f32.powf(steps)).clamp(1e-2, 1e6);
    }

    /// Keeps the eye at least `margin` above the floor at height `floor`
    /// (seen from below, the floor hides the character): the pitch is raised
    /// as little as needed, and a target under the floor is lifted onto it.
    pub fn keep_above(&mut self, floor: f32, margin: f32) {
        if !(floor.is_finite() && margin.is_finite() && self.distance > 0.0) {
            return;
        }
        if self.target.y < floor {
            self.target.y = floor;
        }
        let need = ((floor + margin - self.target.y) / self.distance).clamp(-1.0, 0.99);
        if self.pitch.sin() < need {
            self.pitch = need.asin();
        }
    }

    /// Looks from a standard direction at the same target and distance.
    pub fn look_from(&mut self, view: StandardView) {
        let (yaw, pitch) = match view {
            StandardView::Front => (0.0, 0.05),
            StandardView::Side => (std::f32::consts::FRAC_PI_2, 0.05),
            StandardView::Top => (0.0, 1.45),
        };
        self.yaw = yaw;
        self.pitch = pitch;
    }

    /// Centres the box and backs off until it fits the vertical field of view.
    pub fn frame(&mut self, min: Vec3, max: Vec3) {
        if !(min.is_finite() && max.is_finite()) || min.cmpgt(max).any() {
            return;
        }
        self.target = (min + max) * 0.5;
        let radius = ((max - min).length() * 0.5).max(1e-3);
        self.distance = radius / (self.fov_y * 0.5).sin() * 1.05;
    }
}

impl OrbitCamera {
    /// Keeps yaw and pitch, aims at the centre of `points` and moves in
    /// until the nearest point of view touches the image border (with a margin).
    pub fn fit_points(&mut self, points: &[Vec3], aspect: f32) {
        let pts: Vec<Vec3> = points.iter().copied().filter(|p| p.is_finite()).collect();
        if pts.is_empty() {
            return;
        }
        let (lo, hi) = pts.iter().fold((Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)), |(l, h), p| (l.min(*p), h.max(*p)));
        self.target = (lo + hi) * 0.5;
        self.distance = 1.0;
        let f = (self.target - self.eye()).normalize();
        let r = f.cross(Vec3::Y).normalize_or_zero();
        let u = r.cross(f);
        let tv = (self.fov_y * 0.5).tan();
        let th = tv * aspect.max(1e-3);
        let mut d = 1e-3f32;
        for p in &pts {
            let q = *p - self.target;
            d = d.max(q.dot(r).abs() / th - q.dot(f)).max(q.dot(u).abs() / tv - q.dot(f));
        }
        self.distance = d * 1.08;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn framing_puts_the_box_in_view() {
        let mut c = OrbitCamera::default();
        c.frame(Vec3::new(-50.0, 0.0, -20.0), Vec3::new(50.0, 180.0, 20.0));
        let m = c.matrices(16.0 / 9.0);
        for p in [Vec3::new(-50.0, 0.0, -20.0), Vec3::new(50.0, 180.0, 20.0), Vec3::new(0.0, 90.0, 0.0)] {
            let q = m.view_proj.project_point3(p);
            assert!(q.x.abs() <= 1.0 && q.y.abs() <= 1.0 && (0.0..=1.0).contains(&q.z), "{p} → {q}");
        }
    }

    #[test]
    fn fitted_points_touch_but_stay_inside_the_image() {
        let mut c = OrbitCamera { yaw: 1.0, pitch: 0.3, ..OrbitCamera::default() };
        let pts = [Vec3::new(-300.0, 0.0, 10.0), Vec3::new(300.0, 170.0, -10.0), Vec3::new(0.0, 90.0, 40.0)];
        c.fit_points(&pts, 16.0 / 9.0);
        let m = c.matrices(16.0 / 9.0);
        let mut widest = 0.0f32;
        for p in pts {
            let q = m.view_proj.project_point3(p);
            assert!(q.x.abs() <= 1.0 && q.y.abs() <= 1.0, "{q}");
            widest = widest.max(q.x.abs()).max(q.y.abs());
        }
        assert!(widest > 0.8, "framing too loose: {widest}");
    }

    #[test]
    fn the_eye_stays_above_the_floor_however_the_camera_is_turned() {
        let mut c = OrbitCamera { target: Vec3::new(0.0, 90.0, 0.0), distance: 400.0, ..OrbitCamera::default() };
        c.orbit(0.0, -140.0);
        assert!(c.eye().y < 0.0, "orbiting can go under the floor: {}", c.eye());
        c.keep_above(0.0, 5.0);
        assert!((c.eye().y - 5.0).abs() < 1e-3, "{}", c.eye());
        // A camera already above keeps its angle; a target under the floor is lifted.
        let before = c;
        c.keep_above(0.0, 5.0);
        assert_eq!(c, before);
        c.target.y = -50.0;
        c.keep_above(0.0, 5.0);
        assert!(c.target.y >= 0.0 && c.eye().y >= 5.0 - 1e-3);
        c.look_from(StandardView::Top);
        assert!(c.eye().y > c.target.y + 0.9 * c.distance);
        c.look_from(StandardView::Side);
        assert!(c.eye().x > c.target.x + 0.9 * c.distance);
    }

    #[test]
    fn pan_moves_target_sideways_and_orbit_clamps_pitch() {
        let mut c = OrbitCamera::default();
        let t0 = c.target;
        c.pan(100.0, 0.0, 720.0);
        assert!((c.target - t0).length() > 1.0);
        assert!((c.target.y - t0.y).abs() < 1e-3);
        c.orbit(0.0, 1e4);
        assert!(c.pitch <= 1.45);
        let d = c.distance;
        c.zoom(1.0);
        assert!(c.distance < d);
    }
}
