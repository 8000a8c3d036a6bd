//! Shading of a whole packet: [`crate::shading::surface_point`] and [`crate::shading::shade`]
//! step for step across the lanes (structure of arrays), so LLVM vectorises the arithmetic.
//!
//! Exactness: every lane performs the scalar code's f32 operations in the same order (Rust
//! never contracts to fma, and vector division and square root round like scalar ones), so a
//! pixel gets the same bits as [`crate::cpu::trace_pixel`]. Branches become selects; the rare
//! lane whose interpolated normal is degenerate is shaded by the scalar code.

use std::f32::consts::{FRAC_1_PI, PI};

use glam::Vec3;

use super::packet::N;
use crate::accel::layout::{LIGHT_HARD_SPOT, LIGHT_SMOOTH_SPOT};
use crate::accel::{Hit, SceneGeometry};
use crate::camera::Ray;
use crate::shading;

const FOUR_PI: f32 = 4.0 * PI;

/// Radiance of each ray of a packet: direct light at its hit, or the background for a miss.
pub fn shade(geom: &SceneGeometry, rays: &[Ray], hits: &[Option<Hit>], out: &mut [Vec3]) {
    assert!(rays.len() <= N && hits.len() == rays.len() && out.len() == rays.len());
    #[cfg(target_arch = "x86_64")]
    {
        let simd = super::packet::simd_level();
        if simd >= 2 {
            // SAFETY: the CPU supports AVX-512F (checked by simd_level).
            return unsafe { shade_avx512(geom, rays, hits, out) };
        } else if simd == 1 {
            // SAFETY: the CPU supports AVX2 (checked by simd_level).
            return unsafe { shade_avx2(geom, rays, hits, out) };
        }
    }
    shade_lanes(geom, rays, hits, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn shade_avx512(geom: &SceneGeometry, rays: &[Ray], hits: &[Option<Hit>], out: &mut [Vec3]) {
    shade_lanes(geom, rays, hits, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn shade_avx2(geom: &SceneGeometry, rays: &[Ray], hits: &[Option<Hit>], out: &mut [Vec3]) {
    shade_lanes(geom, rays, hits, out)
}

type Lanes3 = [[f32; N]; 3];

#[inline(always)]
fn shade_lanes(geom: &SceneGeometry, rays: &[Ray], hits: &[Option<Hit>], out: &mut [Vec3]) {
    // Gather: vertices, normals, barycentrics, directions and albedo per lane (misses and
    // unused lanes get zeros and are overwritten at the end).
    let mut v = [[[0.0f32; N]; 3]; 3];
    let mut nv = [[[0.0f32; N]; 3]; 3];
    let mut b = [[0.0f32; N]; 3];
    let mut dir: Lanes3 = [[0.0; N]; 3];
    let mut albedo: Lanes3 = [[0.0; N]; 3];
    for (i, (ray, hit)) in rays.iter().zip(hits).enumerate() {
        let Some(h) = hit else { continue };
        let tri = &geom.triangles[h.slot as usize];
        let sh = &geom.shading[h.slot as usize];
        for (k, (p, n)) in [(tri.v0, sh.n0), (tri.v1, sh.n1), (tri.v2, sh.n2)]
            .into_iter()
            .enumerate()
        {
            for c in 0..3 {
                v[k][c][i] = p[c];
                nv[k][c][i] = n[c];
            }
        }
        for c in 0..3 {
            b[c][i] = h.bary[c];
            dir[c][i] = ray.dir[c];
        }
        let a = crate::texture::base_color(geom, tri, h.bary);
        for c in 0..3 {
            albedo[c][i] = a[c];
        }
    }
    // Position and normal: b0·x0 + b1·x1 + b2·x2, then normalise and face the ray.
    let mut pos: Lanes3 = [[0.0; N]; 3];
    let mut nrm: Lanes3 = [[0.0; N]; 3];
    let mut degenerate = [false; N];
    for i in 0..N {
        let mut n = [0.0f32; 3];
        for c in 0..3 {
            pos[c][i] = b[0][i] * v[0][c][i] + b[1][i] * v[1][c][i] + b[2][i] * v[2][c][i];
            n[c] = b[0][i] * nv[0][c][i] + b[1][i] * nv[1][c][i] + b[2][i] * nv[2][c][i];
        }
        let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        degenerate[i] = !(len > 0.0 && len.is_finite());
        let n = [n[0] / len, n[1] / len, n[2] / len];
        let away = n[0] * dir[0][i] + n[1] * dir[1][i] + n[2] * dir[2][i] > 0.0;
        for c in 0..3 {
            nrm[c][i] = if away { -n[c] } else { n[c] };
        }
    }
    let mut acc: Lanes3 = [[0.0; N]; 3];
    for light in &geom.lights {
        let lp = light.position;
        let ld = light.direction;
        let (kind, co, ci) = (light.kind, light.cos_outer, light.cos_inner);
        let smooth_scale = 1.0 / (ci - co).max(0.001);
        let smooth_offset = -co * smooth_scale;
        let power = light.power;
        for i in 0..N {
            let l = [lp[0] - pos[0][i], lp[1] - pos[1][i], lp[2] - pos[2][i]];
            let d2 = l[0] * l[0] + l[1] * l[1] + l[2] * l[2];
            let valid = d2 > 0.0 && d2.is_finite();
            let d = d2.sqrt();
            let wi = [l[0] / d, l[1] / d, l[2] / d];
            let cos = (wi[0] * nrm[0][i] + wi[1] * nrm[1][i] + wi[2] * nrm[2][i]).max(0.0);
            let lit = valid && cos > 0.0;
            // shading::spot_factor with the light's constants hoisted out of the lane loop
            // (calling it per lane was 6 % slower in three alternating runs); the packet test
            // in tests/cpu_engine.rs holds the two to the same bits for every light kind.
            let cd = (-wi[0]) * ld[0] + (-wi[1]) * ld[1] + (-wi[2]) * ld[2];
            let spot = match kind {
                LIGHT_HARD_SPOT => {
                    if cd >= co {
                        1.0
                    } else {
                        0.0
                    }
                }
                LIGHT_SMOOTH_SPOT => {
                    let a = (cd * smooth_scale + smooth_offset).clamp(0.0, 1.0);
                    a * a
                }
                _ => 1.0,
            };
            let scale = cos * spot / (FOUR_PI * d2);
            for c in 0..3 {
                let term = (power[c] * scale) * (albedo[c][i] * FRAC_1_PI);
                acc[c][i] += if lit { term } else { 0.0 };
            }
        }
    }
    for (i, (ray, hit)) in rays.iter().zip(hits).enumerate() {
        out[i] = match hit {
            None => geom.background,
            Some(h) if degenerate[i] => shading::shade(geom, &shading::surface_point(geom, h, ray)),
            Some(_) => Vec3::new(acc[0][i], acc[1][i], acc[2][i]),
        };
    }
}
