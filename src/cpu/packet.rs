//! Packet traversal of the BVH for coherent eye rays: 8×8 rays walk the tree together, the
//! slab and watertight tests run across the packet's lanes (auto-vectorised; AVX-512F or AVX2
//! where the CPU has them, `cpu::simd`), and each lane keeps its own closest hit.
//!
//! Exactness: a lane's triangle test is the scalar [`crate::accel::triangle::intersect`] step for step (the same f32
//! operations in the same order; Rust never contracts to fma), and every lane whose edge
//! function rounds to zero is redone by the scalar test with its f64 fallback. Box tests only
//! decide which triangles are tried and are conservative, so the packet result equals the
//! exhaustive loop bit for bit. Packets whose rays do not share an origin and shear axes are
//! traced one ray at a time.

use glam::Vec3;

use crate::accel::bvh::MAX_DEPTH;
use crate::accel::triangle::{axes_of_code, shear_axes, shear_code, ShearedRay};
use crate::accel::{safe_recip, Hit, SLAB_FAR_SCALE};
use crate::camera::{CameraFrame, Ray};
use crate::layout::INVALID_INDEX;
use crate::packed::PackedScene;
use crate::settings::Accel;

use super::simd::simd_variants;
pub use super::simd::{set_simd_cap, Simd};

/// Packet width and height in pixels.
pub const PW: u32 = 8;
pub const PH: u32 = 8;
/// Rays per packet.
pub const N: usize = (PW * PH) as usize;

struct Lanes {
    origin: Vec3,
    kx: usize,
    ky: usize,
    kz: usize,
    inv: [[f32; N]; 3],
    sx: [f32; N],
    sy: [f32; N],
    sz: [f32; N],
    best_t: [f32; N],
    best_prim: [u32; N],
    best_slot: [u32; N],
    bary: [[f32; N]; 3],
    /// Each lane's ray direction, for back-face culling.
    dir: [[f32; 3]; N],
    /// Per axis, whether lane 0's inverse direction is negative.
    negative: [bool; 3],
}

impl Lanes {
    /// Whether every lane's inverse direction has lane 0's sign on every axis (its octant).
    #[inline(always)]
    fn negative_in_every_lane(&self) -> bool {
        let mut same = true;
        for (inv, &neg) in self.inv.iter().zip(&self.negative) {
            same &= inv
                .iter()
                .fold(true, |all, &c| all & (c.is_sign_negative() == neg));
        }
        same
    }
}

/// Closest hits of `rays` (at most [`N`]); identical to [`PackedScene::closest_hit`] (either accel).
pub fn closest_hits(geom: &PackedScene, rays: &[Ray], out: &mut [Option<Hit>]) {
    closest_hits_with(geom, rays, out, Accel::Bvh);
}

/// The exhaustive loop over every triangle, tested across the packet's lanes as the BVH's
/// leaves are; identical to [`PackedScene::closest_hit`] with [`Accel::Array`] (the tie-break
/// makes the order of the tests irrelevant).
pub fn closest_hits_array(geom: &PackedScene, rays: &[Ray], out: &mut [Option<Hit>]) {
    closest_hits_with(geom, rays, out, Accel::Array);
}

/// [`closest_hits`] or [`closest_hits_array`] by `accel`.
pub fn closest_hits_with(geom: &PackedScene, rays: &[Ray], out: &mut [Option<Hit>], accel: Accel) {
    assert!(rays.len() <= N && out.len() == rays.len());
    if rays.is_empty() {
        return;
    }
    packet_simd(accel, geom, rays, out)
}

simd_variants! {
    /// [`packet`] compiled for the widest vectors the CPU has.
    fn packet_simd(accel: Accel, geom: &PackedScene, rays: &[Ray], out: &mut [Option<Hit>]) {
        packet(accel, geom, rays, out)
    }
}

simd_variants! {
    /// [`CameraFrame::rays_into`] for one packet's block, compiled for the widest vectors the
    /// CPU has (as baseline SSE code, it and the band loop had a third more samples under
    /// `ci/perf-cpu.sh`).
    pub fn eye_rays(
        frame: &CameraFrame,
        block: (u32, u32, u32, u32),
        offset: (f32, f32),
        out: &mut Vec<Ray>,
    ) {
        frame.rays_into::<N>(block, offset, out)
    }
}

/// The set-up, the walk and the results of one packet (1 ≤ `rays.len()` ≤ N); `inline(always)`,
/// so each caller below gets its own copy compiled with its vector extension.
#[inline(always)]
fn packet(accel: Accel, geom: &PackedScene, rays: &[Ray], out: &mut [Option<Hit>]) {
    let origin = rays[0].origin;
    let mut same_origin = true;
    // Directions by axis; unused lanes repeat ray 0 (their results are dropped).
    let mut dir = [[0.0f32; 3]; N];
    let mut d = [[0.0f32; N]; 3];
    for i in 0..N {
        let r = &rays[if i < rays.len() { i } else { 0 }];
        same_origin &= r.origin == origin;
        dir[i] = r.dir.to_array();
        for (axis, c) in d.iter_mut().zip(dir[i]) {
            axis[i] = c;
        }
    }
    // Each lane's shear code (what decides its shear axes), all lanes in one vector loop.
    let mut code = [0u32; N];
    for (i, code) in code.iter_mut().enumerate() {
        *code = shear_code([d[0][i], d[1][i], d[2][i]]);
    }
    let same_axes = code.iter().fold(true, |all, &c| all & (c == code[0]));
    if !(same_origin && same_axes) {
        trace_groups(geom, rays, out, accel);
        return;
    }
    // Lane 0 is ray 0: its code gives the shared axes.
    let (kx, ky, kz) = axes_of_code(code[0]);
    let mut l = Lanes {
        origin,
        kx,
        ky,
        kz,
        inv: [[0.0; N]; 3],
        sx: [0.0; N],
        sy: [0.0; N],
        sz: [0.0; N],
        best_t: [f32::MAX; N],
        best_prim: [u32::MAX; N],
        best_slot: [0; N],
        bary: [[0.0; N]; 3],
        dir,
        negative: [false; 3],
    };
    // The shear of ShearedRay::new and safe_inverse, lane by lane in one vector loop.
    let (dx, dy, dz) = (&d[kx], &d[ky], &d[kz]);
    for i in 0..N {
        l.sx[i] = dx[i] / dz[i];
        l.sy[i] = dy[i] / dz[i];
        l.sz[i] = 1.0 / dz[i];
        for (inv, axis) in l.inv.iter_mut().zip(&d) {
            inv[i] = safe_recip(axis[i]);
        }
    }
    l.negative = [0, 1, 2].map(|a| l.inv[a][0].is_sign_negative());
    match accel {
        Accel::Bvh if l.negative_in_every_lane() => traverse::<true>(geom, &mut l),
        Accel::Bvh => traverse::<false>(geom, &mut l),
        Accel::Array => every_triangle(geom, &mut l),
    }
    for (i, o) in out.iter_mut().enumerate() {
        *o = (l.best_prim[i] != u32::MAX).then(|| Hit {
            t: l.best_t[i],
            prim: l.best_prim[i],
            slot: l.best_slot[i],
            bary: [l.bary[0][i], l.bary[1][i], l.bary[2][i]],
        });
    }
}

/// A packet whose rays do not share an origin and shear axes, split into groups that do (a wide
/// view's edge packets straddle the 45° between two dominant axes); small groups go one ray at
/// a time.
fn trace_groups(geom: &PackedScene, rays: &[Ray], out: &mut [Option<Hit>], accel: Accel) {
    let key = |r: &Ray| (r.origin, shear_axes(r.dir.to_array()));
    let mut done = [false; N];
    for first in 0..rays.len() {
        if done[first] {
            continue;
        }
        let k = key(&rays[first]);
        let members: Vec<usize> = (first..rays.len())
            .filter(|&i| !done[i] && key(&rays[i]) == k)
            .collect();
        if members.len() <= SPARSE_LANES {
            for &i in &members {
                out[i] = geom.closest_hit(&rays[i], accel);
            }
        } else {
            let group: Vec<Ray> = members.iter().map(|&i| rays[i]).collect();
            let mut hits = vec![None; group.len()];
            closest_hits_with(geom, &group, &mut hits, accel);
            for (&i, h) in members.iter().zip(hits) {
                out[i] = h;
            }
        }
        for &i in &members {
            done[i] = true;
        }
    }
}

/// The array loop for a packet: every triangle against every lane. Almost every triangle misses
/// every lane, so a first pass computes only the edge functions and the full test runs where
/// some lane is inside or on an edge (the only lanes the full test can commit or redo).
#[inline(always)]
fn every_triangle(geom: &PackedScene, l: &mut Lanes) {
    let all = [true; N];
    for slot in 0..geom.triangles.len() {
        if let Some(verts) = any_lane_inside(geom, l, slot) {
            triangle_lanes(geom, l, slot, &verts, &all);
        }
    }
}

/// The triangle's vertices relative to the packet origin, permuted to the shear axes.
#[inline(always)]
fn sheared_vertices(l: &Lanes, tri: &crate::layout::GpuTriangle) -> [[f32; 3]; 3] {
    let o = l.origin;
    [tri.v0, tri.v1, tri.v2].map(|v| {
        // An array: see accel::triangle::intersect.
        let p = (Vec3::from(v) - o).to_array();
        [p[l.kx], p[l.ky], p[l.kz]]
    })
}

/// The edge functions u, v, w of lane `i` (Woop et al. 2013), as [`triangle_lanes_impl`]
/// computes them.
#[inline(always)]
fn edge_functions(l: &Lanes, [a, b, c]: &[[f32; 3]; 3], i: usize) -> (f32, f32, f32) {
    let (sx, sy) = (l.sx[i], l.sy[i]);
    let ax = a[0] - sx * a[2];
    let ay = a[1] - sy * a[2];
    let bx = b[0] - sx * b[2];
    let by = b[1] - sy * b[2];
    let cx = c[0] - sx * c[2];
    let cy = c[1] - sy * c[2];
    (cx * by - cy * bx, ax * cy - ay * cx, bx * ay - by * ax)
}

/// The triangle's sheared vertices if some lane is inside it or on one of its edges (u, v, w not
/// of mixed signs), for the full test to reuse.
#[inline(always)]
fn any_lane_inside(geom: &PackedScene, l: &Lanes, slot: usize) -> Option<[[f32; 3]; 3]> {
    let v = sheared_vertices(l, &geom.triangles[slot]);
    // An integer or-reduction, which vectorises (a `bool` fold or an early-exit `any` did not).
    let mut any = 0u32;
    for i in 0..N {
        let (u, v, w) = edge_functions(l, &v, i);
        any |= !((u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0)) as u32;
    }
    (any != 0).then_some(v)
}

/// Each lane's entry distance into one box in `near` (+∞ where it misses), and the nearest
/// of them (+∞ when no lane enters). No lane mask: only leaves need one, and storing it for
/// every box cost more than deriving it from `near` at the leaves. With `ONE_OCTANT` every
/// lane's inverse direction has the signs of lane 0's, so each axis's entry and exit planes
/// are known for the whole packet and each lane skips the min and max that sort its two slab
/// distances (the same values: with 1/d > 0 the plane at `min` is entered first, with 1/d < 0
/// the plane at `max`).
#[inline(always)]
fn slab_lanes<const ONE_OCTANT: bool>(
    l: &Lanes,
    min: [f32; 3],
    max: [f32; 3],
    near: &mut [f32; N],
) -> f32 {
    let o = l.origin;
    let d0 = [min[0] - o.x, min[1] - o.y, min[2] - o.z];
    let d1 = [max[0] - o.x, max[1] - o.y, max[2] - o.z];
    if (0..3).all(|a| d0[a] < 0.0 && d1[a] > 0.0) {
        // The box holds the packet's origin (every box above the eye): each axis's two slab
        // distances have opposite signs or are zero, so every lane enters at 0 and leaves at
        // or after 0, as the loop below would find.
        *near = [0.0; N];
        return 0.0;
    }
    // The entry and exit planes' offsets per axis for a one-octant packet.
    let (enter, exit) = if ONE_OCTANT {
        let pick = |a: usize, first: bool| if l.negative[a] != first { d0[a] } else { d1[a] };
        (
            [0, 1, 2].map(|a| pick(a, true)),
            [0, 1, 2].map(|a| pick(a, false)),
        )
    } else {
        (d0, d1)
    };
    // The nearest entry as an integer min of the distances' bits, which LLVM vectorises (it
    // keeps a float min's order): entry distances are +0, positive or +∞, whose bits order as
    // their values do. (A pass that halved the lanes' float array was an eighth of the walk.)
    let mut nearest = f32::INFINITY.to_bits();
    for (i, near) in near.iter_mut().enumerate() {
        let mut t_in = 0.0f32;
        // Set by the x axis: starting the min there saves one against +∞ (no distance is NaN,
        // so the value is the same).
        let mut t_out = f32::INFINITY;
        for a in 0..3 {
            let t0 = enter[a] * l.inv[a][i];
            let t1 = exit[a] * l.inv[a][i];
            let (lo, hi) = if ONE_OCTANT || t0 < t1 {
                (t0, t1)
            } else {
                (t1, t0)
            };
            t_in = if lo > t_in { lo } else { t_in };
            t_out = if a == 0 || hi < t_out { hi } else { t_out };
        }
        let hit = t_in <= t_out * SLAB_FAR_SCALE && t_in <= l.best_t[i];
        *near = if hit { t_in } else { f32::INFINITY };
        nearest = nearest.min(near.to_bits());
    }
    f32::from_bits(nearest)
}

/// Tests one triangle against the lanes in `mask`, exactly as the scalar test would.
#[inline(always)]
fn triangle_lanes(
    geom: &PackedScene,
    l: &mut Lanes,
    slot: usize,
    verts: &[[f32; 3]; 3],
    mask: &[bool; N],
) {
    let tri = &geom.triangles[slot];
    let m = &geom.materials[tri.material as usize];
    if m.alpha_mode == crate::layout::ALPHA_MASK || m.flags & crate::layout::MATERIAL_CULL_BACK != 0
    {
        triangle_lanes_impl::<true>(geom, l, slot, verts, mask);
    } else {
        triangle_lanes_impl::<false>(geom, l, slot, verts, mask);
    }
}

/// With `MASKED`, a lane's improving hit is committed only if the alpha mask and back-face
/// culling keep it (the texture is read for those lanes alone); without, commits are
/// branch-free selects.
#[inline(always)]
fn triangle_lanes_impl<const MASKED: bool>(
    geom: &PackedScene,
    l: &mut Lanes,
    slot: usize,
    verts: &[[f32; 3]; 3],
    mask: &[bool; N],
) {
    let tri = &geom.triangles[slot];
    let (akz, bkz, ckz) = (verts[0][2], verts[1][2], verts[2][2]);
    let prim = tri.prim;
    let mut redo = [false; N];
    let mut improves = [false; N];
    let mut cand = [[0.0f32; N]; 4];
    // Whether any lane is redone or improves: most calls have neither, and skip the lane loops
    // below (integer or-reductions, as in any_lane_inside).
    let (mut any_redo, mut any_improves) = (0u32, 0u32);
    for i in 0..N {
        let sz = l.sz[i];
        let (u, v, w) = edge_functions(l, verts, i);
        let zero = u == 0.0 || v == 0.0 || w == 0.0;
        redo[i] = zero && mask[i];
        any_redo |= redo[i] as u32;
        let outside = (u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0);
        let det = u + v + w;
        let az = sz * akz;
        let bz = sz * bkz;
        let cz = sz * ckz;
        let t_scaled = u * az + v * bz + w * cz;
        let inv_det = 1.0 / det;
        let t = t_scaled * inv_det;
        let best = l.best_t[i];
        let ok = mask[i] && !zero && !outside && det != 0.0 && t > 0.0 && t <= best;
        let better = ok && (t < best || (t == best && prim < l.best_prim[i]));
        let (bu, bv, bw) = (u * inv_det, v * inv_det, w * inv_det);
        if MASKED {
            improves[i] = better;
            any_improves |= better as u32;
            cand[0][i] = t;
            cand[1][i] = bu;
            cand[2][i] = bv;
            cand[3][i] = bw;
        } else {
            l.best_t[i] = if better { t } else { best };
            l.best_prim[i] = if better { prim } else { l.best_prim[i] };
            l.best_slot[i] = if better { slot as u32 } else { l.best_slot[i] };
            l.bary[0][i] = if better { bu } else { l.bary[0][i] };
            l.bary[1][i] = if better { bv } else { l.bary[1][i] };
            l.bary[2][i] = if better { bw } else { l.bary[2][i] };
        }
    }
    if MASKED && any_improves != 0 {
        for i in (0..N).filter(|&i| improves[i]) {
            let bary = [cand[1][i], cand[2][i], cand[3][i]];
            if geom.surface_passes(tri, bary, glam::Vec3::from(l.dir[i])) {
                l.best_t[i] = cand[0][i];
                l.best_prim[i] = prim;
                l.best_slot[i] = slot as u32;
                for (lane, b) in l.bary.iter_mut().zip(bary) {
                    lane[i] = b;
                }
            }
        }
    }
    if any_redo != 0 {
        for i in (0..N).filter(|&i| redo[i]) {
            scalar_lane(geom, l, slot, i);
        }
    }
}

/// Leaves reached by at most this many lanes are tested one lane at a time.
const SPARSE_LANES: usize = 4;

/// The scalar test of one lane against one triangle, with the tie-break and alpha mask.
#[inline(always)]
fn scalar_lane(geom: &PackedScene, l: &mut Lanes, slot: usize, i: usize) {
    // Lane i's ShearedRay::new, from the values the lanes hold.
    let s = &ShearedRay {
        origin: l.origin,
        kx: l.kx,
        ky: l.ky,
        kz: l.kz,
        sx: l.sx[i],
        sy: l.sy[i],
        sz: l.sz[i],
    };
    let mut best = (l.best_prim[i] != u32::MAX).then(|| Hit {
        t: l.best_t[i],
        prim: l.best_prim[i],
        slot: l.best_slot[i],
        bary: [l.bary[0][i], l.bary[1][i], l.bary[2][i]],
    });
    let mut t_max = l.best_t[i];
    let dir = glam::Vec3::from(l.dir[i]);
    let alpha = |t: &crate::layout::GpuTriangle, b| geom.surface_passes(t, b, dir);
    crate::accel::test_triangle(
        s,
        &geom.triangles[slot],
        slot,
        &mut t_max,
        &mut best,
        &alpha,
    );
    if let Some(h) = best {
        l.best_t[i] = h.t;
        l.best_prim[i] = h.prim;
        l.best_slot[i] = h.slot;
        for k in 0..3 {
            l.bary[k][i] = h.bary[k];
        }
    }
}

/// The walk of [`crate::accel::walk`] with a lane mask per box and the packet's farthest hit
/// kept with each stack entry. It is its own loop on purpose: a shared descend-or-pop helper
/// taking the stack by reference was 3–8 % slower in three alternating runs (likely the stack
/// pointer leaving its register; within this machine's run-to-run noise, so not certain).
#[inline(always)]
fn traverse<const ONE_OCTANT: bool>(geom: &PackedScene, l: &mut Lanes) {
    // Each entry keeps the packet's nearest entry distance into it, so a popped subtree that
    // starts beyond every lane's closest hit is skipped without reading it.
    let mut stack = [(0u32, 0.0f32); MAX_DEPTH];
    let mut sp = 0usize;
    let mut node = 0u32;
    let mut mask = [false; N];
    let mut lane_near = [f32::INFINITY; N];
    // The farthest closest hit of any lane, refreshed after every leaf.
    let mut farthest = f32::MAX;
    loop {
        let n = &geom.nodes[node as usize];
        let mut next = [INVALID_INDEX; 2];
        let mut next_t = [0.0f32; 2];
        let mut count = 0;
        for c in n.children() {
            let (min, max, child, cnt) = (c.min, c.max, c.child, c.count);
            // No packet-wide box test first: an interval bound over the lanes' inverse
            // directions culled too few boxes to pay for itself beside the vectorised slabs.
            if child == INVALID_INDEX {
                continue;
            }
            let nearest = slab_lanes::<ONE_OCTANT>(l, min, max, &mut lane_near);
            if nearest == f32::INFINITY {
                continue;
            }
            if cnt > 0 {
                for (m, &t) in mask.iter_mut().zip(&lane_near) {
                    *m = t != f32::INFINITY;
                }
                let active = mask.iter().filter(|&&m| m).count();
                if active <= SPARSE_LANES {
                    // Few rays reach this leaf: the scalar test per ray is cheaper than all lanes.
                    for i in (0..N).filter(|&i| mask[i]) {
                        for slot in child..child + cnt {
                            scalar_lane(geom, l, slot as usize, i);
                        }
                    }
                } else {
                    // The edge functions alone first, as the array loop does: most triangles
                    // of a leaf miss every lane, which then skip the division and the commits.
                    for slot in child..child + cnt {
                        if let Some(verts) = any_lane_inside(geom, l, slot as usize) {
                            triangle_lanes(geom, l, slot as usize, &verts, &mask);
                        }
                    }
                }
                // An integer max of positive distances' bits, as slab_lanes' min.
                farthest = f32::from_bits(l.best_t.iter().fold(0, |m, t| t.to_bits().max(m)));
            } else {
                // An inner node's nearest entry orders and culls the stack.
                next[count] = child;
                next_t[count] = nearest;
                count += 1;
            }
        }
        match count {
            2 => {
                let (near, far) = if next_t[1] < next_t[0] {
                    (next[1], (next[0], next_t[0]))
                } else {
                    (next[0], (next[1], next_t[1]))
                };
                stack[sp] = far;
                sp += 1;
                node = near;
            }
            1 => node = next[0],
            _ => loop {
                if sp == 0 {
                    return;
                }
                sp -= 1;
                let (far, far_t) = stack[sp];
                if far_t <= farthest {
                    node = far;
                    break;
                }
            },
        }
    }
}
