//! Acceleration: BVH build, and the closest-hit queries (exhaustive loop and BVH walk) over the
//! leaf-ordered triangle array.
//!
//! Ties between equal distances go to the smaller scene triangle index, so every traversal
//! order — array, BVH, CPU, GPU — picks the same triangle. Queries take a hit filter (the
//! alpha-mask test, as Embree's intersection filter): the acceleration structure knows
//! triangles and boxes, never materials.

pub mod bvh;
pub mod triangle;

use glam::{Vec3, Vec3A};

use crate::camera::Ray;
use crate::layout::{BvhNode, GpuTriangle, INVALID_INDEX};
use crate::settings::Accel;
use bvh::MAX_DEPTH;
use triangle::{intersect, ShearedRay};

/// A closest hit: distance, scene triangle index, slot in the leaf-ordered arrays, barycentrics.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    pub t: f32,
    pub prim: u32,
    pub slot: u32,
    pub bary: [f32; 3],
}

/// Decides whether a candidate hit on `triangle` at barycentrics `bary` counts (false: the ray
/// goes on through it). Called only for hits nearer than the best so far.
pub trait HitFilter {
    fn accept(&self, triangle: &GpuTriangle, bary: [f32; 3]) -> bool;
}

/// Every hit counts.
pub struct AcceptAll;

impl HitFilter for AcceptAll {
    #[inline(always)]
    fn accept(&self, _: &GpuTriangle, _: [f32; 3]) -> bool {
        true
    }
}

impl<F: Fn(&GpuTriangle, [f32; 3]) -> bool> HitFilter for F {
    #[inline(always)]
    fn accept(&self, triangle: &GpuTriangle, bary: [f32; 3]) -> bool {
        self(triangle, bary)
    }
}

/// The triangles in BVH leaf order and the flattened BVH over them: what a closest-hit query
/// walks. Borrowed from [`crate::packed::PackedScene::geometry`].
#[derive(Clone, Copy, Debug)]
pub struct Geometry<'a> {
    pub triangles: &'a [GpuTriangle],
    pub nodes: &'a [BvhNode],
}

/// What a walk asks of its query: the entry distance of a child box (`None`: the ray misses it,
/// or it starts beyond the best hit so far) and the test of a leaf's triangles.
pub trait Visit {
    type Dist: Copy + PartialOrd;
    fn enter(&mut self, min: [f32; 3], max: [f32; 3]) -> Option<Self::Dist>;
    fn leaf(&mut self, first: u32, count: u32);
}

/// The BVH2 walk of every single-ray query (the f32 engines' and the f64 reference's): each
/// child box of a node is entered, a leaf is tested as soon as it is entered, and of two inner
/// children the nearer is visited next and the farther pushed. The stack holds at most
/// depth − 1 entries, and [`bvh::build`] guarantees depth ≤ [`MAX_DEPTH`]. The packet walk
/// (`cpu/packet.rs`) is the same order with a lane mask per box, written out for speed.
#[inline(always)]
pub fn walk<V: Visit>(nodes: &[BvhNode], v: &mut V) {
    let mut stack = [0u32; MAX_DEPTH];
    let mut sp = 0usize;
    let mut node = 0u32;
    loop {
        let mut next: [(u32, Option<V::Dist>); 2] = [(INVALID_INDEX, None); 2];
        let mut count = 0;
        for c in nodes[node as usize].children() {
            if c.child == INVALID_INDEX {
                continue;
            }
            let Some(t) = v.enter(c.min, c.max) else {
                continue;
            };
            if c.count > 0 {
                v.leaf(c.child, c.count);
            } else {
                next[count] = (c.child, Some(t));
                count += 1;
            }
        }
        match count {
            2 => {
                let (near, far) = if next[1].1 < next[0].1 {
                    (next[1].0, next[0].0)
                } else {
                    (next[0].0, next[1].0)
                };
                stack[sp] = far;
                sp += 1;
                node = near;
            }
            1 => node = next[0].0,
            _ => {
                if sp == 0 {
                    break;
                }
                sp -= 1;
                node = stack[sp];
            }
        }
    }
}

/// Ize's conservative slab factor 1 + 2γ(3), γ(n) = nε/(1 − nε), ε = 2⁻²⁴
/// (Ize, "Robust BVH Ray Traversal", JCGT 2(2), 2013).
pub const SLAB_FAR_SCALE: f32 =
    1.0 + 2.0 * (3.0 * f32::EPSILON * 0.5) / (1.0 - 3.0 * f32::EPSILON * 0.5);

/// 1/d per component, with ±f32::MAX where that is infinite (d = ±0, or |d| below 1/f32::MAX),
/// so (b − o)·inv is never 0·∞ = NaN: slab tests never meet a NaN. The GPU's slab test relies
/// on that (its min and max are plain compares, shaders/intersect.wgsl).
#[inline]
pub fn safe_inverse(d: Vec3) -> Vec3 {
    Vec3::new(safe_recip(d.x), safe_recip(d.y), safe_recip(d.z))
}

/// One component of [`safe_inverse`].
#[inline(always)]
pub fn safe_recip(c: f32) -> f32 {
    let r = 1.0 / c;
    if r.is_infinite() {
        f32::MAX.copysign(r)
    } else {
        r
    }
}

impl<'a> Geometry<'a> {
    /// Closest hit by testing every triangle.
    pub fn closest_hit_array(&self, ray: &Ray, filter: &impl HitFilter) -> Option<Hit> {
        let sr = ShearedRay::new(ray);
        let mut best: Option<Hit> = None;
        let mut t_max = f32::MAX;
        for (slot, tri) in self.triangles.iter().enumerate() {
            test_triangle(&sr, tri, slot, &mut t_max, &mut best, filter);
        }
        best
    }

    /// Closest hit by walking the BVH (nearer child first).
    pub fn closest_hit_bvh(&self, ray: &Ray, filter: &impl HitFilter) -> Option<Hit> {
        struct Query<'q, F> {
            triangles: &'q [GpuTriangle],
            sr: ShearedRay,
            o: Vec3A,
            inv: Vec3A,
            best: Option<Hit>,
            t_max: f32,
            filter: &'q F,
        }
        impl<F: HitFilter> Visit for Query<'_, F> {
            type Dist = f32;
            #[inline(always)]
            fn enter(&mut self, min: [f32; 3], max: [f32; 3]) -> Option<f32> {
                let t = slab(self.o, self.inv, min, max, self.t_max);
                (t <= self.t_max).then_some(t)
            }
            #[inline(always)]
            fn leaf(&mut self, first: u32, count: u32) {
                for slot in first..first + count {
                    let tri = &self.triangles[slot as usize];
                    let (t_max, best) = (&mut self.t_max, &mut self.best);
                    test_triangle(&self.sr, tri, slot as usize, t_max, best, self.filter);
                }
            }
        }
        let mut q = Query {
            triangles: self.triangles,
            sr: ShearedRay::new(ray),
            o: Vec3A::from(ray.origin),
            inv: Vec3A::from(safe_inverse(ray.dir)),
            best: None,
            t_max: f32::MAX,
            filter,
        };
        walk(self.nodes, &mut q);
        q.best
    }

    /// Closest hit with the given acceleration.
    #[inline]
    pub fn closest_hit(&self, ray: &Ray, accel: Accel, filter: &impl HitFilter) -> Option<Hit> {
        match accel {
            Accel::Array => self.closest_hit_array(ray, filter),
            Accel::Bvh => self.closest_hit_bvh(ray, filter),
        }
    }
}

/// The closest-hit step shared by every CPU traversal: the watertight test, the tie-break
/// (smaller t, then smaller scene index), then the filter (a rejected point is no hit).
#[inline(always)]
pub fn test_triangle(
    sr: &ShearedRay,
    tri: &GpuTriangle,
    slot: usize,
    t_max: &mut f32,
    best: &mut Option<Hit>,
    filter: &impl HitFilter,
) {
    let Some(h) = intersect(
        sr,
        Vec3::from(tri.v0),
        Vec3::from(tri.v1),
        Vec3::from(tri.v2),
        *t_max,
    ) else {
        return;
    };
    let better = match best {
        None => true,
        Some(b) => h.t < b.t || (h.t == b.t && tri.prim < b.prim),
    };
    if better && filter.accept(tri, h.bary) {
        *t_max = h.t;
        *best = Some(Hit {
            t: h.t,
            prim: tri.prim,
            slot: slot as u32,
            bary: h.bary,
        });
    }
}

/// Entry distance of the ray into box [min, max], or +∞ when it misses or the box starts
/// beyond `t_max`. The far distance is enlarged by [`SLAB_FAR_SCALE`] so rounding never
/// culls a box the ray touches.
#[inline(always)]
fn slab(o: Vec3A, inv: Vec3A, min: [f32; 3], max: [f32; 3], t_max: f32) -> f32 {
    let t0 = (Vec3A::from(min) - o) * inv;
    let t1 = (Vec3A::from(max) - o) * inv;
    let near = t0.min(t1).max_element().max(0.0);
    let far = t0.max(t1).min_element() * SLAB_FAR_SCALE;
    if near <= far && near <= t_max {
        near
    } else {
        f32::INFINITY
    }
}
