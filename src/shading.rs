//! Direct Lambertian shading from punctual lights, exactly the course equation:
//! L = Σ_j Φ_j / (4π d²) · max(0, ω_i·n) · k/π, with no shadows and no bounces, plus the
//! surface's own emission L_e (glTF emissive materials).
//!
//! n is the interpolated shading normal, flipped to face the ray origin when it faces away, so
//! both sides of a surface are lit alike (eyerays does not cull back faces). Spot lights multiply
//! by their cone factor.
//!
//! Each light's term comes from the one light model, [`crate::lights`]. The WGSL twin of this
//! file is `shaders/shade.wgsl`.

use glam::Vec3;

use crate::accel::Hit;
use crate::camera::Ray;
use crate::layout::GpuLight;
use crate::lights::LightModel;
use crate::packed::PackedScene;
use crate::texture::RayCone;

/// The surface point and frame that shading uses.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfacePoint {
    pub position: Vec3,
    /// Unit normal facing the ray origin.
    pub normal: Vec3,
    /// Linear reflectance k.
    pub albedo: Vec3,
    /// Linear emitted radiance L_e (the material's emission; 0 for most).
    pub emission: Vec3,
}

/// Interpolates position, normal and reflectance at a hit of a ray whose footprint is `cone`
/// (textures read at its level of detail; [`RayCone::POINT`]: level 0).
pub fn surface_point(geom: &PackedScene, hit: &Hit, ray: &Ray, cone: RayCone) -> SurfacePoint {
    let slot = hit.slot as usize;
    let tri = &geom.triangles[slot];
    let [b0, b1, b2] = hit.bary;
    let (v0, v1, v2) = (Vec3::from(tri.v0), Vec3::from(tri.v1), Vec3::from(tri.v2));
    // Interpolating the vertices is exact to the triangle far from the origin, where o + t·d is not.
    let position = b0 * v0 + b1 * v1 + b2 * v2;
    let [n0, n1, n2] = geom.shading_normals(tri).map(Vec3::from);
    let mut n = b0 * n0 + b1 * n1 + b2 * n2;
    let len = n.length();
    if len > 0.0 && len.is_finite() {
        n /= len;
    } else {
        n = (v1 - v0).cross(v2 - v0);
        let g = n.length();
        n = if g > 0.0 && g.is_finite() {
            n / g
        } else {
            -ray.dir
        };
    }
    if n.dot(ray.dir) > 0.0 {
        n = -n;
    }
    let lod = geom.surface_lod(tri, hit.t, ray.dir, cone);
    SurfacePoint {
        position,
        normal: n,
        albedo: geom.base_color(tri, hit.bary, lod).truncate(),
        emission: geom.emission(tri, hit.bary, lod),
    }
}

/// The radiance one light sends back along the ray from surface point `s`.
#[inline]
pub fn light_term(light: &GpuLight, s: &SurfacePoint) -> Vec3 {
    let t = LightModel::<f32>::new(light).term(
        s.position.to_array(),
        s.normal.to_array(),
        s.albedo.to_array(),
    );
    Vec3::from(t)
}

/// Total outgoing radiance at `s`: L = L_e + Σ lights, summed in that order by every engine.
#[inline]
pub fn shade(geom: &PackedScene, s: &SurfacePoint) -> Vec3 {
    geom.lights
        .iter()
        .fold(s.emission, |acc, l| acc + light_term(l, s))
}
