//! Camera navigation as Blender users expect it: orbit around a pivot (the camera's target),
//! pan, dolly, fly, frame the scene. Pure arithmetic on [`ViewCamera`], so the tests check every
//! move against its documented formula.

use glam::{Quat, Vec3};

use crate::camera::Camera;
use crate::geometry::Bounds;

/// Radians of orbit per point of pointer drag (a 314-point drag turns half a circle).
pub const ORBIT_RADIANS_PER_POINT: f32 = 0.01;
/// Each wheel step of one point moves the eye this fraction of its distance towards the pivot.
pub const DOLLY_PER_POINT: f32 = 0.002;
/// Fly speed in scene diagonals per second.
pub const FLY_DIAGONALS_PER_SECOND: f32 = 0.25;
/// The orbit stops this close (radians) to straight above or below the pivot, where the view
/// direction would become parallel to up.
const POLE_MARGIN: f32 = 0.01;

/// The viewer's camera, in the units the command line takes (`--eye`, `--target`, `--up`,
/// `--vfov` in degrees, `--ortho`), so that "Copy as command" reproduces it exactly: the render
/// camera is built from these numbers the same way `eyerays render` builds it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ViewCamera {
    pub eye: Vec3,
    /// The orbit pivot.
    pub target: Vec3,
    pub up: Vec3,
    /// Vertical field of view in degrees (perspective cameras).
    pub vfov_degrees: f32,
    /// Orthographic half-height in world units, for orthographic cameras.
    pub ortho_half_height: Option<f32>,
}

impl ViewCamera {
    pub fn from_camera(c: &Camera) -> ViewCamera {
        ViewCamera {
            eye: c.eye,
            target: c.target,
            up: c.up,
            vfov_degrees: c.vfov.to_degrees(),
            ortho_half_height: c.ortho_half_height,
        }
    }

    /// The render camera, as `eyerays render --eye … --target … --up … --vfov …` makes it.
    pub fn camera(&self) -> Camera {
        Camera {
            eye: self.eye,
            target: self.target,
            up: self.up,
            vfov: self.vfov_degrees.to_radians(),
            ortho_half_height: self.ortho_half_height,
        }
    }

    fn distance(&self) -> f32 {
        self.eye.distance(self.target)
    }

    /// Unit right and true-up vectors of the view.
    fn basis(&self) -> (Vec3, Vec3, Vec3) {
        let forward = (self.target - self.eye).normalize_or(Vec3::NEG_Z);
        let right = forward.cross(self.up).normalize_or(Vec3::X);
        (forward, right, right.cross(forward))
    }

    /// Orbits the eye around the target: `dx` points of drag turn it by
    /// `dx · ORBIT_RADIANS_PER_POINT` about the up axis (drag right: the scene turns right, as if
    /// grabbed), `dy` points (screen y grows downwards) raise the eye by as many radians towards
    /// up (drag down: the top of the scene turns towards you), stopping short of the poles. The distance to
    /// the target stays.
    pub fn orbit(&mut self, dx: f32, dy: f32) {
        let up = self.up.normalize_or(Vec3::Y);
        let offset = self.eye - self.target;
        let yaw = Quat::from_axis_angle(up, -dx * ORBIT_RADIANS_PER_POINT);
        let mut offset = yaw * offset;
        let (_, right, _) = ViewCamera {
            eye: self.target + offset,
            ..*self
        }
        .basis();
        // The polar angle of the offset from up, kept inside (margin, π − margin).
        let polar = offset.normalize_or(Vec3::Z).dot(up).clamp(-1.0, 1.0).acos();
        let wanted = (polar - dy * ORBIT_RADIANS_PER_POINT)
            .clamp(POLE_MARGIN, std::f32::consts::PI - POLE_MARGIN);
        // A positive turn about right moves the offset away from up.
        offset = Quat::from_axis_angle(right, wanted - polar) * offset;
        self.eye = self.target + offset;
    }

    /// Pans eye and target together in the view plane: a drag of (`dx`, `dy`) points over a
    /// view `view_height` points high moves the scene with the pointer at the target's depth.
    pub fn pan(&mut self, dx: f32, dy: f32, view_height: f32) {
        let (_, right, true_up) = self.basis();
        let half = match self.ortho_half_height {
            Some(h) => h,
            None => self.distance() * (self.vfov_degrees.to_radians() * 0.5).tan(),
        };
        let per_point = 2.0 * half / view_height.max(1.0);
        let shift = (-dx * right + dy * true_up) * per_point;
        self.eye += shift;
        self.target += shift;
    }

    /// Dollies towards the target: `points` of wheel scroll (positive: closer) scale the
    /// distance by `(1 − DOLLY_PER_POINT)^points`; the eye never reaches the target.
    pub fn dolly(&mut self, points: f32) {
        let factor = (1.0 - DOLLY_PER_POINT).powf(points).clamp(1e-3, 1e3);
        let offset = (self.eye - self.target) * factor;
        if offset.length() > 1e-6 {
            self.eye = self.target + offset;
        }
    }

    /// Flies eye and target together: `along` = (right, up, forward) in −1..1 each (D/A, E/Q,
    /// W/S), for `seconds`, at `FLY_DIAGONALS_PER_SECOND` scene diagonals per second.
    pub fn fly(&mut self, along: Vec3, seconds: f32, scene_diagonal: f32) {
        let (forward, right, true_up) = self.basis();
        let speed = FLY_DIAGONALS_PER_SECOND * scene_diagonal.max(1e-3);
        let shift = (along.x * right + along.y * true_up + along.z * forward) * speed * seconds;
        self.eye += shift;
        self.target += shift;
    }

    /// Turns the view about the eye (fly mode's mouse look): the target moves, the eye stays.
    pub fn look(&mut self, dx: f32, dy: f32) {
        let d = self.distance();
        let mut swapped = ViewCamera {
            eye: self.target,
            target: self.eye,
            ..*self
        };
        // Orbiting the eye around the target, seen from the other end, is looking around.
        swapped.orbit(dx, -dy);
        self.target = self.eye + (swapped.eye - self.eye).normalize_or(Vec3::NEG_Z) * d;
    }

    /// Frames `bounds`: the target moves to their centre and the eye backs off along the view
    /// direction until the bounding sphere fits the vertical field of view.
    pub fn frame(&mut self, bounds: &Bounds) {
        if bounds.is_empty() {
            return;
        }
        let (forward, _, _) = self.basis();
        let centre = bounds.center();
        let radius = (bounds.diagonal().length() * 0.5).max(1e-6);
        let half = (self.vfov_degrees.to_radians() * 0.5).clamp(0.01, 1.5);
        let distance = radius / half.sin();
        self.target = centre;
        self.eye = centre - forward * distance;
        if let Some(h) = self.ortho_half_height.as_mut() {
            *h = radius;
        }
    }
}
