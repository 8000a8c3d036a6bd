// Packets of eye rays inside one invocation: the PACKET_W × PACKET_H rays of a pixel block walk
// the BVH together, as the CPU engine's 8×8 packets do (src/cpu/packet.rs). A node is entered
// when any ray of the packet touches it, and each fetched node and triangle is tested against
// every ray, so one fetch serves PACKET rays. Each ray keeps its own closest hit under the same
// triangle test and tie-break as the one-ray walk, so the result is the same hit, bit for bit:
// box tests only decide which triangles are tried, and they are conservative.
//
// Why inside an invocation and not across a subgroup: llvmpipe runs an invocation's code on 8
// lanes of SIMD registers, and Mesa 22.3's subgroup reductions are loops over lanes (the dropped
// subgroup walk in docs/experiments/ measured slower). Within an invocation, "any ray of the
// packet" is plain arithmetic. The four rays are written out by hand (r0..r3): Mesa 22.3 does not
// unroll a loop over them, and then every array access is a per-lane memory access.

const PACKET_W: u32 = 2u;
const PACKET_H: u32 = 2u;

// One ray of a packet: the ray, its closest hit so far, and the lower bound (lo_t, lo_prim) in
// (t, triangle) order after which hits count (the alpha restart).
struct PacketRay {
    r: ShearedRay,
    inv: vec3<f32>,
    lo_t: f32,
    lo_prim: u32,
    best: Hit,
}

// Rays a, b, c, d are the pixels (0,0), (1,0), (0,1), (1,1) of the block.
struct Packet {
    a: PacketRay,
    b: PacketRay,
    c: PacketRay,
    d: PacketRay,
}

fn packet_ray(origin: vec3<f32>, dir: vec3<f32>) -> PacketRay {
    return PacketRay(make_sheared(origin, dir), safe_inverse(dir), 0.0, INVALID_INDEX, no_hit());
}

// A hit record that no triangle can improve: for rays outside the tile and rays already done.
fn dead_hit() -> Hit {
    return Hit(false, -1.0, INVALID_INDEX, 0u, vec3<f32>(0.0));
}

fn ray_slab(q: PacketRay, bmin: vec3<f32>, bmax: vec3<f32>) -> f32 {
    return slab(q.r.origin, q.inv, bmin, bmax, q.best.t);
}

// The nearest entry distance into the box over the packet's rays, or -1 if no ray enters it
// before its closest hit so far.
fn packet_slab(p: ptr<function, Packet>, bmin: vec3<f32>, bmax: vec3<f32>) -> f32 {
    let t = vec4<f32>(
        ray_slab((*p).a, bmin, bmax),
        ray_slab((*p).b, bmin, bmax),
        ray_slab((*p).c, bmin, bmax),
        ray_slab((*p).d, bmin, bmax),
    );
    let entered = t >= vec4<f32>(0.0);
    let near = select(vec4<f32>(F32_MAX), t, entered);
    return select(-1.0, min(min(near.x, near.y), min(near.z, near.w)), any(entered));
}

fn ray_test(q: PacketRay, tri: GpuTriangle, slot: u32, check_alpha: bool) -> Hit {
    return tested(q.r, tri, slot, q.best, q.lo_t, q.lo_prim, check_alpha);
}

// Function arguments below are values, not pointers into the packet: naga 27's SPIR-V writer
// fails on a pointer to a member passed to a function.
fn packet_test(p: ptr<function, Packet>, slot: u32, check_alpha: bool) {
    let tri = load_triangle(slot);
    (*p).a.best = ray_test((*p).a, tri, slot, check_alpha);
    (*p).b.best = ray_test((*p).b, tri, slot, check_alpha);
    (*p).c.best = ray_test((*p).c, tri, slot, check_alpha);
    (*p).d.best = ray_test((*p).d, tri, slot, check_alpha);
}

// closest_hit_array for every ray of the packet (eight triangles an iteration, see there).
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
}

// closest_hit_bvh for every ray of the packet: the same walk, with packet_slab for slab.
fn packet_hits_bvh(p: ptr<function, Packet>) {
    var stack: array<u32, MAX_DEPTH>;
    var sp = 0u;
    var node = 0u;
    loop {
        let n = load_node(node);
        let tl = packet_slab(p, n.left_min, n.left_max);
        let tr = packet_slab(p, n.right_min, n.right_max);
        var next0 = INVALID_INDEX;
        var next1 = INVALID_INDEX;
        var t0 = 0.0;
        var t1 = 0.0;
        var count = 0u;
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
            packet_test(p, select(leaf1 + (k - n0), leaf0 + k, k < n0), false);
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
}

// closest_visible_hit for the packet: rays whose hit is cut out by an alpha mask trace again
// past it while the others sit the retrace out as dead rays. On return each ray's `best` is its
// visible hit (unchanged for a ray not `live`).
fn packet_visible_hits(p: ptr<function, Packet>, live: vec4<bool>) {
    var todo = live;
    var out = *p;
    loop {
        (*p).a.best = start_hit(todo.x);
        (*p).b.best = start_hit(todo.y);
        (*p).c.best = start_hit(todo.z);
        (*p).d.best = start_hit(todo.w);
        if USE_BVH {
            packet_hits_bvh(p);
        } else {
            packet_hits_array(p);
        }
        // Dead rays find nothing, which counts as visible.
        let done = vec4<bool>(visible((*p).a.best), visible((*p).b.best), visible((*p).c.best), visible((*p).d.best));
        if todo.x && done.x { out.a.best = (*p).a.best; }
        if todo.y && done.y { out.b.best = (*p).b.best; }
        if todo.z && done.z { out.c.best = (*p).c.best; }
        if todo.w && done.w { out.d.best = (*p).d.best; }
        (*p).a = past_hit((*p).a);
        (*p).b = past_hit((*p).b);
        (*p).c = past_hit((*p).c);
        (*p).d = past_hit((*p).d);
        todo = todo & !done;
        if !any(todo) {
            break;
        }
    }
    (*p).a.best = out.a.best;
    (*p).b.best = out.b.best;
    (*p).c.best = out.c.best;
    (*p).d.best = out.d.best;
}

fn start_hit(todo: bool) -> Hit {
    if todo {
        return no_hit();
    }
    return dead_hit();
}

fn visible(h: Hit) -> bool {
    return !h.found || alpha_passes(load_triangle(h.slot), h.bary);
}

// The ray with its lower bound moved to its hit, for the next trace.
fn past_hit(q: PacketRay) -> PacketRay {
    var r = q;
    r.lo_t = q.best.t;
    r.lo_prim = q.best.prim;
    return r;
}
