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

// params.tile_x: first ray of this dispatch; params.tile_w: rays in it.
@compute @workgroup_size(64, 1, 1)
fn trace_rays(@builtin(global_invocation_id) gid: vec3<u32>) {
    if gid.x >= params.tile_w {
        return;
    }
    let i = params.tile_x + gid.x;
    let ray = rays[i];
    let hit = closest_visible_hit(make_sheared(ray.origin, ray.dir), ray.dir);
    ray_hits[i] = vec2<u32>(hit.prim, bitcast<u32>(hit.t));
}
