//! Direct Lambertian shading from punctual lights, exactly the course equation:
//! L = Σ_j Φ_j / (4π d²) · max(0, ω_i·n) · k/π, with no shadows and no bounces.
//!
//! n is the interpolated shading normal, flipped to face the ray origin when it faces away, so
//! both sides of a surface are lit alike (eyerays does not cull back faces). Spot lights multiply
//! by their cone factor. The WGSL twin of this file is `shaders/shade.wgsl`.

use std::f32::consts::{FRAC_1_PI, PI};

use glam::Vec3;

use crate::accel::layout::{GpuLight, LIGHT_HARD_SPOT, LIGHT_SMOOTH_SPOT};
use crate::accel::{Hit, SceneGeometry};
use crate::camera::Ray;

const FOUR_PI: f32 = 4.0 * PI;

/// The surface point and frame that shading uses.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfacePoint {
    pub position: Vec3,
    /// Unit normal facing the ray origin.
    pub normal: Vec3,
    /// Linear reflectance k.
    pub albedo: Vec3,
}

/// Interpolates position, normal and reflectance at a hit.
pub fn surface_point(geom: &SceneGeometry, hit: &Hit, ray: &Ray) -> SurfacePoint {
    let slot = hit.slot as usize;
    let tri = &geom.triangles[slot];
    let sh = &geom.shading[slot];
    let [b0, b1, b2] = hit.bary;
    let (v0, v1, v2) = (Vec3::from(tri.v0), Vec3::from(tri.v1), Vec3::from(tri.v2));
    // Interpolating the vertices is exact to the triangle far from the origin, where o + t·d is not.
    let position = b0 * v0 + b1 * v1 + b2 * v2;
    let mut n = b0 * Vec3::from(sh.n0) + b1 * Vec3::from(sh.n1) + b2 * Vec3::from(sh.n2);
    let len = n.length();
    if len > 0.0 && len.is_finite() {
        n /= len;
    } else {
        n = (v1 - v0).cross(v2 - v0);
        let g = n.length();
        n = if g > 0.0 && g.is_finite() {
            n / g
        } else {
            -ray.dir
        };
    }
    if n.dot(ray.dir) > 0.0 {
        n = -n;
    }
    SurfacePoint {
        position,
        normal: n,
        albedo: crate::texture::base_color(geom, tri, hit.bary).truncate(),
    }
}

/// The cone factor of a light toward direction `to_point` (unit, from the light).
#[inline]
pub fn spot_factor(light: &GpuLight, to_point: Vec3) -> f32 {
    let cd = to_point.dot(Vec3::from(light.direction));
    match light.kind {
        LIGHT_HARD_SPOT => {
            if cd >= light.cos_outer {
                1.0
            } else {
                0.0
            }
        }
        LIGHT_SMOOTH_SPOT => {
            // glTF KHR_lights_punctual falloff.
            let scale = 1.0 / (light.cos_inner - light.cos_outer).max(0.001);
            let offset = -light.cos_outer * scale;
            let a = (cd * scale + offset).clamp(0.0, 1.0);
            a * a
        }
        _ => 1.0,
    }
}

/// The radiance one light sends back along the ray from surface point `s`.
#[inline]
pub fn light_term(light: &GpuLight, s: &SurfacePoint) -> Vec3 {
    let l = Vec3::from(light.position) - s.position;
    let d2 = l.dot(l);
    // A light at the shaded point (d = 0) or at infinity contributes nothing rather than NaN.
    if !(d2 > 0.0 && d2.is_finite()) {
        return Vec3::ZERO;
    }
    let d = d2.sqrt();
    let wi = l / d;
    let cos = wi.dot(s.normal).max(0.0);
    if cos <= 0.0 {
        return Vec3::ZERO;
    }
    let scale = cos * spot_factor(light, -wi) / (FOUR_PI * d2);
    Vec3::from(light.power) * scale * (s.albedo * FRAC_1_PI)
}

/// Total direct radiance at `s`.
#[inline]
pub fn shade(geom: &SceneGeometry, s: &SurfacePoint) -> Vec3 {
    geom.lights
        .iter()
        .fold(Vec3::ZERO, |acc, l| acc + light_term(l, s))
}
