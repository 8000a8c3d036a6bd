// Host<->shader layouts and bindings. Every struct here has a #[repr(C)] twin of the same name
// in src/accel/layout.rs (checked member by member by tests/layout.rs). Binding numbers are
// written only here: the host reads them back from this file through naga's reflection.

struct BvhNode {
    left_min: vec3<f32>,
    left_child: u32,
    left_max: vec3<f32>,
    left_count: u32,
    right_min: vec3<f32>,
    right_child: u32,
    right_max: vec3<f32>,
    right_count: u32,
}

struct GpuTriangle {
    v0: vec3<f32>,
    prim: u32,
    v1: vec3<f32>,
    material: u32,
    v2: vec3<f32>,
    lod_bias: f32,
}

struct GpuImage {
    offset: u32,
    width: u32,
    height: u32,
    first_mip: u32,
}

struct GpuCorners {
    vertex: vec3<u32>,
    _pad: u32,
}

struct GpuMaterial {
    base_color: vec4<f32>,
    alpha_cutoff: f32,
    alpha_mode: u32,
    texture: u32,
    sampler_bits: u32,
    uv_row0: vec4<f32>,
    uv_row1: vec4<f32>,
    emissive: vec3<f32>,
    emissive_texture: u32,
    emissive_uv_row0: vec3<f32>,
    emissive_sampler_bits: u32,
    emissive_uv_row1: vec3<f32>,
    flags: u32,
}

struct GpuLight {
    position: vec3<f32>,
    kind: u32,
    power: vec3<f32>,
    cos_outer: f32,
    direction: vec3<f32>,
    cos_inner: f32,
}

// Per-dispatch constants (push constants): the camera frame exactly as the host computed it,
// and the tile of pixels this dispatch covers.
struct Params {
    eye: vec3<f32>,
    width: u32,
    forward: vec3<f32>,
    height: u32,
    right: vec3<f32>,
    tan_half: f32,
    true_up: vec3<f32>,
    aspect: f32,
    background: vec3<f32>,
    tri_count: u32,
    tile_x: u32,
    tile_y: u32,
    tile_w: u32,
    tile_h: u32,
    light_count: u32,
    spp_side: u32,
    // Dispatch row r draws workgroup row (r * row_step) mod rows of the tile (see raycast.wgsl).
    row_step: u32,
    // The stratum this dispatch traces, 0..k² (raycast.wgsl).
    sample: u32,
    // The output buffers hold the region from (out_x, out_y), out_w pixels a row.
    out_x: u32,
    out_y: u32,
    out_w: u32,
    // The orthographic half-height of the camera, 0 for perspective (src/camera.rs).
    ortho_half_height: f32,
}

// Width in texels of the row images: the smallest maxImageDimension2D Vulkan allows.
const ROW_IMAGE_WIDTH: u32 = 4096u;

// 16-byte rows of each record (the size of its Rust twin in src/layout.rs over 16; checked by
// tests/suite/layout.rs).
const NODE_ROWS: u32 = 4u;
const TRIANGLE_ROWS: u32 = 3u;
const CORNER_ROWS: u32 = 1u;
const MATERIAL_ROWS: u32 = 7u;
const LIGHT_ROWS: u32 = 3u;

fn row_texel(img: texture_storage_2d<rgba32uint, read>, record: u32, rows: u32, row: u32) -> vec4<u32> {
    let per_line = ROW_IMAGE_WIDTH / rows;
    let x = (record % per_line) * rows + row;
    return textureLoad(img, vec2<u32>(x, record / per_line));
}

fn load_node(i: u32) -> BvhNode {
    let r0 = row_texel(node_rows, i, NODE_ROWS, 0u);
    let r1 = row_texel(node_rows, i, NODE_ROWS, 1u);
    let r2 = row_texel(node_rows, i, NODE_ROWS, 2u);
    let r3 = row_texel(node_rows, i, NODE_ROWS, 3u);
    return BvhNode(
        bitcast<vec3<f32>>(r0.xyz), r0.w,
        bitcast<vec3<f32>>(r1.xyz), r1.w,
        bitcast<vec3<f32>>(r2.xyz), r2.w,
        bitcast<vec3<f32>>(r3.xyz), r3.w,
    );
}

fn load_triangle(i: u32) -> GpuTriangle {
    let r0 = row_texel(triangle_rows, i, TRIANGLE_ROWS, 0u);
    let r1 = row_texel(triangle_rows, i, TRIANGLE_ROWS, 1u);
    let r2 = row_texel(triangle_rows, i, TRIANGLE_ROWS, 2u);
    return GpuTriangle(
        bitcast<vec3<f32>>(r0.xyz), r0.w,
        bitcast<vec3<f32>>(r1.xyz), r1.w,
        bitcast<vec3<f32>>(r2.xyz), bitcast<f32>(r2.w),
    );
}

// Word i of an array packed four 32-bit words to a texel.
fn packed_word(img: texture_storage_2d<rgba32uint, read>, i: u32) -> u32 {
    let t = row_texel(img, i / 4u, 1u, 0u);
    let k = i % 4u;
    return select(select(t.w, t.z, k == 2u), select(t.y, t.x, k == 0u), k < 2u);
}

// The shading vertices of scene triangle `prim`'s corners (GpuCorners).
fn load_corners(prim: u32) -> vec3<u32> {
    return row_texel(corner_rows, prim, CORNER_ROWS, 0u).xyz;
}

// The "no normal" bits (src/octahedral.rs): they decode to zero.
const NO_NORMAL: u32 = 0x80008000u;

// The unit normal of shading vertex v: octahedral::decode in src/octahedral.rs, step for step.
fn vertex_normal(v: u32) -> vec3<f32> {
    let bits = packed_word(normal_rows, v);
    let x = max(f32(bitcast<i32>(bits << 16u) >> 16u) / 32767.0, -1.0);
    let y = max(f32(bitcast<i32>(bits) >> 16u) / 32767.0, -1.0);
    let z = 1.0 - abs(x) - abs(y);
    var p = vec2<f32>(x, y);
    if z < 0.0 {
        p = (1.0 - abs(p.yx)) * select(vec2<f32>(-1.0), vec2<f32>(1.0), p >= vec2<f32>(0.0));
    }
    let len = sqrt(p.x * p.x + p.y * p.y + z * z);
    return select(vec3<f32>(p, z) / len, vec3<f32>(0.0), bits == NO_NORMAL);
}

fn load_material(i: u32) -> GpuMaterial {
    let r0 = row_texel(material_rows, i, MATERIAL_ROWS, 0u);
    let r1 = row_texel(material_rows, i, MATERIAL_ROWS, 1u);
    let r2 = row_texel(material_rows, i, MATERIAL_ROWS, 2u);
    let r3 = row_texel(material_rows, i, MATERIAL_ROWS, 3u);
    let r4 = row_texel(material_rows, i, MATERIAL_ROWS, 4u);
    let r5 = row_texel(material_rows, i, MATERIAL_ROWS, 5u);
    let r6 = row_texel(material_rows, i, MATERIAL_ROWS, 6u);
    return GpuMaterial(
        bitcast<vec4<f32>>(r0),
        bitcast<f32>(r1.x), r1.y, r1.z, r1.w,
        bitcast<vec4<f32>>(r2),
        bitcast<vec4<f32>>(r3),
        bitcast<vec3<f32>>(r4.xyz), r4.w,
        bitcast<vec3<f32>>(r5.xyz), r5.w,
        bitcast<vec3<f32>>(r6.xyz), r6.w,
    );
}

// False when culling hides triangle `tri` from a ray along `dir` (its back faces the ray).
fn faces(tri: GpuTriangle, dir: vec3<f32>) -> bool {
    let m = load_material(tri.material);
    return (m.flags & MATERIAL_CULL_BACK) == 0u || dot(cross(tri.v1 - tri.v0, tri.v2 - tri.v0), dir) < 0.0;
}

fn load_light(i: u32) -> GpuLight {
    let r0 = row_texel(light_rows, i, LIGHT_ROWS, 0u);
    let r1 = row_texel(light_rows, i, LIGHT_ROWS, 1u);
    let r2 = row_texel(light_rows, i, LIGHT_ROWS, 2u);
    return GpuLight(
        bitcast<vec3<f32>>(r0.xyz), r0.w,
        bitcast<vec3<f32>>(r1.xyz), bitcast<f32>(r1.w),
        bitcast<vec3<f32>>(r2.xyz), bitcast<f32>(r2.w),
    );
}

const INVALID_INDEX: u32 = 0xffffffffu;
// The hit id an invocation reports when one of its loops ended early (below); the host turns it
// into an error. Scene triangle indices stay below it (the host validates the count).
const CUT_SHORT: u32 = 0xfffffffeu;
const LIGHT_HARD_SPOT: u32 = 1u;
const LIGHT_SMOOTH_SPOT: u32 = 2u;
const LIGHT_DIRECTIONAL: u32 = 3u;
const MATERIAL_CULL_BACK: u32 = 1u;
const MAX_DEPTH: u32 = 64u;
const ALPHA_MASK: u32 = 1u;

const F32_MAX: f32 = 3.40282347e38;

// Whether some image has a mip chain (trilinear filtering, PackedScene::has_mips); without,
// texture.wgsl reads level 0 only.
override MIPMAPS: bool = true;
// The level of detail of a ray without a footprint: textures read at level 0 (src/texture.rs).
const NO_LOD: f32 = -1.0e30;

// Every read-only scene array, one 16-byte row per texel (src/gpu/rows.rs says why they are
// images): a record of k rows is texels x..x+k-1 of one image row.
@group(0) @binding(0) var node_rows: texture_storage_2d<rgba32uint, read>;
@group(0) @binding(1) var triangle_rows: texture_storage_2d<rgba32uint, read>;
@group(0) @binding(2) var corner_rows: texture_storage_2d<rgba32uint, read>;
@group(0) @binding(13) var normal_rows: texture_storage_2d<rgba32uint, read>;
@group(0) @binding(3) var material_rows: texture_storage_2d<rgba32uint, read>;
@group(0) @binding(4) var light_rows: texture_storage_2d<rgba32uint, read>;
@group(0) @binding(5) var<storage, read_write> radiance: array<vec4<f32>>;
@group(0) @binding(6) var<storage, read_write> hit_ids: array<u32>;
// The texture bindings (7-10) are declared in texture.wgsl, which only the textured variant
// of the kernel includes.

var<push_constant> params: Params;

// Set when a loop of this invocation ended without reaching its own exit. llvmpipe stops every
// loop of an invocation once their iterations together reach 65 535 (gallivm's loop limiter),
// silently; each loop of the kernel checks that it ended by its exit, so such a result is
// reported (CUT_SHORT) instead of being a wrong image.
var<private> cut_short: bool = false;
