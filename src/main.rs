//! The `eyerays` command line: render, info, bench.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Result};
use clap::{Args, Parser, Subcommand};
use glam::Vec3;

use eyerays::accel::bvh::BvhPreset;
use eyerays::accel::SceneGeometry;
use eyerays::camera::Camera;
use eyerays::cpu::RayTracer;
use eyerays::scene::{Light, Scene};
use eyerays::settings::{parse_size, Accel, RenderSettings};

mod bench;
mod matrix;
mod stress;

#[derive(Parser)]
#[command(
    name = "eyerays",
    version,
    about = "A reference ray caster for glTF 2.0 scenes (CPU and Vulkan engines)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Render a scene to PNG (8-bit sRGB) or EXR (linear f32).
    Render(RenderArgs),
    /// Describe a scene: triangles, bounds, materials, lights, cameras, bytes.
    Info {
        /// A .gltf, .glb or .toml scene manifest.
        scene: PathBuf,
        /// Print one JSON object instead of text.
        #[arg(long)]
        json: bool,
        /// Magenta placeholders for unreadable base-colour images.
        #[arg(long)]
        texture_placeholder: bool,
    },
    /// Time renders and check each against the reference (see docs/benchmarks.md).
    Bench(bench::BenchArgs),
    /// Count rays leaking out of closed meshes on hard cases (see docs/robustness.md).
    Stress(stress::StressArgs),
    /// Compare two images (PNG or EXR): print the error metrics and write |a − b| × scale.
    Diff {
        a: PathBuf,
        b: PathBuf,
        /// Output PNG of the amplified difference.
        #[arg(short, long)]
        output: Option<PathBuf>,
        /// Multiplier of the difference image.
        #[arg(long, default_value_t = 1.0)]
        scale: f32,
    },
    /// List Vulkan devices with the limits that matter to eyerays.
    Devices {
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
}

/// Which engine renders.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum Engine {
    Cpu,
    Vulkan,
    /// Vulkan when a device exists, else the CPU with a notice.
    Auto,
}

#[derive(Args, Clone)]
pub(crate) struct GpuArgs {
    /// Vulkan device: index or part of its name (see `eyerays devices`).
    #[arg(long)]
    pub device: Option<eyerays::gpu::DeviceSelector>,
    /// Enable the Vulkan validation layer (also EYERAYS_VALIDATION=1).
    #[arg(long)]
    pub validation: bool,
}

impl GpuArgs {
    pub fn options(&self) -> eyerays::gpu::GpuOptions {
        eyerays::gpu::GpuOptions {
            device: self.device.clone(),
            validation: self.validation,
            storage_buffer_limit: None,
            image_dimension_limit: None,
            workgroup: None,
        }
    }
}

#[derive(Args, Clone)]
pub(crate) struct SceneArgs {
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
    /// Override the vertical field of view, degrees.
    #[arg(long)]
    pub vfov: Option<f32>,
    /// Replace the scene's lights by point lights x,y,z,r,g,b (power in watts); repeatable.
    #[arg(long = "light", value_parser = parse_light, allow_hyphen_values = true)]
    pub lights: Vec<Light>,
    /// Radiance of rays that hit nothing, r,g,b.
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
    pub background: Option<Vec3>,
    /// Render missing or unreadable base-colour images as magenta (with a warning) instead of failing.
    #[arg(long)]
    pub texture_placeholder: bool,
    /// Ignore base-colour textures (materials keep their colour factors; no image is read).
    #[arg(long)]
    pub no_textures: bool,
}

#[derive(Args)]
struct RenderArgs {
    #[command(flatten)]
    scene: SceneArgs,
    /// Output file, .png or .exr (default eyerays.png; with --pixel nothing is written unless given).
    #[arg(short, long)]
    output: Option<PathBuf>,
    /// Image size WxH; the course sizes are 256x128, 320x200, 640x400, 1280x720.
    #[arg(long, default_value = "640x400", value_parser = parse_size)]
    size: (u32, u32),
    /// Worker threads (1 = single-threaded; default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Closest-hit acceleration.
    #[arg(long, default_value = "bvh")]
    accel: Accel,
    /// BVH build preset: fastest, very-fast, fast, medium, slow.
    #[arg(long, default_value = "fast")]
    bvh_preset: BvhPreset,
    /// Samples per pixel, a square (1, 4, 9, 16, …): the centres of a k×k grid of strata.
    #[arg(long, default_value_t = 1)]
    spp: u32,
    /// Render the f64 reference instead (the exact answer of the algorithm; CPU, slow).
    #[arg(long)]
    reference: bool,
    /// Trace only pixel x,y and print every step of it.
    #[arg(long, value_parser = parse_pixel)]
    pixel: Option<(u32, u32)>,
    /// Print one JSON object with the figures of the run.
    #[arg(long)]
    json: bool,
    /// Rendering engine.
    #[arg(long, value_enum, default_value = "cpu")]
    engine: Engine,
    #[command(flatten)]
    gpu: GpuArgs,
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

fn parse_vec3(s: &str) -> std::result::Result<Vec3, String> {
    parse_floats::<3>(s).map(Vec3::from)
}

fn parse_light(s: &str) -> std::result::Result<Light, String> {
    let v = parse_floats::<6>(s)?;
    Ok(Light::point(
        Vec3::new(v[0], v[1], v[2]),
        Vec3::new(v[3], v[4], v[5]),
    ))
}

fn parse_pixel(s: &str) -> std::result::Result<(u32, u32), String> {
    let (x, y) = s.split_once(',').ok_or("pixel is x,y")?;
    Ok((
        x.trim().parse().map_err(|_| format!("bad x '{x}'"))?,
        y.trim().parse().map_err(|_| format!("bad y '{y}'"))?,
    ))
}

impl SceneArgs {
    /// Loads the scene and applies the light and background overrides.
    pub fn load(&self) -> Result<Scene> {
        let options = eyerays::scene::LoadOptions {
            texture_placeholder: self.texture_placeholder,
            no_textures: self.no_textures,
        };
        let mut scene = match &self.scene {
            Some(p) => Scene::load_with(p, &options)?,
            None => Scene::cornell_box(),
        };
        for w in &scene.warnings {
            eprintln!("eyerays: warning: {w}");
        }
        if !self.lights.is_empty() {
            scene.lights = self.lights.clone();
        }
        if let Some(bg) = self.background {
            scene.background = bg;
        }
        Ok(scene)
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
        }
        c.validate().map_err(anyhow::Error::msg)?;
        Ok(c)
    }
}

pub(crate) fn default_threads() -> usize {
    std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1)
}

fn render(args: RenderArgs) -> Result<()> {
    let t0 = Instant::now();
    let scene = args.scene.load()?;
    let load_seconds = t0.elapsed().as_secs_f64();
    let camera = args.scene.camera(&scene)?;
    let (width, height) = args.size;
    let settings = RenderSettings::new(
        width,
        height,
        args.threads.unwrap_or_else(default_threads),
        args.accel,
    )
    .with_spp(args.spp);
    settings.validate()?;
    let output = match (&args.output, args.pixel) {
        (Some(o), _) => Some(o.clone()),
        (None, None) => Some(PathBuf::from("eyerays.png")),
        (None, Some(_)) => None,
    };
    if let Some(o) = &output {
        check_output_path(o)?;
    }

    let geom = SceneGeometry::new(&scene, args.bvh_preset);
    let build_seconds = geom.build_seconds;
    let triangles = scene.triangles.len();
    let b = geom.bytes();
    let bytes_by_category = serde_json::json!({
        "geometry": b.triangles + b.shading + b.uvs, "bvh": b.bvh, "texels": b.texels,
        "materials_and_lights": b.materials + b.lights, "total": b.total(),
    });

    if args.reference {
        if args.engine != Engine::Cpu || args.pixel.is_some() {
            bail!("--reference renders on the CPU, without --pixel");
        }
        let t1 = Instant::now();
        let r = eyerays::reference::render(
            &geom,
            &camera,
            width,
            height,
            settings.spp_side(),
            settings.threads,
        );
        let render_seconds = t1.elapsed().as_secs_f64();
        if let Some(o) = &output {
            r.image.save(o)?;
        }
        if args.json {
            println!(
                "{}",
                serde_json::json!({"engine": "reference-f64", "width": width, "height": height, "spp": settings.spp,
                "triangles": triangles, "load_seconds": load_seconds, "build_seconds": build_seconds, "render_seconds": render_seconds,
                "non_finite_pixels": r.image.non_finite_count()})
            );
        }
        return Ok(());
    }
    let mut gpu = None;
    if args.engine != Engine::Cpu {
        match eyerays::gpu::GpuEngine::new(&args.gpu.options()) {
            Ok(g) => gpu = Some(g),
            Err(e) if args.engine == Engine::Auto => {
                eprintln!("eyerays: notice: no Vulkan engine ({e}); rendering on the CPU");
            }
            Err(e) => return Err(e.into()),
        }
    }
    if args.pixel.is_some() && gpu.is_some() {
        bail!("--pixel traces on the CPU engine only; use --engine cpu");
    }
    let mut extra = serde_json::Map::new();
    let t1;
    let image;
    if let Some(g) = gpu.as_mut() {
        let up = g.set_scene(&geom)?;
        let compile_seconds = g.prepare(settings.accel)?;
        extra.insert("compile_seconds".into(), compile_seconds.into());
        t1 = Instant::now();
        let r = g.render(&settings, &camera)?;
        image = r.image;
        extra.insert("device".into(), g.device_info().name.clone().into());
        extra.insert("upload_seconds".into(), up.upload_seconds.into());
        extra.insert("upload_bytes".into(), up.bytes.into());
        extra.insert("gpu_seconds".into(), r.gpu_seconds.into());
        extra.insert("submissions".into(), r.submissions.into());
        let msgs = g.validation_messages();
        if g.validation_enabled() {
            extra.insert("validation_messages".into(), msgs.len().into());
        }
        for m in &msgs {
            eprintln!("eyerays: validation: {m}");
        }
    } else {
        let mut rt = RayTracer::with_preset(args.bvh_preset);
        rt.set_geometry(geom);
        if let Some((x, y)) = args.pixel {
            let trace = rt.debug_pixel(&settings, &camera, x, y)?;
            print_trace(&trace, &scene);
        }
        t1 = Instant::now();
        image = if args.pixel.is_some() {
            rt.render(&settings, &camera, args.pixel)?
        } else {
            let bar = Progress::new(settings.pixel_count());
            let img = rt.render_with_progress(&settings, &camera, None, &|n| bar.inc(n))?;
            bar.finish();
            img
        };
    }
    let engine = if gpu.is_some() { "vulkan" } else { "cpu" };
    let render_seconds = t1.elapsed().as_secs_f64();
    let rays = settings.spp as u64
        * if args.pixel.is_some() {
            1
        } else {
            settings.pixel_count()
        };
    if let Some(o) = &output {
        image.save(o)?;
    }
    if args.json {
        let j = serde_json::json!({
            "scene": scene.source.display().to_string(),
            "triangles": triangles,
            "width": width,
            "height": height,
            "engine": engine,
            "accel": settings.accel.name(),
            "bvh_preset": args.bvh_preset.name(),
            "threads": if gpu.is_some() { serde_json::Value::Null } else { settings.threads.into() },
            "load_seconds": load_seconds,
            "decode_seconds": scene.decode_seconds,
            "build_seconds": build_seconds,
            "render_seconds": render_seconds,
            "time_to_image_seconds": t0.elapsed().as_secs_f64(),
            "rays_per_second": rays as f64 / render_seconds.max(1e-12),
            "non_finite_pixels": image.non_finite_count(),
            // Pixels of radiance exactly 0, and exactly the background (misses, when the
            // background is a colour no lit surface takes, e.g. --background 1,0,1).
            "zero_pixels": image.pixels.iter().filter(|p| **p == Vec3::ZERO).count(),
            "background_pixels": image.pixels.iter().filter(|p| **p == scene.background).count(),
            "peak_memory_bytes": peak_memory_bytes(),
            "scene_bytes": bytes_by_category,
            "output": output.as_ref().map(|o| o.display().to_string()),
        });
        let mut j = j;
        if let serde_json::Value::Object(m) = &mut j {
            m.extend(extra);
        }
        println!("{j}");
    } else if let Some(o) = &output {
        eprintln!(
            "eyerays: {}x{} {} triangles, {} {} {}: render {:.3} s ({:.2} Mrays/s) -> {}",
            width,
            height,
            triangles,
            engine,
            settings.accel.name(),
            match &gpu {
                Some(g) => g.device_info().name.clone(),
                None => format!("{} thread(s)", settings.threads),
            },
            render_seconds,
            rays as f64 / render_seconds.max(1e-12) / 1e6,
            o.display()
        );
    }
    Ok(())
}

/// Fails early (before any work) when the output cannot be written.
fn check_output_path(o: &Path) -> Result<()> {
    let ext = o
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase());
    if !matches!(ext.as_deref(), Some("png") | Some("exr")) {
        bail!(
            "{}: unknown output format (expected .png or .exr)",
            o.display()
        );
    }
    let dir = o
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    if !dir.is_dir() {
        bail!("{}: output directory does not exist", o.display());
    }
    Ok(())
}

fn print_trace(t: &eyerays::cpu::PixelTrace, scene: &Scene) {
    println!("pixel ({}, {})", t.pixel.0, t.pixel.1);
    println!(
        "  ray origin {:?} direction {:?}",
        t.ray.origin.to_array(),
        t.ray.dir.to_array()
    );
    match (&t.hit, &t.surface) {
        (Some(h), Some(s)) => {
            println!(
                "  hit t = {} triangle {} barycentrics [{}, {}, {}]",
                h.t, h.prim, h.bary[0], h.bary[1], h.bary[2]
            );
            println!("  position {:?}", s.position.to_array());
            println!("  normal {:?} (facing the ray origin)", s.normal.to_array());
            println!("  reflectance k {:?}", s.albedo.to_array());
            for (i, term) in t.light_terms.iter().enumerate() {
                let l = &scene.lights[i];
                println!(
                    "  light {i} at {:?} power {:?}: {:?}",
                    l.position.to_array(),
                    l.power.to_array(),
                    term.to_array()
                );
            }
        }
        _ => println!("  miss: background"),
    }
    println!("  radiance {:?}", t.radiance.to_array());
}

/// Peak resident memory of this process in bytes (Linux `VmHWM`), if known.
pub(crate) fn peak_memory_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

fn info(path: &Path, json: bool, texture_placeholder: bool) -> Result<()> {
    let scene = Scene::load_with(
        path,
        &eyerays::scene::LoadOptions {
            texture_placeholder,
            no_textures: false,
        },
    )?;
    for w in &scene.warnings {
        eprintln!("eyerays: warning: {w}");
    }
    let geom = SceneGeometry::new(&scene, BvhPreset::Fast);
    let b = scene.bounds();
    let bytes = geom.bytes();
    let n = scene.triangles.len().max(1) as f64;
    let j = serde_json::json!({
        "scene": path.display().to_string(),
        "triangles": scene.triangles.len(),
        "bounds_min": b.min.to_array(),
        "bounds_max": b.max.to_array(),
        "materials": scene.materials.len(),
        "textures": scene.images.len(),
        "textured_materials": scene.materials.iter().filter(|m| m.base_color_texture.is_some()).count(),
        "lights": scene.lights.len(),
        "cameras": scene.cameras.len(),
        "source_bytes": scene.source_bytes,
        "bytes": {
            "triangles": bytes.triangles,
            "shading": bytes.shading,
            "bvh": bytes.bvh,
            "materials": bytes.materials,
            "lights": bytes.lights,
            "uvs": bytes.uvs,
            "texels": bytes.texels,
            "geometry": bytes.triangles + bytes.shading + bytes.uvs,
            "total": bytes.total(),
        },
        "bytes_per_triangle": bytes.total() as f64 / n,
        "bvh_nodes": geom.nodes.len(),
        "bvh_depth": geom.bvh_depth,
    });
    if json {
        println!("{j}");
    } else {
        println!("scene      {}", path.display());
        println!("triangles  {}", scene.triangles.len());
        println!(
            "bounds     {:?} .. {:?}",
            b.min.to_array(),
            b.max.to_array()
        );
        println!("materials  {}", scene.materials.len());
        for (i, m) in scene.materials.iter().enumerate() {
            println!(
                "  {i}: {} base colour {:?} {:?}",
                m.name, m.base_color, m.alpha_mode
            );
        }
        println!(
            "textures   {} decoded (base colour only)",
            scene.images.len()
        );
        for (i, im) in scene.images.iter().enumerate() {
            println!("  {i}: {} {}x{}", im.name, im.width, im.height);
        }
        println!("lights     {}", scene.lights.len());
        for (i, l) in scene.lights.iter().enumerate() {
            println!(
                "  {i}: {:?} at {:?} power {:?} W",
                l.kind,
                l.position.to_array(),
                l.power.to_array()
            );
        }
        println!("cameras    {}", scene.cameras.len());
        println!("source     {} bytes of buffers", scene.source_bytes);
        println!(
            "prepared   {} bytes: geometry {} (triangles {}, shading {}, uvs {}), bvh {} ({} nodes, depth {}), texels {}, materials {}, lights {}",
            bytes.total(),
            bytes.triangles + bytes.shading + bytes.uvs,
            bytes.triangles,
            bytes.shading,
            bytes.uvs,
            bytes.bvh,
            geom.nodes.len(),
            geom.bvh_depth,
            bytes.texels,
            bytes.materials,
            bytes.lights,
        );
        println!(
            "per triangle {:.1} bytes without texels, {:.1} with",
            (bytes.total() - bytes.texels) as f64 / n,
            bytes.total() as f64 / n
        );
    }
    Ok(())
}

/// A progress bar on stderr, shown only on a terminal and only once a render passes a second.
pub(crate) struct Progress {
    bar: indicatif::ProgressBar,
    start: Instant,
    tty: bool,
    shown: std::sync::atomic::AtomicBool,
}

impl Progress {
    pub fn new(total: u64) -> Self {
        let bar = indicatif::ProgressBar::with_draw_target(
            Some(total),
            indicatif::ProgressDrawTarget::hidden(),
        );
        Progress {
            bar,
            start: Instant::now(),
            tty: std::io::stderr().is_terminal(),
            shown: false.into(),
        }
    }

    pub fn inc(&self, n: u64) {
        self.bar.inc(n);
        use std::sync::atomic::Ordering;
        if self.tty
            && self.start.elapsed().as_secs_f32() > 1.0
            && !self.shown.swap(true, Ordering::Relaxed)
        {
            self.bar
                .set_draw_target(indicatif::ProgressDrawTarget::stderr());
        }
    }

    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

fn read_image(p: &Path) -> Result<eyerays::image::RadianceImage> {
    let img =
        image::open(p).map_err(|e| anyhow::anyhow!("{}: cannot read image: {e}", p.display()))?;
    let linear = p
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("exr"));
    let rgb = img.to_rgb32f();
    // PNGs are sRGB-encoded: decode to linear so both kinds compare alike.
    let decode = |c: f32| {
        if linear {
            c
        } else if c <= 0.04045 {
            c / 12.92
        } else {
            ((c + 0.055) / 1.055).powf(2.4)
        }
    };
    Ok(eyerays::image::RadianceImage {
        width: rgb.width(),
        height: rgb.height(),
        pixels: rgb
            .pixels()
            .map(|p| Vec3::new(decode(p.0[0]), decode(p.0[1]), decode(p.0[2])))
            .collect(),
    })
}

fn diff(a: &Path, b: &Path, output: Option<&Path>, scale: f32) -> Result<()> {
    let (ia, ib) = (read_image(a)?, read_image(b)?);
    if (ia.width, ia.height) != (ib.width, ib.height) {
        bail!(
            "{} is {}x{} but {} is {}x{}",
            a.display(),
            ia.width,
            ia.height,
            b.display(),
            ib.width,
            ib.height
        );
    }
    let e = eyerays::metrics::compare(&ia, None, &ib);
    let differing = ia
        .pixels
        .iter()
        .zip(&ib.pixels)
        .filter(|(p, q)| p != q)
        .count();
    println!(
        "{} vs {}: relative RMSE {:.3e}, max abs {:.3e}, {} of {} pixels differ, {} non-finite",
        a.display(),
        b.display(),
        e.rel_rmse,
        e.max_abs,
        differing,
        ia.pixels.len(),
        e.non_finite
    );
    if let Some(o) = output {
        let d = eyerays::image::RadianceImage {
            width: ia.width,
            height: ia.height,
            pixels: ia
                .pixels
                .iter()
                .zip(&ib.pixels)
                .map(|(p, q)| (*p - *q).abs() * scale)
                .collect(),
        };
        d.save(o)?;
    }
    Ok(())
}

fn devices(json: bool) -> Result<()> {
    let list = eyerays::gpu::list_devices()?;
    if json {
        let v: Vec<serde_json::Value> = list
            .iter()
            .map(|d| {
                serde_json::json!({
                    "index": d.index, "name": d.name, "type": d.device_type, "driver": d.driver,
                    "api_version": d.api_version, "max_storage_buffer_range": d.max_storage_buffer_range,
                    "max_push_constants_size": d.max_push_constants_size,
                    "max_compute_work_group_count": d.max_compute_work_group_count,
                    "max_compute_work_group_invocations": d.max_compute_work_group_invocations,
                    "subgroup_size": d.subgroup_size, "shader_float64": d.shader_float64,
                    "row_image_storage": d.row_image_storage,
                    "robust_image_access": d.robust_image_access,
                    "timestamp_period_ns": d.timestamp_period_ns, "compute_queue": d.has_compute_queue,
                })
            })
            .collect();
        println!("{}", serde_json::Value::Array(v));
        return Ok(());
    }
    if list.is_empty() {
        println!("no Vulkan devices");
    }
    for d in &list {
        println!(
            "{}: {} ({}, Vulkan {}, driver {})",
            d.index, d.name, d.device_type, d.api_version, d.driver
        );
        println!(
            "   maxStorageBufferRange {} bytes ({:.0} MiB), maxPushConstantsSize {}, maxComputeWorkGroupCount {:?}, invocations {}, subgroup {}, shaderFloat64 {}, R32G32B32A32_UINT storage images {}, robustImageAccess {}, timestamps {} ns/tick, compute queue {}",
            d.max_storage_buffer_range,
            d.max_storage_buffer_range as f64 / (1u64 << 20) as f64,
            d.max_push_constants_size,
            d.max_compute_work_group_count,
            d.max_compute_work_group_invocations,
            d.subgroup_size,
            d.shader_float64,
            d.row_image_storage,
            d.robust_image_access,
            d.timestamp_period_ns,
            d.has_compute_queue
        );
    }
    Ok(())
}

fn main() {
    std::panic::set_hook(Box::new(|info| {
        eprintln!("eyerays: internal error (please report): {info}");
    }));
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Render(a) => render(a),
        Command::Info {
            scene,
            json,
            texture_placeholder,
        } => info(&scene, json, texture_placeholder),
        Command::Bench(a) => bench::run(a),
        Command::Stress(a) => stress::run(a),
        Command::Devices { json } => devices(json),
        Command::Diff {
            a,
            b,
            output,
            scale,
        } => diff(&a, &b, output.as_deref(), scale),
    };
    if let Err(e) = result {
        eprintln!("eyerays: error: {e:#}");
        std::process::exit(1);
    }
}
