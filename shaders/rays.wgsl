// A second entry point: closest hits for a list of arbitrary rays (the hard-case suite and any
// caller with its own rays). Same closest-hit query as the camera kernel.

struct GpuRay {
    origin: vec3<f32>,
    _pad0: u32,
    dir: vec3<f32>,
    _pad1: u32,
}

@group(0) @binding(11) var<storage, read> rays: array<GpuRay>;
// Per ray: (scene triangle index or INVALID_INDEX, bits of t).
@group(0) @binding(12) var<storage, read_write> ray_hits: array<vec2<u32>>;

// params.tile_x: first ray of this dispatch; params.tile_w: rays in it. Each invocation traces
// PACKET_W × PACKET_H consecutive rays of the list as one packet (packet.wgsl), whether or not
// they are coherent: the walk is correct for any rays, only slower for rays that part.
@compute @workgroup_size(64, 1, 1)
fn trace_rays(@builtin(global_invocation_id) gid: vec3<u32>) {
    let first = gid.x * PACKET_W * PACKET_H;
    if first >= params.tile_w {
        return;
    }
    var p = Packet(
        list_ray(first + $ku), // each ray
    );
    packet_visible_hits(&p);
    store_ray_hit(p.$r, first + $ku); // each ray
}

// Ray k of this dispatch; past the end, a dead ray (reading the last ray, never stored).
fn list_ray(k: u32) -> PacketRay {
    var q: PacketRay;
    q.live = k < params.tile_w;
    let ray = rays[params.tile_x + min(k, params.tile_w - 1u)];
    return ready(q, ray.origin, ray.dir);
}

fn store_ray_hit(q: PacketRay, k: u32) {
    if q.live {
        let prim = select(q.result.prim, CUT_SHORT, cut_short);
        ray_hits[params.tile_x + k] = vec2<u32>(prim, bitcast<u32>(q.result.t));
    }
}
