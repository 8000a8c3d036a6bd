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

// The workgroup's edge in pixels (the host sets it; 8 measured best on lavapipe).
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
    let gid = vec2<u32>(wid.x * WORKGROUP_SIDE + lid.x, row * WORKGROUP_SIDE + lid.y);
    if gid.x >= params.tile_w || gid.y >= params.tile_h {
        return;
    }
    let x = params.tile_x + gid.x;
    let y = params.tile_y + gid.y;
    // k² stratified samples at the strata centres (i + 0.5) / k; k = 1 is the pixel centre.
    let k = max(params.spp_side, 1u);
    var sum = vec3<f32>(0.0);
    var first = INVALID_INDEX;
    for (var sy = 0u; sy < k; sy++) {
        for (var sx = 0u; sx < k; sx++) {
            let ox = (f32(sx) + 0.5) / f32(k);
            let oy = (f32(sy) + 0.5) / f32(k);
            let u = (2.0 * (f32(x) + ox) / f32(params.width) - 1.0) * params.tan_half * params.aspect;
            let v = (1.0 - 2.0 * (f32(y) + oy) / f32(params.height)) * params.tan_half;
            let d = params.forward + u * params.right + v * params.true_up;
            let dir = d / length(d);
            let hit = closest_visible_hit(make_sheared(params.eye, dir), dir);
            if sx == 0u && sy == 0u {
                first = hit.prim;
            }
            var l = params.background;
            if hit.found {
                l = shade_hit(hit, dir);
            }
            sum += l;
        }
    }
    let i = y * params.width + x;
    radiance[i] = vec4<f32>(sum / f32(k * k), 1.0);
    hit_ids[i] = first;
}
