//! Watertight ray/triangle intersection (Woop, Benthin, Wald, "Watertight Ray/Triangle
//! Intersection", JCGT 2(1), 2013), shared by the exhaustive loop and the BVH.
//!
//! The ray is sheared so that it runs along +z from the origin; the three 2D edge functions of
//! the sheared triangle then decide the hit. A point on a shared edge gets edge functions of
//! exactly opposite sign from the two triangles, so no ray slips between them. When an edge
//! function rounds to zero it is recomputed in f64, where the products are exact (as in the
//! paper). No backface culling.

use std::ops::Neg;

use glam::Vec3;

use crate::camera::Ray;

/// Per-ray constants of the shear (computed once per ray).
#[derive(Clone, Copy, Debug)]
pub struct ShearedRay {
    pub origin: Vec3,
    pub kx: usize,
    pub ky: usize,
    pub kz: usize,
    pub sx: f32,
    pub sy: f32,
    pub sz: f32,
}

/// The shear's axes (kx, ky, kz) for direction `d`: kz the dominant axis, kx and ky the next
/// two, swapped where d points down kz so the sheared winding does not depend on the sign.
/// Generic so the f64 reference (`crate::reference`) chooses its axes by the same rule.
#[inline]
pub fn shear_axes<T: Copy + PartialOrd + Neg<Output = T> + Default>(
    d: [T; 3],
) -> (usize, usize, usize) {
    axes_of_code(shear_code(d))
}

/// What decides [`shear_axes`], as one number: kz, plus 4 where `d` points down kz. Selects
/// only, so the packet path computes it for every lane in one vector loop.
#[inline(always)]
pub fn shear_code<T: Copy + PartialOrd + Neg<Output = T> + Default>(d: [T; 3]) -> u32 {
    let zero = T::default();
    // |c| by a compare: a −0 stays −0, which compares equal to +0 as `abs` would make it.
    let a = d.map(|c| if c < zero { -c } else { c });
    let kz = if a[0] > a[1] {
        if a[0] > a[2] {
            0
        } else {
            2
        }
    } else if a[1] > a[2] {
        1
    } else {
        2
    };
    let down = if kz == 0 {
        d[0]
    } else if kz == 1 {
        d[1]
    } else {
        d[2]
    } < zero;
    kz | u32::from(down) << 2
}

/// The axes (kx, ky, kz) of a [`shear_code`].
#[inline(always)]
pub fn axes_of_code(code: u32) -> (usize, usize, usize) {
    let kz = (code & 3) as usize;
    let (kx, ky) = ((kz + 1) % 3, (kz + 2) % 3);
    // Keep the winding of the sheared triangle independent of the direction's sign.
    if code & 4 != 0 {
        (ky, kx, kz)
    } else {
        (kx, ky, kz)
    }
}

impl ShearedRay {
    pub fn new(ray: &Ray) -> Self {
        let d = ray.dir;
        let (kx, ky, kz) = shear_axes(d.to_array());
        ShearedRay {
            origin: ray.origin,
            kx,
            ky,
            kz,
            sx: d[kx] / d[kz],
            sy: d[ky] / d[kz],
            sz: 1.0 / d[kz],
        }
    }
}

/// A hit: distance and barycentric weights of v0, v1, v2 (they sum to 1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TriHit {
    pub t: f32,
    pub bary: [f32; 3],
}

/// Intersects the ray with triangle (v0, v1, v2); hits with 0 < t ≤ `t_max` only (inclusive, so
/// the caller can break ties between equal distances).
#[inline(always)]
pub fn intersect(r: &ShearedRay, v0: Vec3, v1: Vec3, v2: Vec3, t_max: f32) -> Option<TriHit> {
    // Arrays, not `Vec3`: indexing an array by a runtime axis is one bounds check, glam's
    // `Index` a three-way match (7 % of the packet walk's instructions under callgrind).
    let a = (v0 - r.origin).to_array();
    let b = (v1 - r.origin).to_array();
    let c = (v2 - r.origin).to_array();
    let (kx, ky, kz) = (r.kx, r.ky, r.kz);
    let ax = a[kx] - r.sx * a[kz];
    let ay = a[ky] - r.sy * a[kz];
    let bx = b[kx] - r.sx * b[kz];
    let by = b[ky] - r.sy * b[kz];
    let cx = c[kx] - r.sx * c[kz];
    let cy = c[ky] - r.sy * c[kz];

    let mut u = cx * by - cy * bx;
    let mut v = ax * cy - ay * cx;
    let mut w = bx * ay - by * ax;

    if u == 0.0 || v == 0.0 || w == 0.0 {
        // Products of two f32 are exact in f64, so the signs below are exact.
        u = (cx as f64 * by as f64 - cy as f64 * bx as f64) as f32;
        v = (ax as f64 * cy as f64 - ay as f64 * cx as f64) as f32;
        w = (bx as f64 * ay as f64 - by as f64 * ax as f64) as f32;
    }

    if (u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0) {
        return None;
    }
    let det = u + v + w;
    if det == 0.0 {
        // Degenerate triangle, or the ray lies in its plane: never a hit.
        return None;
    }
    let az = r.sz * a[kz];
    let bz = r.sz * b[kz];
    let cz = r.sz * c[kz];
    let t_scaled = u * az + v * bz + w * cz;
    let inv_det = 1.0 / det;
    let t = t_scaled * inv_det;
    if !(t > 0.0 && t <= t_max) {
        return None;
    }
    Some(TriHit {
        t,
        bary: [u * inv_det, v * inv_det, w * inv_det],
    })
}
