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

// 1/d with +-F32_MAX for +-0 so (b - o) * inv is never 0 * inf.
fn safe_inverse(d: vec3<f32>) -> vec3<f32> {
    let negative = (bitcast<vec3<u32>>(d) & vec3<u32>(0x80000000u)) != vec3<u32>(0u);
    let big = select(vec3<f32>(F32_MAX), vec3<f32>(-F32_MAX), negative);
    return select(vec3<f32>(1.0) / d, big, d == vec3<f32>(0.0));
}

// Ize's 1 + 2*gamma(3) plus a few ulps of margin for the GPU's division (Vulkan allows 2.5 ulp),
// so no box that the ray touches is culled.
const GPU_SLAB_FAR_SCALE: f32 = 1.000001;

// Entry distance into [bmin, bmax] (>= 0), or -1 when missed or beyond t_max.
fn slab(o: vec3<f32>, inv: vec3<f32>, bmin: vec3<f32>, bmax: vec3<f32>, t_max: f32) -> f32 {
    let t0 = (bmin - o) * inv;
    let t1 = (bmax - o) * inv;
    let lo = min(t0, t1);
    let hi = max(t0, t1);
    let near = max(max(max(lo.x, lo.y), lo.z), 0.0);
    let far = min(min(hi.x, hi.y), hi.z) * GPU_SLAB_FAR_SCALE;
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

// Closest hit so far: ties go to the smaller scene triangle index. Only hits after the lower
// bound (lo_t, lo_prim) in (t, triangle) order count. The BVH walk leaves alpha masks out
// (`check_alpha` false) and the kernel restarts past a cut-out hit, so the walk carries no
// texture code: llvmpipe executes both sides of a branch under a lane mask, and texture code in
// this loop cost 5x. The array loop tests alpha inline instead, because llvmpipe's loop budget
// (65 535 iterations per invocation, all loops together) does not allow restarting it.
fn test_triangle(r: ShearedRay, slot: u32, best: ptr<function, Hit>, lo_t: f32, lo_prim: u32, check_alpha: bool) {
    *best = tested(r, load_triangle(slot), slot, *best, lo_t, lo_prim, check_alpha);
}

// The closest hit after testing the fetched triangle `tri` at `slot` against `best` (a value,
// not a pointer, so a packet can test one fetch against each of its rays).
fn tested(r: ShearedRay, tri: GpuTriangle, slot: u32, best: Hit, lo_t: f32, lo_prim: u32, check_alpha: bool) -> Hit {
    let h = intersect_triangle(r, tri.v0, tri.v1, tri.v2, best.t);
    let after = h.t > lo_t || (h.t == lo_t && tri.prim > lo_prim);
    if h.hit && after && (!best.found || h.t < best.t || (h.t == best.t && tri.prim < best.prim)) {
        if !check_alpha || alpha_passes(tri, h.bary) {
            return Hit(true, h.t, tri.prim, slot, h.bary);
        }
    }
    return best;
}

fn no_hit() -> Hit {
    return Hit(false, F32_MAX, INVALID_INDEX, 0u, vec3<f32>(0.0));
}

// llvmpipe stops loops after 65 535 iterations per invocation, all loops together (gallivm's
// loop limiter, LP_MAX_TGSI_LOOP_ITERATIONS), so the exhaustive loop tests eight triangles per
// iteration: exact up to 524 280 triangles there. The host refuses larger array renders there.
fn closest_hit_array(r: ShearedRay, lo_t: f32, lo_prim: u32) -> Hit {
    var best = no_hit();
    let n = params.tri_count;
    var slot = 0u;
    for (; slot + 8u <= n; slot += 8u) {
        test_triangle(r, slot, &best, lo_t, lo_prim, true);
        test_triangle(r, slot + 1u, &best, lo_t, lo_prim, true);
        test_triangle(r, slot + 2u, &best, lo_t, lo_prim, true);
        test_triangle(r, slot + 3u, &best, lo_t, lo_prim, true);
        test_triangle(r, slot + 4u, &best, lo_t, lo_prim, true);
        test_triangle(r, slot + 5u, &best, lo_t, lo_prim, true);
        test_triangle(r, slot + 6u, &best, lo_t, lo_prim, true);
        test_triangle(r, slot + 7u, &best, lo_t, lo_prim, true);
    }
    for (; slot < n; slot++) {
        test_triangle(r, slot, &best, lo_t, lo_prim, true);
    }
    return best;
}

fn closest_hit_bvh(r: ShearedRay, dir: vec3<f32>, lo_t: f32, lo_prim: u32) -> Hit {
    var best = no_hit();
    let inv = safe_inverse(dir);
    var stack: array<u32, MAX_DEPTH>;
    var sp = 0u;
    var node = 0u;
    loop {
        let n = load_node(node);
        let tl = slab(r.origin, inv, n.left_min, n.left_max, best.t);
        let tr = slab(r.origin, inv, n.right_min, n.right_max, best.t);
        var next0 = INVALID_INDEX;
        var next1 = INVALID_INDEX;
        var t0 = 0.0;
        var t1 = 0.0;
        var count = 0u;
        // Leaf children are gathered and tested in one loop: llvmpipe runs a loop while any
        // lane needs it, so one loop over both ranges costs the longer range, not both loops
        // (on lavapipe ~12 % faster than a loop per child, in six alternating runs that all agreed).
        var leaf0 = 0u;
        var n0 = 0u;
        var leaf1 = 0u;
        var n1 = 0u;
        if tl >= 0.0 && n.left_child != INVALID_INDEX {
            if n.left_count > 0u {
                leaf0 = n.left_child;
                n0 = n.left_count;
            } else {
                next0 = n.left_child;
                t0 = tl;
                count = 1u;
            }
        }
        if tr >= 0.0 && n.right_child != INVALID_INDEX {
            if n.right_count > 0u {
                leaf1 = n.right_child;
                n1 = n.right_count;
            } else if count == 0u {
                next0 = n.right_child;
                t0 = tr;
                count = 1u;
            } else {
                next1 = n.right_child;
                t1 = tr;
                count = 2u;
            }
        }
        for (var k = 0u; k < n0 + n1; k++) {
            let s = select(leaf1 + (k - n0), leaf0 + k, k < n0);
            test_triangle(r, s, &best, lo_t, lo_prim, false);
        }
        if count == 2u {
            if t1 < t0 {
                stack[sp] = next0;
                node = next1;
            } else {
                stack[sp] = next1;
                node = next0;
            }
            sp += 1u;
        } else if count == 1u {
            node = next0;
        } else {
            if sp == 0u {
                break;
            }
            sp -= 1u;
            node = stack[sp];
        }
    }
    return best;
}
