// Texture sampling, step for step as src/texture.rs: levels 0 in sRGB through the host's
// 256-entry table, mip levels as squared 10-bit codes; wrap modes, nearest, bilinear and
// trilinear filtering with ray-cone level of detail, the texture transform, and the alpha-mask
// test. Only the textured variant of the kernel includes this file (an untextured scene gets
// texture_none.wgsl and uploads no texel, UV or table buffer).

// Row images like those of common.wgsl; texels and the sRGB table four 32-bit words per texel.
@group(0) @binding(7) var uv_rows: texture_storage_2d<rgba32uint, read>;
@group(0) @binding(8) var image_rows: texture_storage_2d<rgba32uint, read>;
@group(0) @binding(9) var texel_rows: texture_storage_2d<rgba32uint, read>;
@group(0) @binding(10) var srgb_rows: texture_storage_2d<rgba32uint, read>;

// Word i of an array packed four to a texel.
// The texture coordinate of shading vertex v (two to a texel).
fn vertex_uv(v: u32) -> vec2<f32> {
    let t = row_texel(uv_rows, v / 2u, 1u, 0u);
    return bitcast<vec2<f32>>(select(t.xy, t.zw, (v & 1u) != 0u));
}

fn load_image(i: u32) -> GpuImage {
    let r = row_texel(image_rows, i, 1u, 0u);
    return GpuImage(r.x, r.y, r.z, r.w);
}

fn srgb(i: u32) -> f32 {
    return bitcast<f32>(packed_word(srgb_rows, i));
}

const WRAP_CLAMP: u32 = 1u;
const WRAP_MIRROR: u32 = 2u;

fn rem_euclid(a: i32, n: i32) -> i32 {
    let r = a % n;
    return select(r, r + n, r < 0);
}

fn wrap_texel(i: i32, n: i32, mode: u32) -> i32 {
    if mode == WRAP_CLAMP {
        return clamp(i, 0, n - 1);
    }
    if mode == WRAP_MIRROR {
        let m = rem_euclid(i, 2 * n);
        return select(m, 2 * n - 1 - m, m >= n);
    }
    return rem_euclid(i, n);
}

fn to_index(x: f32) -> i32 {
    // NaN compares false: it maps to 0 like the CPU's.
    let c = select(0.0, clamp(x, -16777216.0, 16777216.0), x == x);
    return i32(c);
}

// MIP_LEVEL, MIP_CODE_MAX and MIP_CODE_SCALE of src/texture.rs: a mip level's table entry
// and its texels' 10-bit square roots of linear RGB.
const MIP_LEVEL: u32 = 0u;
const MIP_CODE_MAX: u32 = 1023u;
const MIP_CODE_SCALE: f32 = 0.0009775171;

fn fetch_texel(img: GpuImage, x: i32, y: i32) -> vec4<f32> {
    let t = packed_word(texel_rows, img.offset + u32(y) * img.width + u32(x));
    if img.first_mip == MIP_LEVEL {
        // mip_channel: (code · MIP_CODE_SCALE)², alpha 1 (a mip level keeps none).
        let c = vec3<f32>(vec3<u32>(t, t >> 10u, t >> 20u) & vec3<u32>(MIP_CODE_MAX)) * MIP_CODE_SCALE;
        return vec4<f32>(c * c, 1.0);
    }
    return vec4<f32>(
        srgb(t & 0xffu),
        srgb((t >> 8u) & 0xffu),
        srgb((t >> 16u) & 0xffu),
        f32((t >> 24u) & 0xffu) / 255.0,
    );
}

fn fetch_alpha(img: GpuImage, x: i32, y: i32) -> f32 {
    let t = packed_word(texel_rows, img.offset + u32(y) * img.width + u32(x));
    return f32((t >> 24u) & 0xffu) / 255.0;
}

// LOG2_POLY of src/texture.rs: log2(1 + y) ~ y (c1 + y (c2 + y (c3 + y (c4 + y c5)))) on [0, 1).
const LOG2_C1: f32 = 1.4417403;
const LOG2_C2: f32 = -0.7077702;
const LOG2_C3: f32 = 0.41234425;
const LOG2_C4: f32 = -0.19031905;
const LOG2_C5: f32 = 0.0440047;

// log2(x) as log2_approx in src/texture.rs: exponent plus a polynomial in the mantissa, in
// plain multiplies and adds (the builtin log2 need not round like the CPU's).
fn log2_approx(x: f32) -> f32 {
    if !(x >= 1.17549435e-38) {
        return -128.0;
    }
    let bits = bitcast<u32>(min(x, F32_MAX));
    let e = f32(i32(bits >> 23u) - 127);
    let y = bitcast<f32>((bits & 0x007fffffu) | 0x3f800000u) - 1.0;
    return e + y * (LOG2_C1 + y * (LOG2_C2 + y * (LOG2_C3 + y * (LOG2_C4 + y * LOG2_C5))));
}

// The level-of-detail terms of a hit at distance t along dir on tri that its textures share
// (surface_lod in src/texture.rs), for the camera's ray cone (CameraFrame::cone in
// src/camera.rs, from this dispatch's parameters).
fn surface_lod(tri: GpuTriangle, t: f32, dir: vec3<f32>) -> f32 {
    let h = f32(params.height);
    let k = f32(max(params.spp_side, 1u));
    var width = 0.0;
    var spread = 2.0 * params.tan_half / h / k;
    if params.ortho_half_height > 0.0 {
        width = 2.0 * params.ortho_half_height / h / k;
        spread = 0.0;
    }
    let w = width + spread * t;
    if !(w > 0.0) {
        return NO_LOD;
    }
    let n = cross(tri.v1 - tri.v0, tri.v2 - tri.v0);
    let nd = dot(n, dir);
    let c = nd * nd / (dot(n, n) * dot(dir, dir));
    let cos2 = select(1.0e-8, c, c >= 1.0e-8);
    return tri.lod_bias + log2_approx(w) - 0.5 * log2_approx(cos2);
}

// Level k of the image whose level 0 is img (its mip levels follow img.first_mip).
fn mip_level(img: GpuImage, k: u32) -> GpuImage {
    if k == 0u {
        return img;
    }
    return load_image(img.first_mip + k - 1u);
}

// Level 0 with the sampler's filter where the footprint is under a texel or there is no mip
// chain, else bilinear on levels floor(lambda) and the next, blended (sample in src/texture.rs).
// Level 0 alone is the blend of level 0 with itself by weight 0 (a * 1 + a * 0 = a for the
// finite texels): one code path of two samples instead of three that llvmpipe would all inline.
fn sample_texture(image: u32, smp: u32, uv: vec2<f32>, lod: f32) -> vec4<f32> {
    let img = load_image(image);
    if !MIPMAPS {
        return sample_level(img, smp, uv);
    }
    let lambda = lod + 0.5 * log2_approx(f32(img.width) * f32(img.height));
    var la = img;
    var lb = img;
    var f = 0.0;
    var s = smp;
    if img.first_mip != INVALID_INDEX && lambda > 0.0 {
        let top = firstLeadingBit(max(img.width, img.height));
        let l = min(lambda, f32(top));
        let l0 = floor(l);
        f = l - l0;
        let k = u32(l0);
        la = mip_level(img, k);
        lb = mip_level(img, min(k + 1u, top));
        s = smp | 16u;
    }
    let a = sample_level(la, s, uv);
    let b = sample_level(lb, s, uv);
    return a * (1.0 - f) + b * f;
}

// The alpha of the base colour at level 0 alone, as the alpha test reads it (base_alpha in
// src/texture.rs): no colour decoded, a quarter of the texture reads of the whole sample.
fn alpha_level0(tri: GpuTriangle, b: vec3<f32>) -> f32 {
    let m = load_material(tri.material);
    if m.texture == INVALID_INDEX {
        return m.base_color.w;
    }
    let uv = uv_at(load_corners(tri.prim), b, m.uv_row0.xyz, m.uv_row1.xyz);
    let f = footprint(load_image(m.texture), m.sampler_bits, uv);
    let top = fetch_alpha(f.img, f.xa, f.ya) * (1.0 - f.tx) + fetch_alpha(f.img, f.xb, f.ya) * f.tx;
    let bottom = fetch_alpha(f.img, f.xa, f.yb) * (1.0 - f.tx) + fetch_alpha(f.img, f.xb, f.yb) * f.tx;
    return m.base_color.w * (top * (1.0 - f.ty) + bottom * f.ty);
}

// The transform's level-of-detail term added to the surface's.
fn transformed_lod(lod: f32, r0: vec3<f32>, r1: vec3<f32>) -> f32 {
    return lod + 0.5 * log2_approx(abs(r0.x * r1.y - r0.y * r1.x));
}

// The four texels one sample of level `img` reads and its bilinear weights (Footprint in
// src/texture.rs).
struct Footprint {
    img: GpuImage,
    xa: i32,
    xb: i32,
    ya: i32,
    yb: i32,
    tx: f32,
    ty: f32,
}

fn footprint(img: GpuImage, smp: u32, uv: vec2<f32>) -> Footprint {
    let w = i32(img.width);
    let h = i32(img.height);
    let ws = smp & 3u;
    let wt = (smp >> 2u) & 3u;
    let x = uv.x * f32(img.width);
    let y = uv.y * f32(img.height);
    // Nearest is the bilinear blend with weights (1, 0) on texel floor(x): the same bits as
    // fetching that texel alone (t * 1 + u * 0 = t for the finite, non-negative texels), in one
    // code path instead of two that llvmpipe would both run.
    let bilinear = (smp & 16u) != 0u;
    let fx = select(x, x - 0.5, bilinear);
    let fy = select(y, y - 0.5, bilinear);
    let x0f = floor(fx);
    let y0f = floor(fy);
    let tx = select(0.0, fx - x0f, bilinear);
    let ty = select(0.0, fy - y0f, bilinear);
    let x0 = to_index(x0f);
    let y0 = to_index(y0f);
    let xa = wrap_texel(x0, w, ws);
    let xb = wrap_texel(x0 + 1, w, ws);
    let ya = wrap_texel(y0, h, wt);
    let yb = wrap_texel(y0 + 1, h, wt);
    return Footprint(img, xa, xb, ya, yb, tx, ty);
}

fn sample_level(img: GpuImage, smp: u32, uv: vec2<f32>) -> vec4<f32> {
    let f = footprint(img, smp, uv);
    let top = fetch_texel(img, f.xa, f.ya) * (1.0 - f.tx) + fetch_texel(img, f.xb, f.ya) * f.tx;
    let bottom = fetch_texel(img, f.xa, f.yb) * (1.0 - f.tx) + fetch_texel(img, f.xb, f.yb) * f.tx;
    return top * (1.0 - f.ty) + bottom * f.ty;
}

// The texture coordinate at barycentrics `b` of the triangle whose corners are the shading
// vertices `c`, through the 2x3 transform of rows r0, r1.
fn uv_at(c: vec3<u32>, b: vec3<f32>, r0: vec3<f32>, r1: vec3<f32>) -> vec2<f32> {
    let p = b.x * vertex_uv(c.x) + b.y * vertex_uv(c.y) + b.z * vertex_uv(c.z);
    return vec2<f32>(r0.x * p.x + r0.y * p.y + r0.z, r1.x * p.x + r1.y * p.y + r1.z);
}

// Linear RGBA base colour of `tri` (corners `c`) for a footprint of level of detail `lod`
// (NO_LOD: level 0).
fn base_color(tri: GpuTriangle, c: vec3<u32>, b: vec3<f32>, lod: f32) -> vec4<f32> {
    let m = load_material(tri.material);
    if m.texture == INVALID_INDEX {
        return m.base_color;
    }
    let uv = uv_at(c, b, m.uv_row0.xyz, m.uv_row1.xyz);
    let l = transformed_lod(lod, m.uv_row0.xyz, m.uv_row1.xyz);
    return m.base_color * sample_texture(m.texture, m.sampler_bits, uv, l);
}

// Linear emitted radiance (factor x emissive texture RGB), as `emission` in src/texture.rs.
fn emission(tri: GpuTriangle, c: vec3<u32>, b: vec3<f32>, lod: f32) -> vec3<f32> {
    let m = load_material(tri.material);
    if m.emissive_texture == INVALID_INDEX {
        return m.emissive;
    }
    let uv = uv_at(c, b, m.emissive_uv_row0, m.emissive_uv_row1);
    let l = transformed_lod(lod, m.emissive_uv_row0, m.emissive_uv_row1);
    return m.emissive * sample_texture(m.emissive_texture, m.emissive_sampler_bits, uv, l).xyz;
}
