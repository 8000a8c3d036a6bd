//! Acceleration: the leaf-ordered scene arrays both engines read, and the closest-hit queries
//! (exhaustive loop and BVH walk) over them.
//!
//! Ties between equal distances go to the smaller scene triangle index, so every traversal
//! order — array, BVH, CPU, GPU — picks the same triangle.

pub mod bvh;
pub mod layout;
pub mod triangle;

use glam::{Vec3, Vec3A};

use crate::camera::Ray;
use crate::scene::{AlphaMode, LightKind, Scene};
use bvh::{BvhPreset, FlatBvh, MAX_DEPTH};
use layout::{
    BvhNode, GpuImage, GpuLight, GpuMaterial, GpuShading, GpuTriangle, GpuUv, ALPHA_MASK,
    INVALID_INDEX,
};
use triangle::{intersect, ShearedRay};

/// The scene as both engines consume it: triangles and shading data in BVH leaf order, the
/// flattened BVH, materials and lights.
#[derive(Clone, Debug)]
pub struct SceneGeometry {
    pub triangles: Vec<GpuTriangle>,
    pub shading: Vec<GpuShading>,
    pub nodes: Vec<BvhNode>,
    pub materials: Vec<GpuMaterial>,
    pub lights: Vec<GpuLight>,
    /// Texture coordinates of textured triangles only (indexed by `GpuTriangle::uv_index`).
    pub uvs: Vec<GpuUv>,
    /// Base-colour images and their packed sRGB RGBA8 texels; empty for untextured scenes.
    pub images: Vec<GpuImage>,
    pub texels: Vec<u32>,
    /// sRGB → linear table; empty for untextured scenes.
    pub srgb_lut: Vec<f32>,
    pub background: Vec3,
    pub bvh_depth: usize,
    pub build_seconds: f64,
    /// Triangles in the scene (the leaf-ordered array can hold more when a preset splits).
    pub scene_triangles: usize,
}

/// A closest hit: distance, scene triangle index, slot in the leaf-ordered arrays, barycentrics.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    pub t: f32,
    pub prim: u32,
    pub slot: u32,
    pub bary: [f32; 3],
}

/// Ize's conservative slab factor 1 + 2γ(3), γ(n) = nε/(1 − nε), ε = 2⁻²⁴
/// (Ize, "Robust BVH Ray Traversal", JCGT 2(2), 2013).
pub const SLAB_FAR_SCALE: f32 =
    1.0 + 2.0 * (3.0 * f32::EPSILON * 0.5) / (1.0 - 3.0 * f32::EPSILON * 0.5);

/// 1/d per component, with ±f32::MAX where that is infinite (d = ±0, or |d| below 1/f32::MAX),
/// so (b − o)·inv is never 0·∞ = NaN: slab tests never meet a NaN. The GPU's slab test relies
/// on that (its min and max are plain compares, shaders/intersect.wgsl).
#[inline]
pub fn safe_inverse(d: Vec3) -> Vec3 {
    let inv = |c: f32| {
        let r = 1.0 / c;
        if r.is_infinite() {
            f32::MAX.copysign(r)
        } else {
            r
        }
    };
    Vec3::new(inv(d.x), inv(d.y), inv(d.z))
}

impl SceneGeometry {
    /// Builds the BVH and the leaf-ordered arrays for `scene`.
    pub fn new(scene: &Scene, preset: BvhPreset) -> SceneGeometry {
        let verts: Vec<[Vec3; 3]> = scene.triangles.iter().map(|t| t.positions).collect();
        let bvh: FlatBvh = bvh::build(&verts, preset);
        debug_assert_eq!(bvh.validate(&verts), Ok(()));
        let mut uvs = Vec::new();
        let triangles = bvh
            .leaf_order
            .iter()
            .map(|&p| {
                let t = &scene.triangles[p as usize];
                let textured = scene.materials[t.material as usize]
                    .base_color_texture
                    .is_some();
                let uv_index = match t.uvs {
                    Some(uv) if textured => {
                        uvs.push(GpuUv {
                            uv0: uv[0].into(),
                            uv1: uv[1].into(),
                            uv2: uv[2].into(),
                            _pad: [0.0; 2],
                        });
                        (uvs.len() - 1) as u32
                    }
                    _ => INVALID_INDEX,
                };
                GpuTriangle {
                    v0: t.positions[0].into(),
                    prim: p,
                    v1: t.positions[1].into(),
                    material: t.material,
                    v2: t.positions[2].into(),
                    uv_index,
                }
            })
            .collect();
        let mut images = Vec::new();
        let mut texels = Vec::new();
        for img in &scene.images {
            images.push(GpuImage {
                offset: texels.len() as u32,
                width: img.width,
                height: img.height,
                _pad: 0,
            });
            texels.extend_from_slice(&img.texels);
        }
        let srgb_lut = if images.is_empty() {
            vec![]
        } else {
            crate::texture::srgb_lut()
        };
        let shading = bvh
            .leaf_order
            .iter()
            .map(|&p| {
                let n = scene.triangles[p as usize].normals;
                GpuShading {
                    n0: n[0].into(),
                    _pad0: 0,
                    n1: n[1].into(),
                    _pad1: 0,
                    n2: n[2].into(),
                    _pad2: 0,
                }
            })
            .collect();
        SceneGeometry {
            triangles,
            shading,
            nodes: bvh.nodes,
            materials: scene.materials.iter().map(gpu_material).collect(),
            lights: scene.lights.iter().map(gpu_light).collect(),
            uvs,
            images,
            texels,
            srgb_lut,
            background: scene.background,
            bvh_depth: bvh.depth,
            build_seconds: bvh.build_seconds,
            scene_triangles: scene.triangles.len(),
        }
    }

    /// Closest hit by testing every triangle.
    pub fn closest_hit_array(&self, ray: &Ray) -> Option<Hit> {
        let sr = ShearedRay::new(ray);
        let mut best: Option<Hit> = None;
        let mut t_max = f32::MAX;
        for (slot, tri) in self.triangles.iter().enumerate() {
            self.test_triangle(&sr, tri, slot, &mut t_max, &mut best);
        }
        best
    }

    /// Closest hit by walking the BVH (nearer child first).
    pub fn closest_hit_bvh(&self, ray: &Ray) -> Option<Hit> {
        let sr = ShearedRay::new(ray);
        let o = Vec3A::from(ray.origin);
        let inv = Vec3A::from(safe_inverse(ray.dir));
        let mut best: Option<Hit> = None;
        let mut t_max = f32::MAX;
        let mut stack = [0u32; MAX_DEPTH];
        let mut sp = 0usize;
        let mut node = 0u32;
        loop {
            let n = &self.nodes[node as usize];
            let tl = slab(o, inv, n.left_min, n.left_max, t_max);
            let tr = slab(o, inv, n.right_min, n.right_max, t_max);
            let mut next = [INVALID_INDEX; 2];
            let mut next_t = [0.0f32; 2];
            let mut count = 0;
            for (tn, child, cnt) in [
                (tl, n.left_child, n.left_count),
                (tr, n.right_child, n.right_count),
            ] {
                if tn > t_max || child == INVALID_INDEX {
                    continue;
                }
                if cnt > 0 {
                    for slot in child..child + cnt {
                        self.test_triangle(
                            &sr,
                            &self.triangles[slot as usize],
                            slot as usize,
                            &mut t_max,
                            &mut best,
                        );
                    }
                } else {
                    next[count] = child;
                    next_t[count] = tn;
                    count += 1;
                }
            }
            match count {
                2 => {
                    let (near, far) = if next_t[1] < next_t[0] {
                        (next[1], next[0])
                    } else {
                        (next[0], next[1])
                    };
                    stack[sp] = far;
                    sp += 1;
                    node = near;
                }
                1 => node = next[0],
                _ => {
                    if sp == 0 {
                        break;
                    }
                    sp -= 1;
                    node = stack[sp];
                }
            }
        }
        best
    }

    /// Closest hit with the given acceleration.
    #[inline]
    pub fn closest_hit(&self, ray: &Ray, accel: crate::settings::Accel) -> Option<Hit> {
        match accel {
            crate::settings::Accel::Array => self.closest_hit_array(ray),
            crate::settings::Accel::Bvh => self.closest_hit_bvh(ray),
        }
    }

    /// The closest-hit step shared by every CPU traversal: the watertight test, the tie-break
    /// (smaller t, then smaller scene index) and the alpha mask (a cut-out point is no hit).
    #[inline(always)]
    pub fn test_triangle(
        &self,
        sr: &ShearedRay,
        tri: &GpuTriangle,
        slot: usize,
        t_max: &mut f32,
        best: &mut Option<Hit>,
    ) {
        let Some(h) = intersect(
            sr,
            Vec3::from(tri.v0),
            Vec3::from(tri.v1),
            Vec3::from(tri.v2),
            *t_max,
        ) else {
            return;
        };
        let better = match best {
            None => true,
            Some(b) => h.t < b.t || (h.t == b.t && tri.prim < b.prim),
        };
        if better && crate::texture::alpha_passes(self, tri, h.bary) {
            *t_max = h.t;
            *best = Some(Hit {
                t: h.t,
                prim: tri.prim,
                slot: slot as u32,
                bary: h.bary,
            });
        }
    }

    /// Whether any material samples a texture (the textured pipeline is needed).
    pub fn textured(&self) -> bool {
        !self.images.is_empty()
    }

    /// Whether some surface may be cut out by its alpha mask: an alpha-masked material whose
    /// factor fails its cutoff (the test of [`crate::texture::alpha_passes`]), or that samples a
    /// texture (whose texels' alpha may). Without, no ray passes through any surface.
    pub fn may_cut_out(&self) -> bool {
        self.materials.iter().any(|m| {
            m.alpha_mode == ALPHA_MASK
                // Not `<`: a NaN cutoff fails the test too.
                && (m.base_color[3].partial_cmp(&m.alpha_cutoff).is_none_or(|o| o.is_lt())
                    || m.texture != INVALID_INDEX)
        })
    }

    /// Bytes of each uploaded array, for reports.
    pub fn bytes(&self) -> GeometryBytes {
        use std::mem::size_of_val;
        GeometryBytes {
            triangles: size_of_val(self.triangles.as_slice()) as u64,
            shading: size_of_val(self.shading.as_slice()) as u64,
            bvh: size_of_val(self.nodes.as_slice()) as u64,
            materials: size_of_val(self.materials.as_slice()) as u64,
            lights: size_of_val(self.lights.as_slice()) as u64,
            uvs: size_of_val(self.uvs.as_slice()) as u64,
            texels: (size_of_val(self.texels.as_slice())
                + size_of_val(self.images.as_slice())
                + size_of_val(self.srgb_lut.as_slice())) as u64,
        }
    }
}

/// Bytes per category of the prepared scene.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct GeometryBytes {
    pub triangles: u64,
    pub shading: u64,
    pub bvh: u64,
    pub materials: u64,
    pub lights: u64,
    pub uvs: u64,
    /// Texels, image table and sRGB table.
    pub texels: u64,
}

impl GeometryBytes {
    pub fn total(&self) -> u64 {
        self.triangles
            + self.shading
            + self.bvh
            + self.materials
            + self.lights
            + self.uvs
            + self.texels
    }
}

/// Entry distance of the ray into box [min, max], or +∞ when it misses or the box starts
/// beyond `t_max`. The far distance is enlarged by [`SLAB_FAR_SCALE`] so rounding never
/// culls a box the ray touches.
#[inline(always)]
fn slab(o: Vec3A, inv: Vec3A, min: [f32; 3], max: [f32; 3], t_max: f32) -> f32 {
    let t0 = (Vec3A::from(min) - o) * inv;
    let t1 = (Vec3A::from(max) - o) * inv;
    let near = t0.min(t1).max_element().max(0.0);
    let far = t0.max(t1).min_element() * SLAB_FAR_SCALE;
    if near <= far && near <= t_max {
        near
    } else {
        f32::INFINITY
    }
}

fn gpu_material(m: &crate::scene::Material) -> GpuMaterial {
    let (texture, sampler, t) = match &m.base_color_texture {
        Some(t) => (
            t.image,
            t.sampler.wrap_s as u32
                | (t.sampler.wrap_t as u32) << 2
                | (t.sampler.filter as u32) << 4,
            t.transform,
        ),
        None => (INVALID_INDEX, 0, crate::scene::IDENTITY_UV_TRANSFORM),
    };
    GpuMaterial {
        base_color: m.base_color,
        alpha_cutoff: m.alpha_cutoff,
        alpha_mode: match m.alpha_mode {
            AlphaMode::Opaque => layout::ALPHA_OPAQUE,
            AlphaMode::Mask => layout::ALPHA_MASK,
            AlphaMode::Blend => layout::ALPHA_BLEND,
        },
        texture,
        sampler_bits: sampler,
        uv_row0: [t[0][0], t[0][1], t[0][2], 0.0],
        uv_row1: [t[1][0], t[1][1], t[1][2], 0.0],
    }
}

fn gpu_light(l: &crate::scene::Light) -> GpuLight {
    let (kind, direction, cos_outer, cos_inner) = match l.kind {
        LightKind::Point => (layout::LIGHT_POINT, Vec3::Z, -1.0, -1.0),
        LightKind::HardSpot {
            direction,
            half_angle,
        } => {
            let c = half_angle.cos();
            (layout::LIGHT_HARD_SPOT, direction, c, c)
        }
        LightKind::SmoothSpot {
            direction,
            inner,
            outer,
        } => (
            layout::LIGHT_SMOOTH_SPOT,
            direction,
            outer.cos(),
            inner.cos(),
        ),
    };
    GpuLight {
        position: l.position.into(),
        kind,
        power: l.power.into(),
        cos_outer,
        direction: direction.into(),
        cos_inner,
    }
}

impl SceneGeometry {
    /// Checks every index the kernels follow: node children, leaf ranges, material ids, and
    /// that the per-triangle arrays agree in length.
    pub fn validate(&self) -> Result<(), String> {
        if self.shading.len() != self.triangles.len() {
            return Err("shading and triangle arrays differ in length".into());
        }
        if self.nodes.is_empty() {
            return Err("BVH has no root".into());
        }
        if self.bvh_depth > MAX_DEPTH {
            return Err(format!("BVH depth {} exceeds {MAX_DEPTH}", self.bvh_depth));
        }
        for (i, n) in self.nodes.iter().enumerate() {
            for (child, count) in [(n.left_child, n.left_count), (n.right_child, n.right_count)] {
                if child == INVALID_INDEX {
                    continue;
                }
                let ok = if count == 0 {
                    (child as usize) < self.nodes.len()
                } else {
                    child as u64 + count as u64 <= self.triangles.len() as u64
                };
                if !ok {
                    return Err(format!("BVH node {i} points outside its arrays"));
                }
            }
        }
        if let Some(t) = self
            .triangles
            .iter()
            .find(|t| t.material as usize >= self.materials.len())
        {
            return Err(format!(
                "triangle {} uses material {} of {}",
                t.prim,
                t.material,
                self.materials.len()
            ));
        }
        Ok(())
    }
}
