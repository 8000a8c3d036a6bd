//! The camera and its exact pixel-to-ray convention (shared by every engine).
//!
//! forward = normalize(target − eye); right = normalize(forward × up); true_up = right × forward.
//! Pixel (x, y) with y = 0 the top row; the ray passes through the pixel centre.
//!
//! Perspective (a pinhole at the eye):
//! u = (2(x+½)/W − 1)·tan(vfov/2)·(W/H), v = (1 − 2(y+½)/H)·tan(vfov/2),
//! dir = normalize(forward + u·right + v·true_up), origin = eye.
//!
//! Orthographic (half-height h of the view in world units, glTF `ymag`):
//! u = (2(x+½)/W − 1)·h·(W/H), v = (1 − 2(y+½)/H)·h,
//! origin = eye + u·right + v·true_up, dir = forward.

use glam::Vec3;

use crate::geometry::Bounds;

/// A ray with origin and unit direction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ray {
    pub origin: Vec3,
    pub dir: Vec3,
}

/// A perspective camera given by eye, target, up and vertical field of view.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    pub eye: Vec3,
    pub target: Vec3,
    pub up: Vec3,
    /// Vertical field of view in radians (perspective).
    pub vfov: f32,
    /// Orthographic projection with this half-height of the view in world units, instead of
    /// the perspective one.
    pub ortho_half_height: Option<f32>,
}

/// The camera's orthonormal frame and the per-image constants of the convention, computed once
/// on the host and handed unchanged to every engine (the GPU receives these same floats).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraFrame {
    pub eye: Vec3,
    pub forward: Vec3,
    pub right: Vec3,
    pub true_up: Vec3,
    pub tan_half: f32,
    pub aspect: f32,
    pub width: u32,
    pub height: u32,
    /// The orthographic half-height, 0 for a perspective camera.
    pub ortho_half_height: f32,
}

impl Camera {
    pub fn new(eye: Vec3, target: Vec3, up: Vec3, vfov_degrees: f32) -> Self {
        Camera {
            eye,
            target,
            up,
            vfov: vfov_degrees.to_radians(),
            ortho_half_height: None,
        }
    }

    /// An orthographic camera whose view is `half_height` world units above and below its axis.
    pub fn orthographic(eye: Vec3, target: Vec3, up: Vec3, half_height: f32) -> Self {
        Camera {
            ortho_half_height: Some(half_height),
            ..Camera::new(eye, target, up, 45.0)
        }
    }

    /// A camera that looks at the bounds' centre from the +z side, the whole bounding sphere in view.
    pub fn framing(bounds: &Bounds) -> Camera {
        if bounds.is_empty() {
            return Camera::new(Vec3::new(0.0, 0.0, 1.0), Vec3::ZERO, Vec3::Y, 45.0);
        }
        let centre = bounds.center();
        let radius = (bounds.diagonal().length() * 0.5).max(1e-6);
        let vfov = 45f32.to_radians();
        let dist = radius / (vfov * 0.5).sin();
        Camera {
            eye: centre + Vec3::new(0.0, 0.0, dist),
            target: centre,
            up: Vec3::Y,
            vfov,
            ortho_half_height: None,
        }
    }

    /// Checks that the camera defines a frame (eye ≠ target, up not parallel to the view, 0 < vfov < π).
    pub fn validate(&self) -> Result<(), String> {
        let f = self.target - self.eye;
        if !(f.is_finite() && self.up.is_finite() && self.vfov.is_finite()) {
            return Err("camera has a non-finite component".into());
        }
        if f.length_squared() == 0.0 {
            return Err("camera eye equals its target".into());
        }
        if f.normalize().cross(self.up).length_squared() < 1e-12 {
            return Err("camera up is parallel to the view direction".into());
        }
        if let Some(h) = self.ortho_half_height {
            if !(h > 0.0 && h.is_finite()) {
                return Err(format!(
                    "orthographic half-height {h} must be positive and finite"
                ));
            }
        } else if !(self.vfov > 0.0 && self.vfov < std::f32::consts::PI) {
            return Err(format!(
                "vertical field of view {}° is not between 0° and 180°",
                self.vfov.to_degrees()
            ));
        }
        Ok(())
    }

    /// The frame for a `width`×`height` image.
    pub fn frame(&self, width: u32, height: u32) -> CameraFrame {
        let forward = (self.target - self.eye).normalize();
        let right = forward.cross(self.up).normalize();
        let true_up = right.cross(forward);
        CameraFrame {
            eye: self.eye,
            forward,
            right,
            true_up,
            tan_half: (self.vfov * 0.5).tan(),
            aspect: width as f32 / height as f32,
            width,
            height,
            ortho_half_height: self.ortho_half_height.unwrap_or(0.0),
        }
    }
}

impl CameraFrame {
    /// The eye ray through the centre of pixel (x, y); y = 0 is the top row.
    #[inline]
    pub fn ray(&self, x: u32, y: u32) -> Ray {
        self.ray_at(x, y, 0.5, 0.5)
    }

    /// The eye ray through point (x + ox, y + oy) of the image plane, 0 ≤ ox, oy < 1.
    #[inline]
    /// The footprint of this frame's rays with k² samples a pixel (`spp_side` = k): a
    /// perspective ray's cone spreads one sample's height, 2·tan(vfov/2) / (height · k), per unit
    /// of distance; an orthographic ray's is 2·half-height / (height · k) wide throughout. The
    /// GPU kernel computes the same from its parameters (`shaders/texture.wgsl`).
    pub fn cone(&self, spp_side: u32) -> crate::texture::RayCone {
        let (h, k) = (self.height as f32, spp_side.max(1) as f32);
        if self.ortho_half_height > 0.0 {
            crate::texture::RayCone {
                width: 2.0 * self.ortho_half_height / h / k,
                spread: 0.0,
            }
        } else {
            crate::texture::RayCone {
                width: 0.0,
                spread: 2.0 * self.tan_half / h / k,
            }
        }
    }

    pub fn ray_at(&self, x: u32, y: u32, ox: f32, oy: f32) -> Ray {
        if self.ortho_half_height > 0.0 {
            let h = self.ortho_half_height;
            let u = (2.0 * (x as f32 + ox) / self.width as f32 - 1.0) * h * self.aspect;
            let v = (1.0 - 2.0 * (y as f32 + oy) / self.height as f32) * h;
            return Ray {
                origin: self.eye + u * self.right + v * self.true_up,
                dir: self.forward,
            };
        }
        let u = (2.0 * (x as f32 + ox) / self.width as f32 - 1.0) * self.tan_half * self.aspect;
        let v = (1.0 - 2.0 * (y as f32 + oy) / self.height as f32) * self.tan_half;
        let d = self.forward + u * self.right + v * self.true_up;
        Ray {
            origin: self.eye,
            dir: d / d.length(),
        }
    }
}

/// Offset of stratum `i` of `k` along one pixel axis: the stratum's centre, (i + ½)/k.
#[inline]
pub fn stratum(i: u32, k: u32) -> f32 {
    (i as f32 + 0.5) / k as f32
}
