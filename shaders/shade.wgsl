// Direct Lambertian shading, the same steps as src/shading.rs:
// L = sum_j Phi_j / (4 pi d^2) * max(0, w_i . n) * k / pi, n flipped to face the ray origin;
// a directional light adds E * max(0, w_i . n) * k / pi.

// Whether some material of the scene emits (the host's PackedScene::emits); without, the
// emission is compiled out.
override EMISSION: bool = true;

const PI: f32 = 3.14159265358979;
const FRAC_1_PI: f32 = 0.318309886183791;

fn spot_factor(l: GpuLight, to_point: vec3<f32>) -> f32 {
    let cd = dot(to_point, l.direction);
    if l.kind == LIGHT_HARD_SPOT {
        return select(0.0, 1.0, cd >= l.cos_outer);
    }
    if l.kind == LIGHT_SMOOTH_SPOT {
        let scale = 1.0 / max(l.cos_inner - l.cos_outer, 0.001);
        let offset = -l.cos_outer * scale;
        let a = clamp(cd * scale + offset, 0.0, 1.0);
        return a * a;
    }
    return 1.0;
}

// False when an alpha-masked material is cut out at this point: the ray passes through.
fn alpha_passes(tri: GpuTriangle, b: vec3<f32>) -> bool {
    let m = load_material(tri.material);
    return m.alpha_mode != ALPHA_MASK || alpha_level0(tri, b) >= m.alpha_cutoff;
}

// The surface point and frame that shading uses (SurfacePoint in src/shading.rs).
struct SurfacePoint {
    position: vec3<f32>,
    // Unit normal facing the ray origin.
    normal: vec3<f32>,
    // Linear reflectance k.
    albedo: vec3<f32>,
    // Linear emitted radiance L_e.
    emission: vec3<f32>,
}

// The shading point of a hit along `dir`: its base colour sampled at the hit's level of detail
// (the alpha test read only level 0's alpha).
fn surface_point(hit: Hit, dir: vec3<f32>) -> SurfacePoint {
    let tri = load_triangle(hit.slot);
    let c = load_corners(tri.prim);
    let b = hit.bary;
    let p = b.x * tri.v0 + b.y * tri.v1 + b.z * tri.v2;
    var n = b.x * vertex_normal(c.x) + b.y * vertex_normal(c.y) + b.z * vertex_normal(c.z);
    let len = length(n);
    if len > 0.0 && len <= F32_MAX {
        n = n / len;
    } else {
        n = cross(tri.v1 - tri.v0, tri.v2 - tri.v0);
        let g = length(n);
        n = select(-dir, n / g, g > 0.0 && g <= F32_MAX);
    }
    if dot(n, dir) > 0.0 {
        n = -n;
    }
    let lod = surface_lod(tri, hit.t, dir);
    let k = base_color(tri, c, b, lod).xyz;
    var e = vec3<f32>(0.0);
    if EMISSION {
        e = emission(tri, c, b, lod);
    }
    return SurfacePoint(p, n, k, e);
}

// The radiance light `l` sends back along the ray from surface point `s`.
fn light_term(l: GpuLight, s: SurfacePoint) -> vec3<f32> {
    if l.kind == LIGHT_DIRECTIONAL {
        // Irradiance `power` from -direction, no falloff.
        let c = max(dot(-l.direction, s.normal), 0.0);
        return l.power * c * (s.albedo * FRAC_1_PI);
    }
    let lv = l.position - s.position;
    let d2 = dot(lv, lv);
    // A light at the shaded point (d = 0) or at infinity contributes nothing rather than NaN.
    if !(d2 > 0.0 && d2 <= F32_MAX) {
        return vec3<f32>(0.0);
    }
    let d = sqrt(d2);
    let wi = lv / d;
    let c = max(dot(wi, s.normal), 0.0);
    if c <= 0.0 {
        return vec3<f32>(0.0);
    }
    let scale = c * spot_factor(l, -wi) / (4.0 * PI * d2);
    return l.power * scale * (s.albedo * FRAC_1_PI);
}
