//! Options shared by several subcommands: the scene and its overrides, the engine, the Vulkan
//! device, and the value parsers.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use glam::Vec3;

use eyerays::camera::Camera;
use eyerays::scene::{Light, LoadOptions, Scene};

/// Which engine renders.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Engine {
    Cpu,
    Vulkan,
    /// Vulkan when a device exists, else the CPU with a notice.
    Auto,
}

#[derive(Args, Clone)]
pub struct GpuArgs {
    /// Vulkan device: index or part of its name (see `eyerays devices`).
    #[arg(long)]
    pub device: Option<eyerays::gpu::DeviceSelector>,
    /// Enable the Vulkan validation layer.
    #[arg(long, env = "EYERAYS_VALIDATION", value_parser = clap::builder::FalseyValueParser::new())]
    pub validation: bool,
    /// N×N workgroups for the Vulkan image kernel (each invocation a 4×2-pixel packet; same image).
    #[arg(long = "gpu-workgroup", env = "EYERAYS_GPU_WORKGROUP", hide = true)]
    pub workgroup: Option<u32>,
    /// A Vulkan loader library other than the system's.
    #[arg(long, env = "EYERAYS_VULKAN_LIBRARY", hide = true)]
    pub vulkan_library: Option<PathBuf>,
}

impl GpuArgs {
    pub fn options(&self) -> eyerays::gpu::GpuOptions {
        eyerays::gpu::GpuOptions {
            device: self.device.clone(),
            validation: self.validation,
            vulkan_library: self.vulkan_library.clone(),
            storage_buffer_limit: None,
            image_dimension_limit: None,
            workgroup: self.workgroup,
            no_float64: false,
        }
    }
}

#[derive(Args, Clone)]
pub struct SceneArgs {
    /// A .gltf, .glb or .toml scene manifest (default: the built-in Cornell box).
    pub scene: Option<PathBuf>,
    /// Use camera N of the scene (default: the first, or one framing the scene).
    #[arg(long)]
    pub camera: Option<usize>,
    /// Override the camera's eye position.
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
    pub eye: Option<Vec3>,
    /// Override the camera's target point.
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
    pub target: Option<Vec3>,
    /// Override the camera's up vector.
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
    pub up: Option<Vec3>,
    /// Override the vertical field of view, degrees (a perspective camera).
    #[arg(long, conflicts_with = "ortho")]
    pub vfov: Option<f32>,
    /// An orthographic camera whose view is HALF_HEIGHT world units above and below its axis.
    #[arg(long, value_name = "HALF_HEIGHT")]
    pub ortho: Option<f32>,
    /// Replace the scene's lights by point lights x,y,z,r,g,b (power in watts); repeatable.
    #[arg(long = "light", value_parser = parse_light, allow_hyphen_values = true)]
    pub lights: Vec<Light>,
    /// Radiance of rays that hit nothing, r,g,b.
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
    pub background: Option<Vec3>,
    /// Keep a scene without lights unlit (default: a headlight at the camera, with a notice).
    #[arg(long)]
    pub no_default_light: bool,
    #[command(flatten)]
    pub load: LoadArgs,
}

/// How scene files are read.
#[derive(Args, Clone)]
pub struct LoadArgs {
    /// Render missing or unreadable base-colour images as magenta (with a warning) instead of failing.
    #[arg(long)]
    pub texture_placeholder: bool,
    /// Ignore base-colour textures (materials keep their colour factors; no image is read).
    #[arg(long)]
    pub no_textures: bool,
    /// Directories where manifests find their models (`:`-separated).
    #[arg(long, env = "EYERAYS_SCENE_PATH", hide = true)]
    pub scene_path: Option<std::ffi::OsString>,
    /// Texture filter: trilinear (ray-cone level of detail on mip chains built at load),
    /// bilinear (full resolution, the file's magnification filter) or nearest.
    #[arg(long, value_enum, default_value_t = FilterArg::Trilinear)]
    pub filter: FilterArg,
}

/// `--filter`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum FilterArg {
    Nearest,
    Bilinear,
    Trilinear,
}

impl From<FilterArg> for eyerays::texture::TextureFilter {
    fn from(f: FilterArg) -> Self {
        use eyerays::texture::TextureFilter as F;
        match f {
            FilterArg::Nearest => F::Nearest,
            FilterArg::Bilinear => F::Bilinear,
            FilterArg::Trilinear => F::Trilinear,
        }
    }
}

impl LoadArgs {
    pub fn options(&self) -> LoadOptions {
        LoadOptions {
            texture_placeholder: self.texture_placeholder,
            no_textures: self.no_textures,
            scene_path: self
                .scene_path
                .as_ref()
                .map(|v| std::env::split_paths(v).collect()),
            texture_filter: self.filter.into(),
            image_bytes_limit: None,
        }
    }

    /// Loads `path` and prints its warnings.
    pub fn load(&self, path: &std::path::Path) -> Result<Scene> {
        let scene = Scene::load_with(path, &self.options())?;
        for w in &scene.warnings {
            eprintln!("eyerays: warning: {w}");
        }
        Ok(scene)
    }
}

impl SceneArgs {
    /// Loads the scene and applies the light and background overrides.
    pub fn load(&self) -> Result<Scene> {
        let mut scene = match &self.scene {
            Some(p) => self.load.load(p)?,
            None => Scene::cornell_box(),
        };
        if !self.lights.is_empty() {
            scene.lights = self.lights.clone();
        }
        if let Some(bg) = self.background {
            scene.background = bg;
        }
        Ok(scene)
    }

    /// The scene and its camera; a scene left without lights gets the headlight of
    /// [`Light::headlight`] (with a notice on stderr) unless `--no-default-light`.
    pub fn load_lit(&self) -> Result<(Scene, Camera)> {
        let mut scene = self.load()?;
        let camera = self.camera(&scene)?;
        if scene.lights.is_empty() && !self.no_default_light {
            scene.lights =
                eyerays::scene::lights_or_headlight(&[], camera.eye, scene.bounds().center());
            eprintln!(
                "eyerays: notice: the scene has no lights; added a headlight at the camera ({:.4e} W, white at the scene centre ≈ 1; --no-default-light keeps it dark)",
                scene.lights[0].power.x
            );
        }
        Ok((scene, camera))
    }

    /// The chosen camera with the command-line overrides applied.
    pub fn camera(&self, scene: &Scene) -> Result<Camera> {
        let mut c = scene.camera(self.camera)?;
        if let Some(e) = self.eye {
            c.eye = e;
        }
        if let Some(t) = self.target {
            c.target = t;
        }
        if let Some(u) = self.up {
            c.up = u;
        }
        if let Some(f) = self.vfov {
            c.vfov = f.to_radians();
            c.ortho_half_height = None;
        }
        if let Some(h) = self.ortho {
            c.ortho_half_height = Some(h);
        }
        c.validate().map_err(anyhow::Error::msg)?;
        Ok(c)
    }
}

pub fn default_threads() -> usize {
    std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1)
}

fn parse_floats<const N: usize>(s: &str) -> std::result::Result<[f32; N], String> {
    let v: Vec<f32> = s
        .split(',')
        .map(|c| {
            c.trim()
                .parse::<f32>()
                .map_err(|_| format!("'{c}' is not a number"))
        })
        .collect::<std::result::Result<_, _>>()?;
    let arr: [f32; N] = v
        .try_into()
        .map_err(|v: Vec<f32>| format!("expected {N} comma-separated numbers, got {}", v.len()))?;
    if arr.iter().any(|x| !x.is_finite()) {
        return Err("numbers must be finite".into());
    }
    Ok(arr)
}

pub fn parse_vec3(s: &str) -> std::result::Result<Vec3, String> {
    parse_floats::<3>(s).map(Vec3::from)
}

fn parse_light(s: &str) -> std::result::Result<Light, String> {
    let v = parse_floats::<6>(s)?;
    Ok(Light::point(
        Vec3::new(v[0], v[1], v[2]),
        Vec3::new(v[3], v[4], v[5]),
    ))
}

pub fn parse_pixel(s: &str) -> std::result::Result<(u32, u32), String> {
    let (x, y) = s.split_once(',').ok_or("pixel is x,y")?;
    Ok((
        x.trim().parse().map_err(|_| format!("bad x '{x}'"))?,
        y.trim().parse().map_err(|_| format!("bad y '{y}'"))?,
    ))
}
