// Watertight ray/triangle test (Woop, Benthin, Wald, JCGT 2013) and the robust slab test
// (Ize, JCGT 2013): the same algorithm, step for step, as src/accel/triangle.rs and
// src/accel/mod.rs.

struct ShearedRay {
    origin: vec3<f32>,
    kx: u32,
    ky: u32,
    kz: u32,
    s: vec3<f32>,
}

fn make_sheared(origin: vec3<f32>, d: vec3<f32>) -> ShearedRay {
    let a = abs(d);
    var kz = 2u;
    if a.x > a.y {
        if a.x > a.z { kz = 0u; }
    } else if a.y > a.z {
        kz = 1u;
    }
    var kx = (kz + 1u) % 3u;
    var ky = (kx + 1u) % 3u;
    if d[kz] < 0.0 {
        let t = kx;
        kx = ky;
        ky = t;
    }
    return ShearedRay(origin, kx, ky, kz, vec3<f32>(d[kx] / d[kz], d[ky] / d[kz], 1.0 / d[kz]));
}

struct TriHit {
    hit: bool,
    t: f32,
    bary: vec3<f32>,
}

fn intersect_triangle(r: ShearedRay, v0: vec3<f32>, v1: vec3<f32>, v2: vec3<f32>, t_max: f32) -> TriHit {
    var miss: TriHit;
    miss.hit = false;
    let a = v0 - r.origin;
    let b = v1 - r.origin;
    let c = v2 - r.origin;
    let ax = a[r.kx] - r.s.x * a[r.kz];
    let ay = a[r.ky] - r.s.y * a[r.kz];
    let bx = b[r.kx] - r.s.x * b[r.kz];
    let by = b[r.ky] - r.s.y * b[r.kz];
    let cx = c[r.kx] - r.s.x * c[r.kz];
    let cy = c[r.ky] - r.s.y * c[r.kz];
    var u = cx * by - cy * bx;
    var v = ax * cy - ay * cx;
    var w = bx * ay - by * ax;
    if u == 0.0 || v == 0.0 || w == 0.0 {
        // Recompute with exact products (edge_f64.wgsl, or edge_f32.wgsl on devices without f64).
        u = exact_edge(cx, by, cy, bx);
        v = exact_edge(ax, cy, ay, cx);
        w = exact_edge(bx, ay, by, ax);
    }
    if (u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0) {
        return miss;
    }
    let det = u + v + w;
    if det == 0.0 {
        return miss;
    }
    let az = r.s.z * a[r.kz];
    let bz = r.s.z * b[r.kz];
    let cz = r.s.z * c[r.kz];
    let t_scaled = u * az + v * bz + w * cz;
    let inv_det = 1.0 / det;
    let t = t_scaled * inv_det;
    if !(t > 0.0 && t <= t_max) {
        return miss;
    }
    return TriHit(true, t, vec3<f32>(u, v, w) * inv_det);
}

// 1/d, with +-F32_MAX where that is infinite (d = +-0, or |d| below 1/F32_MAX), so that
// (b - o) * inv is never 0 * inf: slab tests then never meet a NaN.
fn safe_inverse(d: vec3<f32>) -> vec3<f32> {
    let r = vec3<f32>(1.0) / d;
    let negative = (bitcast<vec3<u32>>(r) & vec3<u32>(0x80000000u)) != vec3<u32>(0u);
    let big = select(vec3<f32>(F32_MAX), vec3<f32>(-F32_MAX), negative);
    return select(r, big, abs(r) > vec3<f32>(F32_MAX));
}

// min and max for operands that are never NaN (slab distances, see safe_inverse). WGSL's
// min/max must return the other operand for a NaN, which llvmpipe builds from three
// instructions (min, an unordered compare and a blend); a compare and a select are one
// vminps/vmaxps on x86.
fn min3v(a: vec3<f32>, b: vec3<f32>) -> vec3<f32> {
    return select(b, a, a < b);
}

fn max3v(a: vec3<f32>, b: vec3<f32>) -> vec3<f32> {
    return select(b, a, a > b);
}

fn min1(a: f32, b: f32) -> f32 {
    return select(b, a, a < b);
}

fn max1(a: f32, b: f32) -> f32 {
    return select(b, a, a > b);
}

// Ize's 1 + 2*gamma(3) plus a few ulps of margin for the GPU's division (Vulkan allows 2.5 ulp),
// so no box that the ray touches is culled.
const GPU_SLAB_FAR_SCALE: f32 = 1.000001;

// A retrace after a cut-out hit at t skips the boxes that end before GPU_RETRACE_SCALE * t: the
// box test bounds the exact distances, and 10^-5 (about 80 ulps) leaves room for the triangle
// test's rounding of its own t, so a triangle whose computed t comes after the cut-out hit is
// not in a skipped box.
const GPU_RETRACE_SCALE: f32 = 0.99999;

// Entry distance into [bmin, bmax] (>= GPU_RETRACE_SCALE * t_min >= 0), or -1 when missed,
// beyond t_max or left before that.
fn slab(o: vec3<f32>, inv: vec3<f32>, bmin: vec3<f32>, bmax: vec3<f32>, t_min: f32, t_max: f32) -> f32 {
    let t0 = (bmin - o) * inv;
    let t1 = (bmax - o) * inv;
    let lo = min3v(t0, t1);
    let hi = max3v(t0, t1);
    let near = max1(max1(max1(lo.x, lo.y), lo.z), t_min * GPU_RETRACE_SCALE);
    let far = min1(min1(hi.x, hi.y), hi.z) * GPU_SLAB_FAR_SCALE;
    if near <= far && near <= t_max {
        return near;
    }
    return -1.0;
}

struct Hit {
    found: bool,
    t: f32,
    prim: u32,
    slot: u32,
    bary: vec3<f32>,
}

// The closest hit so far during a search: distance, scene triangle (INVALID_INDEX for none) and
// slot in leaf order. Its barycentrics are recomputed once the search is done (hit_record):
// a small per-ray state is what keeps llvmpipe's register spills down in the walk.
struct Closest {
    t: f32,
    prim: u32,
    slot: u32,
}

// Closest hit so far: ties go to the smaller scene triangle index. Only hits after the lower
// bound (lo_t, lo_prim) in (t, triangle) order count. The BVH walk leaves alpha masks out
// (`check_alpha` false) and the kernel restarts past a cut-out hit, so the walk carries no
// texture code: llvmpipe executes both sides of a branch under a lane mask, and texture code in
// this loop cost 5x. The array loop tests alpha inline instead, because llvmpipe's loop budget
// (65 535 iterations per invocation, all loops together) does not allow restarting it.
// `best` is a value, not a pointer, so that a packet tests one fetch against each of its rays.
// With no hit yet, best is (F32_MAX, INVALID_INDEX): any hit is at most F32_MAX away and every
// scene index is below INVALID_INDEX, so the comparison needs no separate "found" flag.
fn tested(r: ShearedRay, dir: vec3<f32>, tri: GpuTriangle, slot: u32, best: Closest, lo_t: f32, lo_prim: u32, check_alpha: bool) -> Closest {
    let h = intersect_triangle(r, tri.v0, tri.v1, tri.v2, best.t);
    let after = h.t > lo_t || (h.t == lo_t && tri.prim > lo_prim);
    if h.hit && after && (h.t < best.t || (h.t == best.t && tri.prim < best.prim)) {
        if !check_alpha || !ALPHA_CUTOUTS || (faces(tri, dir) && alpha_passes(tri, h.bary)) {
            return Closest(h.t, tri.prim, slot);
        }
    }
    return best;
}

fn none_yet() -> Closest {
    return Closest(F32_MAX, INVALID_INDEX, 0u);
}

fn no_hit() -> Hit {
    return Hit(false, F32_MAX, INVALID_INDEX, 0u, vec3<f32>(0.0));
}

// The full record of a search's closest hit `c`, whose triangle is `tri` (the caller loads it
// once for this and the alpha test): its barycentrics from the same triangle test on the same
// ray, so the same bits as during the search.
fn hit_record(r: ShearedRay, c: Closest, tri: GpuTriangle) -> Hit {
    if c.prim == INVALID_INDEX {
        return no_hit();
    }
    let h = intersect_triangle(r, tri.v0, tri.v1, tri.v2, F32_MAX);
    return Hit(true, c.t, c.prim, c.slot, h.bary);
}
