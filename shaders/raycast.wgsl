// One invocation per pixel of the current tile: the eye ray of the camera convention, the
// closest hit (array loop or BVH walk, chosen by the USE_BVH override), direct shading.

override USE_BVH: bool = true;

// The closest hit that is not cut out by an alpha mask: trace, and while the hit is cut out,
// trace again for the next hit after it in (t, triangle) order.
fn closest_visible_hit(r: ShearedRay, dir: vec3<f32>) -> Hit {
    var hit: Hit;
    var lo_t = 0.0;
    var lo_prim = INVALID_INDEX;
    loop {
        if USE_BVH {
            hit = closest_hit_bvh(r, dir, lo_t, lo_prim);
        } else {
            hit = closest_hit_array(r, lo_t, lo_prim);
        }
        if !hit.found || alpha_passes(load_triangle(hit.slot), hit.bary) {
            break;
        }
        lo_t = hit.t;
        lo_prim = hit.prim;
    }
    return hit;
}

// The workgroup's edge in invocations (the host sets it; 8 measured best on lavapipe). Each
// invocation draws a PACKET_W × PACKET_H block of pixels (packet.wgsl).
override WORKGROUP_SIDE: u32 = 8u;

@compute @workgroup_size(WORKGROUP_SIDE, WORKGROUP_SIDE, 1)
fn main(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(local_invocation_id) lid: vec3<u32>,
    @builtin(num_workgroups) groups: vec3<u32>,
) {
    // Workgroup rows are visited in a permuted order, so a driver that splits the grid into one
    // contiguous range per thread (llvmpipe does) gives each thread an even mix of cheap and
    // expensive parts of the image. row_step is coprime with the row count: a permutation.
    let row = (wid.y * params.row_step) % groups.y;
    let block = vec2<u32>(wid.x * WORKGROUP_SIDE + lid.x, row * WORKGROUP_SIDE + lid.y);
    let base = block * vec2<u32>(PACKET_W, PACKET_H);
    if base.x >= params.tile_w || base.y >= params.tile_h {
        return;
    }
    let origin = vec2<u32>(params.tile_x, params.tile_y);
    let pa = origin + base;
    let pb = pa + vec2<u32>(1u, 0u);
    let pc = pa + vec2<u32>(0u, 1u);
    let pd = pa + vec2<u32>(1u, 1u);
    let end = origin + vec2<u32>(params.tile_w, params.tile_h);
    let live = vec4<bool>(true, pb.x < end.x, pc.y < end.y, pd.x < end.x && pd.y < end.y);
    // k² stratified samples at the strata centres (i + 0.5) / k; k = 1 is the pixel centre.
    let k = max(params.spp_side, 1u);
    var sum = array<vec3<f32>, 4>();
    var first = vec4<u32>(INVALID_INDEX);
    for (var sy = 0u; sy < k; sy++) {
        for (var sx = 0u; sx < k; sx++) {
            let o = (vec2<f32>(f32(sx), f32(sy)) + 0.5) / f32(k);
            let da = eye_dir(pa, o);
            let db = eye_dir(pb, o);
            let dc = eye_dir(pc, o);
            let dd = eye_dir(pd, o);
            var p = Packet(
                packet_ray(params.eye, da),
                packet_ray(params.eye, db),
                packet_ray(params.eye, dc),
                packet_ray(params.eye, dd),
            );
            packet_visible_hits(&p, live);
            if sx == 0u && sy == 0u {
                first = vec4<u32>(p.a.best.prim, p.b.best.prim, p.c.best.prim, p.d.best.prim);
            }
            sum[0] += radiance_of(p.a.best, da);
            sum[1] += radiance_of(p.b.best, db);
            sum[2] += radiance_of(p.c.best, dc);
            sum[3] += radiance_of(p.d.best, dd);
        }
    }
    let n = f32(k * k);
    store_pixel(pa, sum[0] / n, first.x, live.x);
    store_pixel(pb, sum[1] / n, first.y, live.y);
    store_pixel(pc, sum[2] / n, first.z, live.z);
    store_pixel(pd, sum[3] / n, first.w, live.w);
}

// The camera convention's eye ray through point `o` ([0, 1)²) of pixel `px`, normalised.
fn eye_dir(px: vec2<u32>, o: vec2<f32>) -> vec3<f32> {
    let u = (2.0 * (f32(px.x) + o.x) / f32(params.width) - 1.0) * params.tan_half * params.aspect;
    let v = (1.0 - 2.0 * (f32(px.y) + o.y) / f32(params.height)) * params.tan_half;
    let d = params.forward + u * params.right + v * params.true_up;
    return d / length(d);
}

fn radiance_of(hit: Hit, dir: vec3<f32>) -> vec3<f32> {
    if hit.found {
        return shade_hit(hit, dir);
    }
    return params.background;
}

fn store_pixel(px: vec2<u32>, l: vec3<f32>, prim: u32, live: bool) {
    if live {
        let i = px.y * params.width + px.x;
        radiance[i] = vec4<f32>(l, 1.0);
        hit_ids[i] = prim;
    }
}
