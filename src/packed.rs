//! The packed scene: what both engines read. Triangles and shading data in BVH leaf order, the
//! flattened BVH, materials, lights, texture coordinates and texels, in the `#[repr(C)]` layouts
//! of [`crate::layout`] that the GPU engine uploads as they are.

use glam::{Vec3, Vec4};

use crate::accel::bvh::{self, BvhBuild, FlatBvh, MAX_DEPTH};
use crate::accel::{Geometry, Hit};
use crate::camera::Ray;
use crate::layout::{
    self, BvhNode, GpuLight, GpuMaterial, GpuShading, GpuTriangle, GpuUv, ALPHA_MASK, INVALID_INDEX,
};
use crate::scene::{AlphaMode, Scene};
use crate::settings::Accel;
use crate::texture::{self, RayCone, TextureFilter, Textures};

/// The scene as both engines consume it: triangles and shading data in BVH leaf order, the
/// flattened BVH, materials and lights.
#[derive(Clone, Debug)]
pub struct PackedScene {
    pub triangles: Vec<GpuTriangle>,
    pub shading: Vec<GpuShading>,
    pub nodes: Vec<BvhNode>,
    pub materials: Vec<GpuMaterial>,
    pub lights: Vec<GpuLight>,
    /// Texture coordinates of textured triangles only (indexed by `GpuTriangle::uv_index`).
    pub uvs: Vec<GpuUv>,
    /// Base-colour images; empty for untextured scenes.
    pub textures: Textures,
    pub background: Vec3,
    pub bvh_depth: usize,
    pub build_seconds: f64,
    /// Triangles in the scene (the leaf-ordered array can hold more when a preset splits).
    pub scene_triangles: usize,
}

impl PackedScene {
    /// Builds the BVH and the leaf-ordered arrays for `scene`, textures filtered trilinearly.
    pub fn new(scene: &Scene, how: impl Into<BvhBuild>) -> PackedScene {
        Self::new_filtered(scene, how, TextureFilter::default())
    }

    /// As [`PackedScene::new`] with textures filtered by `filter` (mip chains only for
    /// [`TextureFilter::Trilinear`]).
    pub fn new_filtered(
        scene: &Scene,
        how: impl Into<BvhBuild>,
        filter: TextureFilter,
    ) -> PackedScene {
        Self::pack(scene, how.into(), filter, || {
            Textures::new(&scene.images, filter)
        })
    }

    /// The packed geometry of `scene` with the texels `textures` packs, the two built at once
    /// (the texels and their mip chains while the BVH is built).
    fn pack(
        scene: &Scene,
        how: BvhBuild,
        filter: TextureFilter,
        textures: impl FnOnce() -> Textures + Send,
    ) -> PackedScene {
        let (mut packed, textures) =
            rayon::join(|| Self::pack_geometry(scene, how, filter), textures);
        packed.textures = textures;
        packed
    }

    /// Everything but the texels.
    fn pack_geometry(
        scene: &Scene,
        how: impl Into<BvhBuild>,
        filter: TextureFilter,
    ) -> PackedScene {
        let verts: Vec<[Vec3; 3]> = scene.triangles.iter().map(|t| t.positions).collect();
        let bvh: FlatBvh = bvh::build(&verts, how);
        debug_assert_eq!(bvh.validate(&verts), Ok(()));
        // Freed before the arrays below grow (the texels grow beside them).
        drop(verts);
        let mut uvs = Vec::new();
        let triangles = bvh
            .leaf_order
            .iter()
            .map(|&p| {
                let t = &scene.triangles[p as usize];
                let m = &scene.materials[t.material as usize];
                let textured = m.base_color_texture.is_some() || m.emissive_texture.is_some();
                let uv_index = match t.uvs {
                    Some(uv) if textured => {
                        uvs.push(GpuUv {
                            uv0: uv[0].into(),
                            uv1: uv[1].into(),
                            uv2: uv[2].into(),
                            lod_bias: texture::lod_bias(uv, t.positions),
                            _pad: 0.0,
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
        PackedScene {
            triangles,
            shading,
            nodes: bvh.nodes,
            materials: scene
                .materials
                .iter()
                .map(|m| gpu_material(m, filter))
                .collect(),
            lights: scene.lights.iter().map(crate::lights::pack_light).collect(),
            uvs,
            textures: Textures::default(),
            background: scene.background,
            bvh_depth: bvh.depth,
            build_seconds: bvh.build_seconds,
            scene_triangles: scene.triangles.len(),
        }
    }

    /// As [`PackedScene::new`], moving the scene's decoded images into the texel array (each
    /// freed once copied) instead of copying all of them: memory holds the texels about once,
    /// not twice. `scene.images` is left empty.
    pub fn new_taking_images(
        scene: &mut Scene,
        how: impl Into<BvhBuild>,
        filter: TextureFilter,
    ) -> PackedScene {
        let images = std::mem::take(&mut scene.images);
        Self::pack(scene, how.into(), filter, || {
            Textures::from_images(images, filter)
        })
    }

    /// The triangles and BVH that closest-hit queries walk.
    #[inline]
    pub fn geometry(&self) -> Geometry<'_> {
        Geometry {
            triangles: &self.triangles,
            nodes: &self.nodes,
        }
    }

    /// Closest hit with the given acceleration; alpha-masked points cut out are no hit.
    #[inline]
    pub fn closest_hit(&self, ray: &Ray, accel: Accel) -> Option<Hit> {
        self.geometry()
            .closest_hit(ray, accel, &|t: &GpuTriangle, b| {
                self.surface_passes(t, b, ray.dir)
            })
    }

    /// The texture coordinates of `tri`, if it has any.
    #[inline]
    pub fn uv(&self, tri: &GpuTriangle) -> Option<&GpuUv> {
        (tri.uv_index != INVALID_INDEX).then(|| &self.uvs[tri.uv_index as usize])
    }

    /// Linear RGBA base colour (factor × texture) of triangle `tri` at barycentrics `b`, for a
    /// footprint of level of detail `lod` ([`PackedScene::surface_lod`]; [`texture::NO_LOD`]:
    /// level 0).
    #[inline]
    pub fn base_color(&self, tri: &GpuTriangle, b: [f32; 3], lod: f32) -> Vec4 {
        let m = &self.materials[tri.material as usize];
        texture::base_color(&self.textures, m, self.uv(tri), b, lod)
    }

    /// Linear emitted radiance of triangle `tri` at barycentrics `b` (factor × texture).
    #[inline]
    pub fn emission(&self, tri: &GpuTriangle, b: [f32; 3], lod: f32) -> Vec3 {
        let m = &self.materials[tri.material as usize];
        texture::emission(&self.textures, m, self.uv(tri), b, lod)
    }

    /// The level of detail of a hit at distance `t` along `dir` on `tri` by a ray of `cone`
    /// ([`texture::surface_lod`]; [`texture::NO_LOD`] for an untextured triangle).
    #[inline]
    pub fn surface_lod(&self, tri: &GpuTriangle, t: f32, dir: Vec3, cone: RayCone) -> f32 {
        match self.uv(tri) {
            Some(uv) => texture::surface_lod(cone, t, tri, uv, dir),
            None => texture::NO_LOD,
        }
    }

    /// The same packed `scene` with back-face culling: triangles of its single-sided
    /// materials (glTF `doubleSided` false) are invisible from behind.
    pub fn with_backface_culling(mut self, scene: &Scene) -> PackedScene {
        for (m, sm) in self.materials.iter_mut().zip(&scene.materials) {
            if !sm.double_sided {
                m.flags |= layout::MATERIAL_CULL_BACK;
            }
        }
        self
    }

    /// Replaces the lights and the background (the geometry and BVH stay).
    pub fn relight(&mut self, lights: &[crate::scene::Light], background: Vec3) {
        self.lights = lights.iter().map(crate::lights::pack_light).collect();
        self.background = background;
    }

    /// False when culling hides `tri` from a ray along `dir` (its back faces the ray).
    #[inline]
    pub fn faces(&self, tri: &GpuTriangle, dir: Vec3) -> bool {
        let m = &self.materials[tri.material as usize];
        if m.flags & layout::MATERIAL_CULL_BACK == 0 {
            return true;
        }
        let (v0, v1, v2) = (Vec3::from(tri.v0), Vec3::from(tri.v1), Vec3::from(tri.v2));
        (v1 - v0).cross(v2 - v0).dot(dir) < 0.0
    }

    /// Whether a hit on `tri` at `b` along `dir` counts: not culled, not cut out.
    #[inline]
    pub fn surface_passes(&self, tri: &GpuTriangle, b: [f32; 3], dir: Vec3) -> bool {
        self.faces(tri, dir) && self.alpha_passes(tri, b)
    }

    /// False when an alpha-masked material is cut out at this point: the ray passes through.
    #[inline]
    pub fn alpha_passes(&self, tri: &GpuTriangle, b: [f32; 3]) -> bool {
        let m = &self.materials[tri.material as usize];
        m.alpha_mode != ALPHA_MASK
            || texture::base_alpha(&self.textures, m, self.uv(tri), b) >= m.alpha_cutoff
    }

    /// Whether some image has a mip chain (trilinear filtering reads levels of detail).
    pub fn has_mips(&self) -> bool {
        self.textures
            .images
            .iter()
            .any(|i| i.first_mip != INVALID_INDEX)
    }

    /// Whether any material samples a texture (the textured pipeline is needed).
    pub fn textured(&self) -> bool {
        !self.textures.is_empty()
    }

    /// Whether some surface may be cut out by its alpha mask: an alpha-masked material whose
    /// factor fails its cutoff (the test of [`PackedScene::alpha_passes`]), or that samples a
    /// texture (whose texels' alpha may). Without, no ray passes through any surface.
    pub fn may_cut_out(&self) -> bool {
        self.materials.iter().any(|m| {
            m.flags & layout::MATERIAL_CULL_BACK != 0
                || m.alpha_mode == ALPHA_MASK
                // Not `<`: a NaN cutoff fails the test too.
                && (m.base_color[3].partial_cmp(&m.alpha_cutoff).is_none_or(|o| o.is_lt())
                    || m.texture != INVALID_INDEX)
        })
    }

    /// Whether some material emits light (a non-zero emissive factor).
    pub fn emits(&self) -> bool {
        self.materials.iter().any(|m| m.emissive != [0.0; 3])
    }

    /// Bytes of each uploaded array, for reports.
    pub fn bytes(&self) -> PackedBytes {
        use std::mem::size_of_val;
        PackedBytes {
            triangles: size_of_val(self.triangles.as_slice()) as u64,
            shading: size_of_val(self.shading.as_slice()) as u64,
            bvh: size_of_val(self.nodes.as_slice()) as u64,
            materials: size_of_val(self.materials.as_slice()) as u64,
            lights: size_of_val(self.lights.as_slice()) as u64,
            uvs: size_of_val(self.uvs.as_slice()) as u64,
            texels: self.textures.bytes(),
        }
    }
}

/// Bytes per category of the prepared scene.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct PackedBytes {
    pub triangles: u64,
    pub shading: u64,
    pub bvh: u64,
    pub materials: u64,
    pub lights: u64,
    pub uvs: u64,
    /// Texels, image table and sRGB table.
    pub texels: u64,
}

impl PackedBytes {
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

/// A texture's image, sampler bits and transform rows (`INVALID_INDEX` and identity without).
/// [`TextureFilter::Nearest`] reads every texture with the nearest filter.
fn texture_bits(
    t: Option<&crate::scene::TextureRef>,
    filter: TextureFilter,
) -> (u32, u32, [[f32; 3]; 2]) {
    match t {
        Some(t) => {
            let bilinear = t.sampler.filter == crate::scene::Filter::Linear
                && filter != TextureFilter::Nearest;
            let bits = t.sampler.wrap_s as u32
                | ((t.sampler.wrap_t as u32) << 2)
                | ((bilinear as u32) << 4);
            (t.image, bits, t.transform)
        }
        None => (INVALID_INDEX, 0, crate::scene::IDENTITY_UV_TRANSFORM),
    }
}

fn gpu_material(m: &crate::scene::Material, filter: TextureFilter) -> GpuMaterial {
    let (texture, sampler, t) = texture_bits(m.base_color_texture.as_ref(), filter);
    let (emissive_texture, emissive_sampler_bits, e) =
        texture_bits(m.emissive_texture.as_ref(), filter);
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
        emissive: m.emissive,
        emissive_texture,
        emissive_uv_row0: e[0],
        emissive_sampler_bits,
        emissive_uv_row1: e[1],
        flags: 0,
    }
}

impl PackedScene {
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
