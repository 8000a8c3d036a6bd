//! The packed scene: what both engines read. Triangles in BVH leaf order, each scene triangle's
//! corners and the shading vertices they share, the flattened BVH, materials, lights and
//! texels, in the `#[repr(C)]` layouts of [`crate::layout`] that the GPU engine uploads as they
//! are.

use glam::{Vec3, Vec4};

use crate::accel::bvh::{self, BvhBuild, FlatBvh, MAX_DEPTH};
use crate::accel::{Geometry, Hit};
use crate::camera::Ray;
use crate::layout::{
    self, BvhNode, GpuCorners, GpuLight, GpuMaterial, GpuTriangle, ALPHA_MASK, INVALID_INDEX,
};
use crate::octahedral;
use crate::scene::{AlphaMode, Scene};
use crate::settings::Accel;
use crate::texture::{self, RayCone, TextureFilter, Textures, TriangleUv};

/// The scene as both engines consume it: triangles in BVH leaf order, their shading data, the
/// flattened BVH, materials and lights.
#[derive(Clone, Debug)]
pub struct PackedScene {
    pub triangles: Vec<GpuTriangle>,
    /// Each scene triangle's shading vertices, by [`GpuTriangle::prim`].
    pub corners: Vec<GpuCorners>,
    /// The shading vertices' normals ([`octahedral`] bits).
    pub normals: Vec<u32>,
    /// The same normals decoded ([`octahedral::decode`], zero where a corner has none), which
    /// the CPU reads: three decodes per lane in every packet were a fifth of its untextured
    /// shading.
    pub normal_vectors: Vec<[f32; 3]>,
    pub nodes: Vec<BvhNode>,
    pub materials: Vec<GpuMaterial>,
    pub lights: Vec<GpuLight>,
    /// The shading vertices' texture coordinates; empty when no material samples a texture.
    pub uvs: Vec<[f32; 2]>,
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
        packed.textures.add_alpha_planes(&packed.materials);
        packed
    }

    /// Everything but the texels.
    fn pack_geometry(
        scene: &Scene,
        how: impl Into<BvhBuild>,
        filter: TextureFilter,
    ) -> PackedScene {
        let bvh: FlatBvh =
            bvh::build_from(scene.triangles.len(), |i| scene.triangles[i].positions, how);
        debug_assert_eq!(
            bvh.validate(
                &scene
                    .triangles
                    .iter()
                    .map(|t| t.positions)
                    .collect::<Vec<_>>()
            ),
            Ok(())
        );
        let materials: Vec<GpuMaterial> = scene
            .materials
            .iter()
            .map(|m| gpu_material(m, filter))
            .collect();
        // Coordinates where the material samples a texture ((0, 0) if the triangle has none:
        // the loader never makes such a triangle).
        let uv_of = |t: &crate::scene::Triangle| {
            samples_texture(&materials[t.material as usize]).then(|| t.uvs.unwrap_or_default())
        };
        let triangles = bvh
            .leaf_order
            .iter()
            .map(|&p| {
                let t = &scene.triangles[p as usize];
                GpuTriangle {
                    v0: t.positions[0].into(),
                    prim: p,
                    v1: t.positions[1].into(),
                    material: t.material,
                    v2: t.positions[2].into(),
                    lod_bias: uv_of(t).map_or(0.0, |uv| texture::lod_bias(uv, t.positions)),
                }
            })
            .collect();
        let (corners, normals, uvs) = shading_vertices(scene, uv_of);
        PackedScene {
            triangles,
            corners,
            normal_vectors: normals.iter().map(|&b| octahedral::decode(b)).collect(),
            normals,
            nodes: bvh.nodes,
            materials,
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

    /// The texture coordinates of `tri`'s corners where its material samples a texture.
    #[inline]
    pub fn uv(&self, tri: &GpuTriangle) -> Option<TriangleUv> {
        if !samples_texture(&self.materials[tri.material as usize]) {
            return None;
        }
        let c = &self.corners[tri.prim as usize];
        Some(TriangleUv(c.vertex.map(|v| self.uvs[v as usize])))
    }

    /// The [`octahedral`] bits of `tri`'s corner normals.
    #[inline]
    pub fn normal_bits(&self, tri: &GpuTriangle) -> [u32; 3] {
        self.corners[tri.prim as usize]
            .vertex
            .map(|v| self.normals[v as usize])
    }

    /// The unit shading normals of `tri`'s corners (zero where a corner has none).
    #[inline]
    pub fn shading_normals(&self, tri: &GpuTriangle) -> [[f32; 3]; 3] {
        self.corners[tri.prim as usize]
            .vertex
            .map(|v| self.normal_vectors[v as usize])
    }

    /// Linear RGBA base colour (factor × texture; alpha as [`texture::base_color`]'s) of triangle
    /// `tri` at barycentrics `b`, for a footprint of level of detail `lod`
    /// ([`PackedScene::surface_lod`]; [`texture::NO_LOD`]: level 0).
    #[inline]
    pub fn base_color(&self, tri: &GpuTriangle, b: [f32; 3], lod: f32) -> Vec4 {
        let m = &self.materials[tri.material as usize];
        texture::base_color(&self.textures, m, self.uv(tri).as_ref(), b, lod)
    }

    /// Linear emitted radiance of triangle `tri` at barycentrics `b` (factor × texture).
    #[inline]
    pub fn emission(&self, tri: &GpuTriangle, b: [f32; 3], lod: f32) -> Vec3 {
        let m = &self.materials[tri.material as usize];
        texture::emission(&self.textures, m, self.uv(tri).as_ref(), b, lod)
    }

    /// The level of detail of a hit at distance `t` along `dir` on `tri` by a ray of `cone`
    /// ([`texture::surface_lod`]; [`texture::NO_LOD`] for an untextured triangle).
    #[inline]
    pub fn surface_lod(&self, tri: &GpuTriangle, t: f32, dir: Vec3, cone: RayCone) -> f32 {
        match self.uv(tri) {
            Some(_) => texture::surface_lod(cone, t, tri, dir),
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
            || texture::base_alpha(&self.textures, m, self.uv(tri).as_ref(), b) >= m.alpha_cutoff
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

    /// Bytes of each array, for reports (the texels' include the CPU's alpha planes, which the
    /// GPU engine does not upload).
    pub fn bytes(&self) -> PackedBytes {
        use std::mem::size_of_val;
        PackedBytes {
            triangles: size_of_val(self.triangles.as_slice()) as u64,
            shading: (size_of_val(self.corners.as_slice())
                + size_of_val(self.normals.as_slice())
                + size_of_val(self.normal_vectors.as_slice())) as u64,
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
    /// Corners (16 bytes a scene triangle) and shading-vertex normals (4 bytes a vertex, and
    /// 12 more decoded for the CPU).
    pub shading: u64,
    pub bvh: u64,
    pub materials: u64,
    pub lights: u64,
    /// Shading-vertex texture coordinates (8 bytes a vertex).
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

/// Whether material `m` samples a texture at its triangles' coordinates (base colour or
/// emission).
fn samples_texture(m: &GpuMaterial) -> bool {
    m.texture != INVALID_INDEX || m.emissive_texture != INVALID_INDEX
}

/// One triangle corner's shading attributes, compared bit for bit when corners are merged.
#[derive(Clone, Copy, PartialEq)]
struct Corner {
    normal: [u32; 3],
    uv: [u32; 2],
}

impl Corner {
    /// A multiplicative hash of the five words (FxHash's constant).
    fn hash(&self) -> u32 {
        let mut h = 0u32;
        for w in self.normal.into_iter().chain(self.uv) {
            h = (h.rotate_left(5) ^ w).wrapping_mul(0x9e37_79b9);
        }
        h
    }
}

/// Slots of [`shading_vertices`]'s table of recent vertices, and the triangles that share one
/// table.
const RECENT: usize = 1 << 14;
const CHUNK: usize = 1 << 15;

/// The shading vertices of `scene`'s triangles: each triangle's corners (scene order), and the
/// normals and texture coordinates of its vertices, in the order they first appear. `uv_of`
/// gives a triangle's coordinates where its material samples a texture; others get (0, 0), and
/// no coordinates are kept when no triangle has any.
///
/// A corner reuses a vertex when one equal to it is in a table of recent vertices (hashed, one
/// per slot, the newest kept), so corners that meet a few triangles apart, as a mesh's do,
/// share one; runs of [`CHUNK`] triangles have their own tables and run in parallel. The
/// Crytek Sponza's 786 261 corners need 112 038 vertices (`eyerays info`: coordinate bytes / 8);
/// exact merging (meshoptimizer's remap, one thread) finds fewer but took longer
/// (docs/experiments.md).
fn shading_vertices(
    scene: &Scene,
    uv_of: impl Fn(&crate::scene::Triangle) -> Option<[glam::Vec2; 3]> + Sync,
) -> (Vec<GpuCorners>, Vec<u32>, Vec<[f32; 2]>) {
    use rayon::prelude::*;
    // Per run: its corners, its distinct vertices, and whether any of its triangles has
    // coordinates.
    let runs: Vec<(Vec<GpuCorners>, Vec<Corner>, bool)> = scene
        .triangles
        .par_chunks(CHUNK)
        .map(|run| {
            let mut recent = vec![u32::MAX; RECENT];
            let mut distinct: Vec<Corner> = Vec::with_capacity(run.len());
            let mut with_uvs = false;
            let corners = run
                .iter()
                .map(|t| {
                    let uv = uv_of(t);
                    with_uvs |= uv.is_some();
                    let uv = uv.unwrap_or_default();
                    let vertex = std::array::from_fn(|k| {
                        // + 0.0: −0.0 and 0.0 (normals of one plane) are one key.
                        let c = Corner {
                            normal: (t.normals[k] + 0.0).to_array().map(f32::to_bits),
                            uv: uv[k].to_array().map(f32::to_bits),
                        };
                        let slot = &mut recent[c.hash() as usize % RECENT];
                        match distinct.get(*slot as usize) {
                            Some(d) if *d == c => *slot,
                            _ => {
                                *slot = distinct.len() as u32;
                                distinct.push(c);
                                *slot
                            }
                        }
                    });
                    GpuCorners { vertex, _pad: 0 }
                })
                .collect();
            (corners, distinct, with_uvs)
        })
        .collect();
    let with_uvs = runs.iter().any(|r| r.2);
    let mut corners = Vec::with_capacity(scene.triangles.len());
    let mut distinct = Vec::with_capacity(runs.iter().map(|r| r.1.len()).sum());
    for (run, vertices, _) in runs {
        let base = distinct.len() as u32;
        corners.extend(run.into_iter().map(|c| GpuCorners {
            vertex: c.vertex.map(|v| v + base),
            _pad: 0,
        }));
        distinct.extend(vertices);
    }
    let normals = distinct
        .par_iter()
        .map(|c| octahedral::encode(glam::Vec3::from(c.normal.map(f32::from_bits))))
        .collect();
    let uvs = if with_uvs {
        distinct.iter().map(|c| c.uv.map(f32::from_bits)).collect()
    } else {
        Vec::new()
    };
    (corners, normals, uvs)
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
    /// Checks every index the kernels follow: node children, leaf ranges, material ids, each
    /// triangle's corners and their shading vertices, and that textured triangles have
    /// coordinates.
    pub fn validate(&self) -> Result<(), String> {
        if let Some(t) = self
            .triangles
            .iter()
            .find(|t| t.prim as usize >= self.corners.len())
        {
            return Err(format!(
                "triangle {} has no corners ({} scene triangles)",
                t.prim,
                self.corners.len()
            ));
        }
        if let Some(i) = self
            .corners
            .iter()
            .position(|c| c.vertex.iter().any(|&v| v as usize >= self.normals.len()))
        {
            return Err(format!(
                "triangle {i} has a corner outside the {} shading vertices",
                self.normals.len()
            ));
        }
        if !self.uvs.is_empty() && self.uvs.len() != self.normals.len() {
            return Err("texture coordinates and normals differ in length".into());
        }
        // Bit for bit: the CPU shades with these, the GPU and the f64 reference decode the bits.
        let decoded = |(&b, v): (&u32, &[f32; 3])| {
            octahedral::decode(b).map(f32::to_bits) == v.map(f32::to_bits)
        };
        if self.normal_vectors.len() != self.normals.len() {
            return Err("decoded normals and normal bits differ in length".into());
        }
        if let Some(i) = self
            .normals
            .iter()
            .zip(&self.normal_vectors)
            .position(|p| !decoded(p))
        {
            return Err(format!(
                "shading vertex {i}'s decoded normal is not its bits' decode"
            ));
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
        if self.uvs.is_empty()
            && self
                .triangles
                .iter()
                .any(|t| samples_texture(&self.materials[t.material as usize]))
        {
            return Err(
                "a triangle's material samples a texture but there are no texture coordinates"
                    .into(),
            );
        }
        Ok(())
    }
}
