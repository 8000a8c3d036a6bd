//! The scene model: world-space triangles with only what shading needs, materials, lights, cameras.
//!
//! Loaders ([`gltf_loader`], [`manifest`]) produce a [`Scene`]; engines consume it.

pub mod gltf_loader;
pub mod manifest;

use std::path::{Path, PathBuf};

use glam::{Vec2, Vec3};

use crate::camera::Camera;
use crate::error::{Error, Result};
use crate::geometry::Bounds;

/// The default scene (our Cornell box), embedded in the binary.
pub const CORNELL_BOX_GLTF: &str = include_str!("../../scenes/cornell-box.gltf");

/// A triangle in world space with its shading normals and material.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Triangle {
    pub positions: [Vec3; 3],
    /// Unit shading normals at the vertices (the geometric normal where the mesh has none).
    pub normals: [Vec3; 3],
    /// Texture coordinates (of the set the material's base-colour texture uses); only for
    /// triangles whose material is textured.
    pub uvs: Option<[Vec2; 3]>,
    pub material: u32,
}

impl Triangle {
    /// Unnormalised geometric normal (v1 − v0) × (v2 − v0).
    pub fn geometric_normal(&self) -> Vec3 {
        let [a, b, c] = self.positions;
        (b - a).cross(c - a)
    }
}

/// How a material treats base-colour alpha (glTF `alphaMode`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AlphaMode {
    Opaque,
    Mask,
    Blend,
}

/// Texture coordinate wrapping (glTF sampler wrapS / wrapT).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Wrap {
    Repeat = 0,
    ClampToEdge = 1,
    MirroredRepeat = 2,
}

/// Texel filtering: nearest texel or bilinear between the four nearest.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Filter {
    Nearest = 0,
    Linear = 1,
}

/// How a texture is read.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Sampler {
    pub wrap_s: Wrap,
    pub wrap_t: Wrap,
    pub filter: Filter,
}

impl Default for Sampler {
    fn default() -> Self {
        Sampler {
            wrap_s: Wrap::Repeat,
            wrap_t: Wrap::Repeat,
            filter: Filter::Linear,
        }
    }
}

/// A base-colour texture: an image, its sampler, the texture coordinate set and the
/// KHR_texture_transform as a 2×3 matrix (uv' = M · (u, v, 1)).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TextureRef {
    pub image: u32,
    pub sampler: Sampler,
    pub tex_coord: u32,
    pub transform: [[f32; 3]; 2],
}

/// The identity texture transform.
pub const IDENTITY_UV_TRANSFORM: [[f32; 3]; 2] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];

/// A decoded base-colour image: sRGB-encoded RGBA8 texels, row 0 at the top (glTF's v = 0),
/// packed as little-endian u32 (red in the low byte).
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    pub name: String,
    pub width: u32,
    pub height: u32,
    pub texels: Vec<u32>,
}

/// A Lambertian material: reflectance k = base colour (linear RGB) × base-colour texture.
#[derive(Clone, Debug, PartialEq)]
pub struct Material {
    pub name: String,
    /// Linear RGBA base colour factor.
    pub base_color: [f32; 4],
    pub base_color_texture: Option<TextureRef>,
    pub alpha_mode: AlphaMode,
    pub alpha_cutoff: f32,
    pub double_sided: bool,
    /// Linear emitted radiance factor: glTF `emissiveFactor` × `KHR_materials_emissive_strength`.
    pub emissive: [f32; 3],
    /// Multiplies `emissive` (sRGB-encoded RGB); decoded only where `emissive` is not zero.
    pub emissive_texture: Option<TextureRef>,
}

impl Default for Material {
    fn default() -> Self {
        Material {
            name: "default".into(),
            base_color: [1.0; 4],
            base_color_texture: None,
            alpha_mode: AlphaMode::Opaque,
            alpha_cutoff: 0.5,
            double_sided: false,
            emissive: [0.0; 3],
            emissive_texture: None,
        }
    }
}

/// The emission profile of a punctual light.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LightKind {
    /// Isotropic point light.
    Point,
    /// Full power inside the cone of `half_angle` radians around `direction`, zero outside
    /// (the course's spot light).
    HardSpot { direction: Vec3, half_angle: f32 },
    /// The glTF spot: smooth falloff between `inner` and `outer` cone angles (radians).
    SmoothSpot {
        direction: Vec3,
        inner: f32,
        outer: f32,
    },
    /// Parallel light from infinitely far, travelling along unit `direction`; its
    /// [`Light::power`] is the irradiance E (W/m² per channel) on a surface facing it, and
    /// L = E · max(0, n·ω_i) · k/π with ω_i = −direction. `position` is unused.
    Directional { direction: Vec3 },
}

/// A punctual light of total power `power` watts per channel, as if it radiated in all
/// directions (a spot light masks that isotropic emission; it does not concentrate it). For a
/// directional light `power` is its irradiance instead.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Light {
    pub position: Vec3,
    pub power: Vec3,
    pub kind: LightKind,
}

impl Light {
    pub fn point(position: Vec3, power: Vec3) -> Self {
        Light {
            position,
            power,
            kind: LightKind::Point,
        }
    }

    /// A directional light travelling along `direction` (normalised here) with `irradiance`.
    pub fn directional(direction: Vec3, irradiance: Vec3) -> Self {
        Light {
            position: Vec3::ZERO,
            power: irradiance,
            kind: LightKind::Directional {
                direction: direction.normalize_or_zero(),
            },
        }
    }

    /// The default light of a scene that has none: a point light at the camera's eye whose
    /// power Φ = 4π² D² gives a white surface facing it at distance D radiance 1
    /// (L = Φ / (4π D²) · 1 · 1/π), where D is the distance from the eye to the centre of the
    /// scene's bounds (1 when that is 0 or not finite).
    pub fn headlight(eye: Vec3, scene_centre: Vec3) -> Self {
        let d = eye.distance(scene_centre);
        let d = if d > 0.0 && d.is_finite() { d } else { 1.0 };
        let power = 4.0 * std::f32::consts::PI * std::f32::consts::PI * d * d;
        Light::point(eye, Vec3::splat(power))
    }
}

/// The lights a render from a camera at `eye` uses: `lights`, or for a scene without lights
/// the [`Light::headlight`] at the eye (what `eyerays render` and the viewer add unless told
/// not to).
pub fn lights_or_headlight(lights: &[Light], eye: Vec3, scene_centre: Vec3) -> Vec<Light> {
    if lights.is_empty() {
        vec![Light::headlight(eye, scene_centre)]
    } else {
        lights.to_vec()
    }
}

/// Loader options.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LoadOptions {
    /// Replace a missing or unreadable base-colour image with a magenta placeholder (with a
    /// warning) instead of failing.
    pub texture_placeholder: bool,
    /// Ignore base-colour textures: materials keep their factors and no image is read.
    pub no_textures: bool,
    /// Directories where manifests find their models when not beside the manifest (the binary
    /// fills it from `EYERAYS_SCENE_PATH`); `None`: `../../shared/scenes` from the manifest.
    pub scene_path: Option<Vec<PathBuf>>,
    /// How the packed scene filters textures (mip chains are built only for trilinear); read
    /// by whoever packs the scene ([`crate::packed::PackedScene::new_filtered`]).
    pub texture_filter: crate::texture::TextureFilter,
    /// The most the scene's images may decode to together, in bytes of RGBA8, checked from
    /// their headers before any is decoded; `None` (and anything larger) is
    /// [`gltf_loader::MAX_SCENE_IMAGE_BYTES`].
    pub image_bytes_limit: Option<u64>,
}

/// A loaded scene: flattened world-space triangles, materials, lights and cameras.
#[derive(Clone, Debug)]
pub struct Scene {
    /// Where it came from (a file, or `<built-in cornell-box>`).
    pub source: PathBuf,
    pub triangles: Vec<Triangle>,
    pub materials: Vec<Material>,
    /// Base-colour images, decoded only when a material that a triangle uses samples them.
    pub images: Vec<Image>,
    pub lights: Vec<Light>,
    /// Cameras in file order; `None` entries never appear.
    pub cameras: Vec<Camera>,
    /// Radiance returned by rays that hit nothing.
    pub background: Vec3,
    /// Bytes of the source files' buffers (geometry as stored on disk).
    pub source_bytes: u64,
    /// Things skipped while loading (lines, directional lights, …), for the user to see.
    pub warnings: Vec<String>,
    /// Seconds spent reading and decoding base-colour images (part of loading).
    pub decode_seconds: f64,
}

impl Scene {
    /// Loads a `.gltf`, `.glb` or `.toml` scene manifest.
    pub fn load(path: &Path) -> Result<Scene> {
        Self::load_with(path, &LoadOptions::default())
    }

    /// Loads with options (e.g. placeholders for unreadable textures).
    pub fn load_with(path: &Path, options: &LoadOptions) -> Result<Scene> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(|e| e.to_ascii_lowercase());
        match ext.as_deref() {
            Some("toml") => manifest::load(path, options),
            Some("gltf") | Some("glb") => gltf_loader::load(path, options),
            _ => Err(Error::gltf(
                path,
                "file",
                "unknown scene type (expected .gltf, .glb or .toml)",
            )),
        }
    }

    /// A scene of raw triangles with one white material, geometric normals, no lights and no
    /// camera (tests, the hard-case suite, synthetic scenes).
    pub fn from_triangles(tris: &[[Vec3; 3]]) -> Scene {
        Scene {
            source: "<triangles>".into(),
            triangles: tris
                .iter()
                .map(|p| {
                    let n = (p[1] - p[0]).cross(p[2] - p[0]).normalize_or_zero();
                    Triangle {
                        positions: *p,
                        normals: [n; 3],
                        uvs: None,
                        material: 0,
                    }
                })
                .collect(),
            materials: vec![Material::default()],
            images: vec![],
            lights: vec![],
            cameras: vec![],
            background: Vec3::ZERO,
            source_bytes: 0,
            warnings: vec![],
            decode_seconds: 0.0,
        }
    }

    /// The built-in default scene (the Cornell box).
    pub fn cornell_box() -> Scene {
        gltf_loader::load_from_bytes(
            CORNELL_BOX_GLTF.as_bytes(),
            Path::new("<built-in cornell-box>"),
            None,
            &LoadOptions::default(),
        )
        .expect("the embedded Cornell box is valid")
    }

    pub fn bounds(&self) -> Bounds {
        let mut b = Bounds::EMPTY;
        for t in &self.triangles {
            for p in t.positions {
                b.grow(p);
            }
        }
        b
    }

    /// The camera to render with: `index` if given, else the scene's first, else one that frames
    /// the bounds.
    pub fn camera(&self, index: Option<usize>) -> Result<Camera> {
        match index {
            Some(i) => self.cameras.get(i).copied().ok_or_else(|| {
                Error::Invalid(format!(
                    "{}: camera {i} does not exist (the scene has {})",
                    self.source.display(),
                    self.cameras.len()
                ))
            }),
            None => Ok(self
                .cameras
                .first()
                .copied()
                .unwrap_or_else(|| Camera::framing(&self.bounds()))),
        }
    }
}
