//! The reference answer of the algorithm: the same camera convention, watertight test, tie-break,
//! alpha mask, texture sampling and shading as the engines, evaluated in f64.
//!
//! "Exhaustive" in effect: the BVH is used only to cull, with boxes tested in f64 and enlarged by
//! a relative 10⁻⁹ (f64 rounding is ~10⁻¹⁶), so no triangle that the f64 test would hit is
//! skipped and the result equals an f64 loop over every triangle; that equality is checked by
//! `tests/reference.rs` against the exhaustive f64 loop. The scene's f32 data (positions,
//! normals, UVs, texels) are the input; only the arithmetic on them is f64.
//!
//! Textures are always read at full resolution (level 0, with the sampler's filter): the
//! reference is the ground truth that supersampling converges to, and the mip levels of
//! trilinear filtering are an approximation of it, measured against it (`bench matrix`).

use glam::{DVec2, DVec3, DVec4};
use rayon::prelude::*;

use crate::accel::{walk, Visit};
use crate::camera::Camera;
use crate::image::RadianceImage;
use crate::layout::{GpuTriangle, ALPHA_MASK, INVALID_INDEX, MATERIAL_CULL_BACK};
use crate::lights::LightModel;
use crate::octahedral;
use crate::packed::PackedScene;

/// A hit in f64.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit64 {
    pub t: f64,
    pub prim: u32,
    pub slot: u32,
    pub bary: [f64; 3],
}

/// The f64 image and the triangle hit by each pixel's first sample (u32::MAX: miss).
#[derive(Clone, Debug)]
pub struct Reference {
    pub image: RadianceImage,
    pub hit_ids: Vec<u32>,
}

struct Sheared {
    o: DVec3,
    /// The direction, for back-face culling.
    d: DVec3,
    k: [usize; 3],
    s: DVec3,
}

fn shear(o: DVec3, d: DVec3) -> Sheared {
    let (kx, ky, kz) = crate::accel::triangle::shear_axes(d.to_array());
    Sheared {
        o,
        d,
        k: [kx, ky, kz],
        s: DVec3::new(d[kx] / d[kz], d[ky] / d[kz], 1.0 / d[kz]),
    }
}

fn intersect(r: &Sheared, tri: &GpuTriangle, t_max: f64) -> Option<(f64, [f64; 3])> {
    let [kx, ky, kz] = r.k;
    let a = DVec3::from(tri.v0.map(f64::from)) - r.o;
    let b = DVec3::from(tri.v1.map(f64::from)) - r.o;
    let c = DVec3::from(tri.v2.map(f64::from)) - r.o;
    let (ax, ay) = (a[kx] - r.s.x * a[kz], a[ky] - r.s.y * a[kz]);
    let (bx, by) = (b[kx] - r.s.x * b[kz], b[ky] - r.s.y * b[kz]);
    let (cx, cy) = (c[kx] - r.s.x * c[kz], c[ky] - r.s.y * c[kz]);
    let u = cx * by - cy * bx;
    let v = ax * cy - ay * cx;
    let w = bx * ay - by * ax;
    if (u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0) {
        return None;
    }
    let det = u + v + w;
    if det == 0.0 {
        return None;
    }
    let t = (u * r.s.z * a[kz] + v * r.s.z * b[kz] + w * r.s.z * c[kz]) / det;
    (t > 0.0 && t <= t_max).then_some((t, [u / det, v / det, w / det]))
}

fn better(h: (f64, u32), best: &Option<Hit64>) -> bool {
    match best {
        None => true,
        Some(b) => h.0 < b.t || (h.0 == b.t && h.1 < b.prim),
    }
}

fn consider(geom: &PackedScene, r: &Sheared, slot: usize, best: &mut Option<Hit64>) {
    let tri = &geom.triangles[slot];
    let t_max = best.map_or(f64::MAX, |b| b.t);
    if let Some((t, bary)) = intersect(r, tri, t_max) {
        if better((t, tri.prim), best) && faces(geom, tri, r.d) && alpha_passes(geom, tri, bary) {
            *best = Some(Hit64 {
                t,
                prim: tri.prim,
                slot: slot as u32,
                bary,
            });
        }
    }
}

/// The closest hit by testing every triangle, in f64.
pub fn closest_hit_exhaustive(geom: &PackedScene, o: DVec3, d: DVec3) -> Option<Hit64> {
    let r = shear(o, d);
    let mut best = None;
    for slot in 0..geom.triangles.len() {
        consider(geom, &r, slot, &mut best);
    }
    best
}

/// The closest hit, the BVH culling conservatively; equal to [`closest_hit_exhaustive`].
pub fn closest_hit(geom: &PackedScene, o: DVec3, d: DVec3) -> Option<Hit64> {
    let r = shear(o, d);
    let inv = d.map(|c| {
        if c == 0.0 {
            f64::MAX.copysign(c)
        } else {
            1.0 / c
        }
    });
    struct Query<'q> {
        geom: &'q PackedScene,
        r: Sheared,
        o: DVec3,
        inv: DVec3,
        best: Option<Hit64>,
    }
    impl Visit for Query<'_> {
        type Dist = f64;
        fn enter(&mut self, min: [f32; 3], max: [f32; 3]) -> Option<f64> {
            let t0 = (DVec3::from(min.map(f64::from)) - self.o) * self.inv;
            let t1 = (DVec3::from(max.map(f64::from)) - self.o) * self.inv;
            let near = t0.min(t1).max_element().max(0.0);
            let far = t0.max(t1).min_element() * (1.0 + 1e-9);
            let beyond = self.best.map_or(f64::MAX, |b| b.t) * (1.0 + 1e-9);
            (near <= far && near <= beyond).then_some(near)
        }
        fn leaf(&mut self, first: u32, count: u32) {
            for slot in first..first + count {
                consider(self.geom, &self.r, slot as usize, &mut self.best);
            }
        }
    }
    let mut q = Query {
        geom,
        r,
        o,
        inv,
        best: None,
    };
    walk(&geom.nodes, &mut q);
    q.best
}

fn texel(geom: &PackedScene, image: u32, x: i32, y: i32) -> DVec4 {
    let img = &geom.textures.images[image as usize];
    let t = geom.textures.texels[(img.offset + y as u32 * img.width + x as u32) as usize];
    let lut = &geom.textures.srgb_lut;
    DVec4::new(
        lut[(t & 0xff) as usize] as f64,
        lut[((t >> 8) & 0xff) as usize] as f64,
        lut[((t >> 16) & 0xff) as usize] as f64,
        ((t >> 24) & 0xff) as f64 / 255.0,
    )
}

fn sample(geom: &PackedScene, image: u32, sampler: u32, uv: DVec2) -> DVec4 {
    let img = &geom.textures.images[image as usize];
    let (w, h) = (img.width as i32, img.height as i32);
    let (ws, wt) = (sampler & 3, (sampler >> 2) & 3);
    let idx = |v: f64| {
        if v.is_nan() {
            0
        } else {
            v.clamp(-16_777_216.0, 16_777_216.0) as i32
        }
    };
    let wrap = crate::texture::wrap;
    let (x, y) = (uv.x * img.width as f64, uv.y * img.height as f64);
    if sampler & 16 == 0 {
        return texel(
            geom,
            image,
            wrap(idx(x.floor()), w, ws),
            wrap(idx(y.floor()), h, wt),
        );
    }
    let (fx, fy) = (x - 0.5, y - 0.5);
    let (tx, ty) = (fx - fx.floor(), fy - fy.floor());
    let (x0, y0) = (idx(fx.floor()), idx(fy.floor()));
    let (xa, xb) = (wrap(x0, w, ws), wrap(x0.saturating_add(1), w, ws));
    let (ya, yb) = (wrap(y0, h, wt), wrap(y0.saturating_add(1), h, wt));
    let top = texel(geom, image, xa, ya) * (1.0 - tx) + texel(geom, image, xb, ya) * tx;
    let bottom = texel(geom, image, xa, yb) * (1.0 - tx) + texel(geom, image, xb, yb) * tx;
    top * (1.0 - ty) + bottom * ty
}

fn base_color(geom: &PackedScene, tri: &GpuTriangle, b: [f64; 3]) -> DVec4 {
    let m = &geom.materials[tri.material as usize];
    let factor = DVec4::from(m.base_color.map(f64::from));
    if m.texture == INVALID_INDEX {
        return factor;
    }
    let uv = uv_at(geom, tri, b, &m.uv_row0, &m.uv_row1);
    factor * sample(geom, m.texture, m.sampler_bits, uv)
}

/// The texture coordinate of a textured triangle at barycentrics `b` through the 2×3 transform
/// of rows `r0`, `r1`, in f64.
fn uv_at(geom: &PackedScene, tri: &GpuTriangle, b: [f64; 3], r0: &[f32], r1: &[f32]) -> DVec2 {
    let t = geom.uv(tri).expect("called for textured materials only").0;
    let [u0, u1, u2] = t.map(|u| DVec2::from(u.map(f64::from)));
    let p = b[0] * u0 + b[1] * u1 + b[2] * u2;
    let (r, s) = (|i: usize| r0[i] as f64, |i: usize| r1[i] as f64);
    DVec2::new(
        r(0) * p.x + r(1) * p.y + r(2),
        s(0) * p.x + s(1) * p.y + s(2),
    )
}

/// Emitted radiance (factor × emissive texture), in f64.
fn emission(geom: &PackedScene, tri: &GpuTriangle, b: [f64; 3]) -> DVec3 {
    let m = &geom.materials[tri.material as usize];
    let factor = DVec3::from(m.emissive.map(f64::from));
    if m.emissive_texture == INVALID_INDEX {
        return factor;
    }
    let uv = uv_at(geom, tri, b, &m.emissive_uv_row0, &m.emissive_uv_row1);
    factor * sample(geom, m.emissive_texture, m.emissive_sampler_bits, uv).truncate()
}

/// False when culling hides `tri` from a ray along `d` (its back faces the ray), in f64.
fn faces(geom: &PackedScene, tri: &GpuTriangle, d: DVec3) -> bool {
    if geom.materials[tri.material as usize].flags & MATERIAL_CULL_BACK == 0 {
        return true;
    }
    let v = |p: [f32; 3]| DVec3::from(p.map(f64::from));
    (v(tri.v1) - v(tri.v0)).cross(v(tri.v2) - v(tri.v0)).dot(d) < 0.0
}

fn alpha_passes(geom: &PackedScene, tri: &GpuTriangle, b: [f64; 3]) -> bool {
    let m = &geom.materials[tri.material as usize];
    m.alpha_mode != ALPHA_MASK || base_color(geom, tri, b).w >= m.alpha_cutoff as f64
}

/// Direct radiance at a hit, in f64.
pub fn shade(geom: &PackedScene, h: &Hit64, dir: DVec3) -> DVec3 {
    let tri = &geom.triangles[h.slot as usize];
    let [b0, b1, b2] = h.bary;
    let v = |p: [f32; 3]| DVec3::from(p.map(f64::from));
    let p = b0 * v(tri.v0) + b1 * v(tri.v1) + b2 * v(tri.v2);
    let [n0, n1, n2] = geom
        .normal_bits(tri)
        .map(|b| DVec3::from(octahedral::decode_as::<f64>(b)));
    let mut n = b0 * n0 + b1 * n1 + b2 * n2;
    let len = n.length();
    n = if len > 0.0 && len.is_finite() {
        n / len
    } else {
        let g = (v(tri.v1) - v(tri.v0)).cross(v(tri.v2) - v(tri.v0));
        if g.length() > 0.0 {
            g.normalize()
        } else {
            -dir
        }
    };
    if n.dot(dir) > 0.0 {
        n = -n;
    }
    let k = base_color(geom, tri, h.bary).truncate();
    // The engines' light model, in f64, after the emission.
    geom.lights
        .iter()
        .fold(emission(geom, tri, h.bary), |sum, l| {
            let term = LightModel::<f64>::new(l).term(p.to_array(), n.to_array(), k.to_array());
            sum + DVec3::from(term)
        })
}

/// Renders `spp_side`² stratified samples per pixel (1: the pixel centre) in f64 on `threads`.
pub fn render(
    geom: &PackedScene,
    camera: &Camera,
    width: u32,
    height: u32,
    spp_side: u32,
    threads: usize,
) -> Reference {
    let eye = camera.eye.as_dvec3();
    let forward = (camera.target.as_dvec3() - eye).normalize();
    let right = forward.cross(camera.up.as_dvec3()).normalize();
    let up = right.cross(forward);
    let tan = (camera.vfov as f64 * 0.5).tan();
    let aspect = width as f64 / height as f64;
    let k = spp_side.max(1);
    let pixel = |i: usize| {
        let (x, y) = ((i % width as usize) as f64, (i / width as usize) as f64);
        let mut sum = DVec3::ZERO;
        let mut first = u32::MAX;
        for sy in 0..k {
            for sx in 0..k {
                let (ox, oy) = ((sx as f64 + 0.5) / k as f64, (sy as f64 + 0.5) / k as f64);
                let sx_ = 2.0 * (x + ox) / width as f64 - 1.0;
                let sy_ = 1.0 - 2.0 * (y + oy) / height as f64;
                // The camera convention of src/camera.rs, in f64.
                let (o, d) = match camera.ortho_half_height {
                    Some(h) => {
                        let h = h as f64;
                        (eye + sx_ * h * aspect * right + sy_ * h * up, forward)
                    }
                    None => {
                        let d = forward + sx_ * tan * aspect * right + sy_ * tan * up;
                        (eye, d.normalize())
                    }
                };
                let hit = closest_hit(geom, o, d);
                if sx == 0 && sy == 0 {
                    first = hit.map_or(u32::MAX, |h| h.prim);
                }
                sum += match hit {
                    Some(h) => shade(geom, &h, d),
                    None => geom.background.as_dvec3(),
                };
            }
        }
        ((sum / (k * k) as f64).as_vec3(), first)
    };
    let n = width as usize * height as usize;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads.max(1))
        .build()
        .expect("thread pool");
    let out: Vec<(glam::Vec3, u32)> = pool.install(|| (0..n).into_par_iter().map(pixel).collect());
    Reference {
        image: RadianceImage {
            width,
            height,
            pixels: out.iter().map(|p| p.0).collect(),
        },
        hit_ids: out.iter().map(|p| p.1).collect(),
    }
}
