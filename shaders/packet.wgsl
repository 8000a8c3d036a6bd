// Packets of eye rays inside one invocation: the PACKET_W × PACKET_H rays of a pixel block walk
// the BVH together, as the CPU engine's 8×8 packets do (src/cpu/packet.rs). A node is entered
// when any ray of the packet touches it, and each fetched node and triangle is tested against
// every ray, so one fetch serves PACKET_W × PACKET_H rays. Each ray keeps its own closest hit under the same
// triangle test and tie-break as the one-ray walk, so the result is the same hit, bit for bit:
// box tests only decide which triangles are tried, and they are conservative.
//
// Why inside an invocation and not across a subgroup: llvmpipe runs an invocation's code on 8
// lanes of SIMD registers, and Mesa 22.3's subgroup reductions are loops over lanes (the dropped
// subgroup walk, docs/design.md "Experiments", measured slower). Within an invocation, "any ray of the
// packet" is plain arithmetic. The rays are written out one line each (a, b, c, ...): Mesa 22.3
// does not unroll a loop over an array of rays, and then every array access is a per-lane memory
// access. The host writes each line marked `// each ray` once per ray of the variant's packet
// (gpu::shader::expand_rays: `$r` the ray's field, `$k` its number, `$x`, `$y` its pixel in the
// block) and declares PACKET_W and PACKET_H (4×2).

// Whether some surface of the scene may be cut out by its alpha mask (the host sets it from
// SceneGeometry::may_cut_out). Without cut-outs the kernel has no alpha test at all: no
// material or texel fetch per hit, and no retrace.
override ALPHA_CUTOUTS: bool = true;

// One ray of a packet, and the pixel it samples. `best` is the closest hit so far, after the
// lower bound (lo_t, lo_prim) in (t, triangle) order (the alpha restart); `todo` says whether
// the ray still traces, `result` is its visible hit once it is done.
struct PacketRay {
    pixel: vec2<u32>,
    live: bool,
    r: ShearedRay,
    dir: vec3<f32>,
    inv: vec3<f32>,
    lo_t: f32,
    lo_prim: u32,
    best: Closest,
    todo: bool,
    result: Hit,
}

// Ray k draws pixel (k % PACKET_W, k / PACKET_W) of the block. Every packet operation
// below but the surface points of store_packet is one line per ray (a function of that ray's
// PacketRay, by value: naga 27's SPIR-V writer fails on a pointer to a member passed to a
// function).
struct Packet {
    $r: PacketRay, // each ray
}

// The ray of pixel `base + offset`; rays outside the tile are not `live` and never trace.
fn pixel_ray(base: vec2<u32>, offset: vec2<u32>) -> PacketRay {
    var q: PacketRay;
    let g = base + offset;
    q.pixel = vec2<u32>(params.tile_x, params.tile_y) + g;
    q.live = g.x < params.tile_w && g.y < params.tile_h;
    return q;
}

// The ray aimed through point `o` ([0, 1)²) of its pixel, ready to trace.
fn aim(q: PacketRay, o: vec2<f32>) -> PacketRay {
    if params.ortho_half_height > 0.0 {
        return ready(q, ortho_origin(q.pixel, o), params.forward);
    }
    return ready(q, params.eye, eye_dir(q.pixel, o));
}

// The ray from `origin` along `dir`, ready to trace (when live).
fn ready(q: PacketRay, origin: vec3<f32>, dir: vec3<f32>) -> PacketRay {
    var r = q;
    r.dir = dir;
    r.r = make_sheared(origin, dir);
    r.inv = safe_inverse(dir);
    r.lo_t = 0.0;
    r.lo_prim = INVALID_INDEX;
    r.todo = q.live;
    r.result = no_hit();
    return r;
}

// A closest hit that no triangle can improve: for rays outside the tile and rays already done.
fn dead_hit() -> Closest {
    return Closest(-1.0, INVALID_INDEX, 0u);
}

fn ray_slab(q: PacketRay, bmin: vec3<f32>, bmax: vec3<f32>) -> u32 {
    return bitcast<u32>(slab(q.r.origin, q.inv, bmin, bmax, q.lo_t, q.best.t));
}

// The nearest entry distance into the box over the packet's rays, or -1 if no ray enters it
// before its closest hit so far. One unsigned min per ray: an entry distance is +0 or
// positive, whose bits order like the numbers, and the bits of -1 (0xbf800000) are above them
// all.
fn packet_slab(p: ptr<function, Packet>, bmin: vec3<f32>, bmax: vec3<f32>) -> f32 {
    var m = 0xffffffffu;
    m = min(m, ray_slab((*p).$r, bmin, bmax)); // each ray
    return bitcast<f32>(m);
}

fn ray_test(q: PacketRay, tri: GpuTriangle, slot: u32, check_alpha: bool) -> Closest {
    return tested(q.r, q.dir, tri, slot, q.best, q.lo_t, q.lo_prim, check_alpha);
}

fn packet_test(p: ptr<function, Packet>, slot: u32, check_alpha: bool) {
    let tri = load_triangle(slot);
    (*p).$r.best = ray_test((*p).$r, tri, slot, check_alpha); // each ray
}

// The exhaustive loop, every triangle against every ray of the packet. llvmpipe stops loops
// after 65 535 iterations per invocation, all loops together (gallivm's loop limiter,
// LP_MAX_TGSI_LOOP_ITERATIONS), so it tests eight triangles per iteration: exact up to 524 280
// triangles there. The host refuses larger array renders there.
fn packet_hits_array(p: ptr<function, Packet>) {
    let n = params.tri_count;
    var slot = 0u;
    for (; slot + 8u <= n; slot += 8u) {
        packet_test(p, slot, true);
        packet_test(p, slot + 1u, true);
        packet_test(p, slot + 2u, true);
        packet_test(p, slot + 3u, true);
        packet_test(p, slot + 4u, true);
        packet_test(p, slot + 5u, true);
        packet_test(p, slot + 6u, true);
        packet_test(p, slot + 7u, true);
    }
    for (; slot < n; slot++) {
        packet_test(p, slot, true);
    }
    cut_short = cut_short || slot != n;
}

// The BVH walk, nearest child first, for the whole packet: a node is entered when any ray
// enters its box (packet_slab). The walk alternates two loops (the "while-while" form of Aila
// and Laine 2009): inner nodes until the packet holds three visits' leaves (measured best
// against one, two and four) or is done, then those leaves' triangles. llvmpipe runs every
// loop body at least once and while any lane needs it, so a leaf loop nested in the node loop
// cost a triangle test for every node visit (93 % of the Crytek Sponza's node visits reach no
// leaf) and the longest of the lanes' leaves at every step. All pending leaves are tested in
// one loop: it costs the longest lane's total, not each range's.
fn packet_hits_bvh(p: ptr<function, Packet>) {
    var stack: array<u32, MAX_DEPTH>;
    var sp = 0u;
    var node = 0u;
    var finished = false;
    loop {
        var leaf0 = 0u;
        var n0 = 0u;
        var leaf1 = 0u;
        var n1 = 0u;
        var leaf2 = 0u;
        var n2 = 0u;
        var leaf3 = 0u;
        var n3 = 0u;
        var leaf4 = 0u;
        var n4 = 0u;
        var leaf5 = 0u;
        var n5 = 0u;
        var walked = false;
        loop {
            if node == INVALID_INDEX || n4 + n5 > 0u {
                walked = true;
                break;
            }
            let n = load_node(node);
            let tl = packet_slab(p, n.left_min, n.left_max);
            let tr = packet_slab(p, n.right_min, n.right_max);
            var next0 = INVALID_INDEX;
            var next1 = INVALID_INDEX;
            var t0 = 0.0;
            var t1 = 0.0;
            var count = 0u;
            var la = 0u;
            var na = 0u;
            var lb = 0u;
            var nb = 0u;
            if tl >= 0.0 && n.left_child != INVALID_INDEX {
                if n.left_count > 0u {
                    la = n.left_child;
                    na = n.left_count;
                } else {
                    next0 = n.left_child;
                    t0 = tl;
                    count = 1u;
                }
            }
            if tr >= 0.0 && n.right_child != INVALID_INDEX {
                if n.right_count > 0u {
                    lb = n.right_child;
                    nb = n.right_count;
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
            if n0 + n1 == 0u {
                leaf0 = la;
                n0 = na;
                leaf1 = lb;
                n1 = nb;
            } else if n2 + n3 == 0u {
                leaf2 = la;
                n2 = na;
                leaf3 = lb;
                n3 = nb;
            } else {
                leaf4 = la;
                n4 = na;
                leaf5 = lb;
                n5 = nb;
            }
            // Push, pop and move on without branches: llvmpipe stores to a per-lane stack one
            // lane at a time, each under a test of its lane mask, so the old push in both
            // arms of an `if` cost two such stores. The farther child is written to slot sp
            // on every visit (above the top, so harmless unless pushed: sp < MAX_DEPTH there,
            // as the BVH's depth is at most MAX_DEPTH) and the top read before.
            let swap = t1 < t0;
            let top = stack[max(sp, 1u) - 1u];
            stack[sp] = select(next1, next0, swap);
            if count == 2u {
                node = select(next0, next1, swap);
                sp += 1u;
            } else if count == 1u {
                node = next0;
            } else {
                node = select(top, INVALID_INDEX, sp == 0u);
                sp = max(sp, 1u) - 1u;
            }
        }
        cut_short = cut_short || !walked;
        var k = 0u;
        let m1 = n0 + n1;
        let m2 = m1 + n2;
        let m3 = m2 + n3;
        let m4 = m3 + n4;
        let total = m4 + n5;
        for (; k < total; k++) {
            var s = leaf5 + (k - m4);
            if k < n0 {
                s = leaf0 + k;
            } else if k < m1 {
                s = leaf1 + (k - n0);
            } else if k < m2 {
                s = leaf2 + (k - m1);
            } else if k < m3 {
                s = leaf3 + (k - m2);
            } else if k < m4 {
                s = leaf4 + (k - m3);
            }
            packet_test(p, s, false);
        }
        cut_short = cut_short || k != total;
        if node == INVALID_INDEX {
            finished = true;
            break;
        }
    }
    cut_short = cut_short || !finished;
}

// The closest hits that are not cut out by an alpha mask: rays whose hit is cut out trace again
// for the next hit after it in (t, triangle) order, while the others sit the retrace out as
// dead rays. On return each live ray's `result` is its visible hit.
fn packet_visible_hits(p: ptr<function, Packet>) {
    var settled = false;
    loop {
        (*p).$r.best = start_hit((*p).$r); // each ray
        if USE_BVH {
            packet_hits_bvh(p);
        } else {
            packet_hits_array(p);
        }
        (*p).$r = settle((*p).$r); // each ray
        var more = false;
        more = more || (*p).$r.todo; // each ray
        if !more {
            settled = true;
            break;
        }
    }
    cut_short = cut_short || !settled;
}

fn start_hit(q: PacketRay) -> Closest {
    if q.todo {
        return none_yet();
    }
    return dead_hit();
}

// After a trace, a ray still to do keeps a visible hit and is done, or moves its lower bound
// past a cut-out hit to trace again.
fn settle(q: PacketRay) -> PacketRay {
    var r = q;
    if q.todo {
        let tri = load_triangle(q.best.slot);
        let h = hit_record(q.r, q.best, tri);
        var passes = true;
        if ALPHA_CUTOUTS && h.found {
            passes = alpha_passes(tri, h.bary) && faces(tri, q.dir);
        }
        if passes {
            r.result = h;
            r.todo = false;
        } else {
            r.lo_t = h.t;
            r.lo_prim = h.prim;
        }
    }
    return r;
}

// Shades the packet's visible hits and adds each ray's sample to its pixel. The surface points
// are found one ray at a time, in a loop, not a line per ray: surface_point (texture lookups,
// emission) is the kernel's largest code, and one copy of it compiles in a fraction of the time
// of one per ray (the textured kernel with 4×2 packets: 0.28-0.32 s on lavapipe against
// 0.49-0.70 s). `k` is the same in every invocation, so neither the loop nor the switches
// diverge. The light loop runs once for the packet, so each light is fetched once for all its
// rays; each ray still sums its lights in the CPU engine's order (L_e + L_0 + L_1 + ...). Both
// loops count against llvmpipe's budget, so both report a cut.
fn store_packet(p: ptr<function, Packet>, samples: u32) {
    var s_$r: SurfacePoint; // each ray
    var k = 0u;
    for (; k < PACKET_W * PACKET_H; k++) {
        var q: PacketRay;
        switch k {
            case $ku: { q = (*p).$r; } // each ray
            default: {}
        }
        let s = surface_point(q.result, q.dir);
        switch k {
            case $ku: { s_$r = s; } // each ray
            default: {}
        }
    }
    cut_short = cut_short || k != PACKET_W * PACKET_H;
    var l_$r = s_$r.emission; // each ray
    var i = 0u;
    for (; i < params.light_count; i++) {
        let l = load_light(i);
        l_$r += light_term(l, s_$r); // each ray
    }
    cut_short = cut_short || i != params.light_count;
    store_sample((*p).$r, l_$r, samples); // each ray
}

// Adds the ray's radiance (`lit`, its shading if it hit) to its pixel's running sum over the
// samples, in the CPU engine's order (0 + l0 + l1 + ..., divided by the sample count after the
// last), and keeps the first sample's hit.
fn store_sample(q: PacketRay, lit: vec3<f32>, samples: u32) {
    if !q.live {
        return;
    }
    let l = select(params.background, lit, q.result.found);
    let i = (q.pixel.y - params.out_y) * params.out_w + (q.pixel.x - params.out_x);
    var sum = vec3<f32>(0.0);
    if params.sample > 0u {
        sum = radiance[i].xyz;
    }
    sum += l;
    if params.sample + 1u == samples {
        sum = sum / f32(samples);
    }
    radiance[i] = vec4<f32>(sum, 1.0);
    if cut_short {
        hit_ids[i] = CUT_SHORT;
    } else if params.sample == 0u {
        hit_ids[i] = q.result.prim;
    }
}

// The orthographic camera's ray origin for point `o` ([0, 1)²) of pixel `px` (src/camera.rs);
// the ray travels along params.forward.
fn ortho_origin(px: vec2<u32>, o: vec2<f32>) -> vec3<f32> {
    let h = params.ortho_half_height;
    let u = (2.0 * (f32(px.x) + o.x) / f32(params.width) - 1.0) * h * params.aspect;
    let v = (1.0 - 2.0 * (f32(px.y) + o.y) / f32(params.height)) * h;
    return params.eye + u * params.right + v * params.true_up;
}

// The camera convention's eye ray through point `o` ([0, 1)²) of pixel `px`, normalised.
fn eye_dir(px: vec2<u32>, o: vec2<f32>) -> vec3<f32> {
    let u = (2.0 * (f32(px.x) + o.x) / f32(params.width) - 1.0) * params.tan_half * params.aspect;
    let v = (1.0 - 2.0 * (f32(px.y) + o.y) / f32(params.height)) * params.tan_half;
    let d = params.forward + u * params.right + v * params.true_up;
    return d / length(d);
}
