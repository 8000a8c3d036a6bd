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
        let (u, v) = (self.u_at(x as f32 + ox), self.v_at(y as f32 + oy));
        if self.ortho_half_height > 0.0 {
            return Ray {
                origin: self.eye + u * self.right + v * self.true_up,
                dir: self.forward,
            };
        }
        Ray {
            origin: self.eye,
            dir: Vec3::from(self.unit_dir(u, v)),
        }
    }

    /// normalize(forward + u·right + v·true_up) by components (glam's `Vec3` operations in
    /// their order), so [`CameraFrame::rays_into`] can run it across lanes.
    #[inline(always)]
    fn unit_dir(&self, u: f32, v: f32) -> [f32; 3] {
        let (f, r, t) = (self.forward, self.right, self.true_up);
        let (x, y, z) = (
            f.x + u * r.x + v * t.x,
            f.y + u * r.y + v * t.y,
            f.z + u * r.z + v * t.z,
        );
        let len = (x * x + y * y + z * z).sqrt();
        [x / len, y / len, z / len]
    }

    /// The view-plane scale: tan(vfov/2) for a perspective camera, the half-height for an
    /// orthographic one.
    #[inline(always)]
    fn plane_scale(&self) -> f32 {
        if self.ortho_half_height > 0.0 {
            self.ortho_half_height
        } else {
            self.tan_half
        }
    }

    /// u of image-plane column `x` (a pixel's left edge plus its offset).
    #[inline(always)]
    fn u_at(&self, x: f32) -> f32 {
        (2.0 * x / self.width as f32 - 1.0) * self.plane_scale() * self.aspect
    }

    /// v of image-plane row `y`.
    #[inline(always)]
    fn v_at(&self, y: f32) -> f32 {
        (1.0 - 2.0 * y / self.height as f32) * self.plane_scale()
    }

    /// The eye rays of the pixels [x0, x1) × [y0, y1), row by row, at offset (ox, oy) in each
    /// pixel, appended to `out`: [`CameraFrame::ray_at`] bit for bit, its arithmetic run over
    /// `N`-lane arrays so it vectorises (one ray at a time, the square root and the three
    /// divisions were 6 % of a frame under `perf`). At most `N` pixels.
    #[inline(always)]
    pub fn rays_into<const N: usize>(
        &self,
        (x0, y0, x1, y1): (u32, u32, u32, u32),
        (ox, oy): (f32, f32),
        out: &mut Vec<Ray>,
    ) {
        let (w, h) = ((x1 - x0) as usize, (y1 - y0) as usize);
        assert!(w * h <= N, "{w}×{h} pixels do not fit {N} lanes");
        if self.ortho_half_height > 0.0 {
            for y in y0..y1 {
                out.extend((x0..x1).map(|x| self.ray_at(x, y, ox, oy)));
            }
            return;
        }
        // Each lane's image-plane point; unused lanes repeat the first pixel.
        let (mut px, mut py) = ([x0 as f32 + ox; N], [y0 as f32 + oy; N]);
        for r in 0..h {
            for c in 0..w {
                px[r * w + c] = (x0 + c as u32) as f32 + ox;
                py[r * w + c] = (y0 + r as u32) as f32 + oy;
            }
        }
        let (mut dx, mut dy, mut dz) = ([0.0f32; N], [0.0f32; N], [0.0f32; N]);
        for i in 0..N {
            [dx[i], dy[i], dz[i]] = self.unit_dir(self.u_at(px[i]), self.v_at(py[i]));
        }
        out.extend((0..w * h).map(|i| Ray {
            origin: self.eye,
            dir: Vec3::new(dx[i], dy[i], dz[i]),
        }));
    }
}

/// Offset of stratum `i` of `k` along one pixel axis: the stratum's centre, (i + ½)/k.
#[inline]
pub fn stratum(i: u32, k: u32) -> f32 {
    (i as f32 + 0.5) / k as f32
}
