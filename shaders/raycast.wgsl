// The camera entry point: one invocation per PACKET_W × PACKET_H pixels of the current tile,
// their eye rays traced as one packet (packet.wgsl; array loop or BVH walk, chosen by the
// USE_BVH override), direct shading.

override USE_BVH: bool = true;

// The workgroup's edge in invocations (the host sets it; 8 measured best on lavapipe). Each
// invocation draws a PACKET_W × PACKET_H block of pixels (packet.wgsl).
override WORKGROUP_SIDE: u32 = 8u;

// The packet (in packets from the workgroup's corner) that invocation `lid` traces. Each run of 8
// consecutive invocations takes a 4×2 block of packets (16×4 pixels)
// instead of a row of 8: llvmpipe runs 8 consecutive invocations in the lanes of one 256-bit
// vector, each lane walking its own path, and a squarer block makes those paths more alike (−3 %
// frame time with 2×2 packets, docs/design.md). On GPUs with subgroups of 32 it is the same 8×4
// packets as rows would be.
// Sides that are not multiples of 4 keep the plain row order.
fn packet_in_workgroup(lid: vec2<u32>) -> vec2<u32> {
    if WORKGROUP_SIDE % 4u != 0u {
        return lid;
    }
    let i = lid.y * WORKGROUP_SIDE + lid.x;
    let run = i / 8u;
    let lane = i % 8u;
    let runs_per_row = WORKGROUP_SIDE / 4u;
    return vec2<u32>((run % runs_per_row) * 4u + lane % 4u, (run / runs_per_row) * 2u + lane / 4u);
}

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
    let block = vec2<u32>(wid.x, row) * WORKGROUP_SIDE + packet_in_workgroup(lid.xy);
    let base = block * vec2<u32>(PACKET_W, PACKET_H);
    if base.x >= params.tile_w || base.y >= params.tile_h {
        return;
    }
    var p = Packet(
        pixel_ray(base, vec2<u32>($xu, $yu)), // each ray
    );
    // One stratum per dispatch: sample params.sample of k², row-major, at the strata centres
    // (i + 0.5) / k (k = 1: the pixel centre). The host loops over the samples because
    // llvmpipe's loop budget is per invocation (see render in src/gpu/engine.rs).
    let k = max(params.spp_side, 1u);
    let o = (vec2<f32>(f32(params.sample % k), f32(params.sample / k)) + 0.5) / f32(k);
    p.$r = aim(p.$r, o); // each ray
    packet_visible_hits(&p);
    store_packet(&p, k * k);
}
