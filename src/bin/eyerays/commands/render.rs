//! `eyerays render`: one image of a scene, on the CPU, Vulkan or the f64 reference.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use clap::Args;
use glam::Vec3;

use eyerays::accel::bvh::{BvhBuild, BvhPreset};
use eyerays::camera::Camera;
use eyerays::cpu::RayTracer;
use eyerays::image::{Display, OutputFormat, RadianceImage, ToneMap};
use eyerays::packed::PackedScene;
use eyerays::scene::Scene;
use eyerays::settings::{parse_size, Accel, Region, RenderSettings};
use eyerays::tiles::{fnv1a64, Identity};

use crate::args::{default_threads, parse_pixel, Engine, GpuArgs, SceneArgs};
use crate::progress::Progress;
use crate::report::{peak_memory_bytes, print_json, RenderReport, RunIdentity, SceneBytes};

#[derive(Args)]
pub struct RenderArgs {
    #[command(flatten)]
    scene: SceneArgs,
    /// Output file, .png or .exr (default eyerays.png; with --pixel nothing is written unless given).
    #[arg(short, long)]
    output: Option<PathBuf>,
    /// Image size WxH; the course sizes are 256x128, 320x200, 640x400, 1280x720.
    #[arg(long, default_value = "640x400", value_parser = parse_size)]
    size: (u32, u32),
    /// CPU worker threads for every stage of the render: decoding, BVH build, tracing and
    /// encoding (1 = single-threaded; default: all cores; lavapipe sizes its own).
    #[arg(long)]
    threads: Option<usize>,
    /// Closest-hit acceleration.
    #[arg(long, default_value = "bvh")]
    accel: Accel,
    /// BVH build preset: fastest, very-fast, fast, medium, slow.
    #[arg(long, default_value = "fast")]
    bvh_preset: BvhPreset,
    /// Most triangles in a BVH leaf (the same image for any value).
    #[arg(long, default_value_t = eyerays::accel::bvh::MAX_LEAF, value_parser = clap::value_parser!(u32).range(1..=255))]
    bvh_max_leaf: u32,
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
    /// Exposure of 8-bit outputs in stops: radiance × 2^EV (EXR stays linear).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    exposure: f32,
    /// Tone curve of 8-bit outputs.
    #[arg(long, value_enum, default_value = "clamp")]
    tonemap: ToneMapArg,
    /// Cull back faces of single-sided materials (glTF doubleSided false): rays pass through
    /// them from behind. Default: every triangle is two-sided.
    #[arg(long)]
    cull_backfaces: bool,
    #[command(flatten)]
    farm: FarmArgs,
    /// Rendering engine.
    #[arg(long, value_enum, default_value = "cpu")]
    engine: Engine,
    #[command(flatten)]
    gpu: GpuArgs,
}

/// `--tonemap`.
#[derive(Clone, Copy, clap::ValueEnum)]
enum ToneMapArg {
    /// Clamp to [0, 1].
    Clamp,
    /// x / (1 + x) (Reinhard et al. 2002).
    Reinhard,
    /// The ACES fit of Narkowicz 2015.
    Aces,
}

/// Parts of a frame and frames of an orbit, for renders split over jobs (README, "Farms").
#[derive(Args)]
struct FarmArgs {
    /// Trace only pixels [x0, x1) × [y0, y1), written as an EXR tile of the full frame.
    #[arg(long, value_parser = parse_region, conflicts_with = "tile")]
    region: Option<Region>,
    /// Tile I of N equal horizontal bands (rows ⌊I·H/N⌋ .. ⌊(I+1)·H/N⌋), written as an EXR tile.
    #[arg(long, value_parser = parse_tile)]
    tile: Option<(u32, u32)>,
    /// Orbit the camera around its target in N frames about the up axis (with --frame).
    #[arg(long, requires = "frame")]
    turntable: Option<u32>,
    /// Frame K (0-based) of --turntable N.
    #[arg(long, requires = "turntable")]
    frame: Option<u32>,
    /// Leave an output that is already a complete EXR of this same render (and region) alone.
    #[arg(long)]
    skip_existing: bool,
}

fn parse_region(s: &str) -> std::result::Result<Region, String> {
    let v: Vec<u32> = s
        .split(',')
        .map(|c| {
            c.trim()
                .parse()
                .map_err(|_| format!("'{c}' is not a pixel coordinate"))
        })
        .collect::<std::result::Result<_, _>>()?;
    match v[..] {
        [x0, y0, x1, y1] => Ok(Region { x0, y0, x1, y1 }),
        _ => Err("a region is x0,y0,x1,y1".into()),
    }
}

fn parse_tile(s: &str) -> std::result::Result<(u32, u32), String> {
    let (i, n) = s.split_once('/').ok_or("a tile is I/N (e.g. 3/16)")?;
    let p = |t: &str| {
        t.trim()
            .parse::<u32>()
            .map_err(|_| format!("bad tile '{s}'"))
    };
    Ok((p(i)?, p(n)?))
}

/// What identifies this render in an EXR's attributes (tiles of one render share it).
fn identity(
    args: &RenderArgs,
    scene: &Scene,
    camera: &Camera,
    engine: &str,
    device: Option<String>,
) -> Result<Identity> {
    let file = match &args.scene.scene {
        Some(p) => {
            let bytes = std::fs::read(p).map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?;
            format!("{} fnv1a64:{}", p.display(), fnv1a64(&bytes))
        }
        None => "built-in Cornell box".into(),
    };
    let lights: Vec<String> = scene.lights.iter().map(|l| format!("{l:?}")).collect();
    Ok(Identity::default()
        .with("scene", file)
        .with(
            "camera",
            format!(
                "eye {:?} target {:?} up {:?} vfov {} ortho {:?}",
                camera.eye.to_array(),
                camera.target.to_array(),
                camera.up.to_array(),
                camera.vfov,
                camera.ortho_half_height
            ),
        )
        .with("size", format!("{}x{}", args.size.0, args.size.1))
        .with("spp", args.spp)
        .with("engine", engine)
        // Devices may round differently: Vulkan tiles join only with the same device's.
        .with("device", device.unwrap_or_else(|| "-".into()))
        .with("accel", args.accel.name())
        .with("cull_backfaces", args.cull_backfaces)
        .with("lights", lights.join("; "))
        .with("background", format!("{:?}", scene.background.to_array()))
        .with(
            "textures",
            match (
                args.scene.load.no_textures,
                args.scene.load.texture_placeholder,
            ) {
                (true, _) => "off",
                (false, true) => "placeholder",
                (false, false) => "on",
            },
        )
        .with("version", env!("CARGO_PKG_VERSION")))
}

/// The turntable camera: `camera` turned by 2π·k/n about the axis through its target along up.
fn turntable(camera: Camera, k: u32, n: u32) -> Result<Camera> {
    if n == 0 || k >= n {
        bail!("--frame {k} of --turntable {n}: need 0 ≤ K < N");
    }
    let angle = std::f32::consts::TAU * k as f32 / n as f32;
    let rot = glam::Quat::from_axis_angle(camera.up.normalize(), angle);
    Ok(Camera {
        eye: camera.target + rot * (camera.eye - camera.target),
        ..camera
    })
}

/// What the engine part of a render measured beyond the image.
#[derive(Default)]
struct EngineFigures {
    device: Option<String>,
    upload_seconds: Option<f64>,
    upload_bytes: Option<u64>,
    compile_seconds: Option<f64>,
    gpu_seconds: Option<f64>,
    submissions: Option<u32>,
    validation_messages: Option<usize>,
}

pub fn run(args: RenderArgs) -> Result<()> {
    let t0 = Instant::now();
    // A farm job given N cores keeps to them: every parallel stage runs on rayon's global pool.
    if let Some(n) = args.threads.filter(|&n| n > 0) {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global()
            .context("setting up the worker threads")?;
    }
    let (mut scene, camera) = args.scene.load_lit()?;
    let camera = match (args.farm.turntable, args.farm.frame) {
        (Some(n), Some(k)) => turntable(camera, k, n)?,
        _ => camera,
    };
    let load_seconds = t0.elapsed().as_secs_f64();
    let (width, height) = args.size;
    let threads = args.threads.unwrap_or_else(default_threads);
    let mut settings = RenderSettings::new(width, height, threads, args.accel).with_spp(args.spp);
    let region = match (args.farm.region, args.farm.tile) {
        (Some(r), _) => Some(r),
        (None, Some((i, n))) => Some(Region::band(i, n, width, height)?),
        (None, None) => None,
    };
    if let Some(r) = region {
        if args.pixel.is_some() || args.reference {
            bail!("--region and --tile render with an engine, without --pixel or --reference");
        }
        settings = settings.with_region(r);
    }
    settings.validate()?;
    let output = match (&args.output, args.pixel) {
        (Some(o), _) => Some(o.clone()),
        (None, None) => Some(PathBuf::from("eyerays.png")),
        (None, Some(_)) => None,
    };
    if let Some(o) = &output {
        check_output_path(o)?;
        if region.is_some() && OutputFormat::from_path(o)? != OutputFormat::Exr {
            bail!(
                "{}: a region or tile is written as an EXR tile of the full frame (use .exr; `eyerays merge` joins tiles)",
                o.display()
            );
        }
    }
    if !args.exposure.is_finite() {
        bail!("--exposure must be a finite number of stops");
    }
    let display = Display {
        exposure: args.exposure,
        tonemap: match args.tonemap {
            ToneMapArg::Clamp => ToneMap::Clamp,
            ToneMapArg::Reinhard => ToneMap::Reinhard,
            ToneMapArg::Aces => ToneMap::AcesFitted,
        },
    };
    if args.reference && (args.engine != Engine::Cpu || args.pixel.is_some()) {
        bail!("--reference renders on the CPU, without --pixel");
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
    let engine = match (args.reference, gpu.is_some()) {
        (true, _) => "reference-f64",
        (false, true) => "vulkan",
        (false, false) => "cpu",
    };
    let device = gpu
        .as_ref()
        .map(|g| format!("{} ({})", g.device_info().name, g.device_info().driver));
    let id = identity(&args, &scene, &camera, engine, device)?;
    if let (true, Some(o)) = (args.farm.skip_existing, &output) {
        if let Ok(t) = eyerays::tiles::read_exr(o) {
            if t.identity == id && t.region == settings.region() && t.frame == (width, height) {
                eprintln!(
                    "eyerays: {} is already this render's tile; skipped",
                    o.display()
                );
                return Ok(());
            }
        }
    }
    let mut geom = PackedScene::new_taking_images(
        &mut scene,
        BvhBuild {
            preset: args.bvh_preset,
            max_leaf: args.bvh_max_leaf,
        },
        args.scene.load.filter.into(),
    );
    if args.cull_backfaces {
        geom = geom.with_backface_culling(&scene);
    }
    let (build_seconds, mip_seconds) = (geom.build_seconds, geom.textures.mip_seconds);
    let scene_bytes = SceneBytes::of(&geom);
    let mut fig = EngineFigures::default();
    let t1;
    let image: RadianceImage;
    if args.reference {
        t1 = Instant::now();
        let r =
            eyerays::reference::render(&geom, &camera, width, height, settings.spp_side(), threads);
        image = r.image;
    } else if let Some(g) = gpu.as_mut() {
        let (up, compile_seconds) = g.set_scene_prepared(&geom, settings.accel)?;
        fig.compile_seconds = Some(compile_seconds);
        t1 = Instant::now();
        let r = g.render(&settings, &camera)?;
        image = r.image;
        fig.device = Some(g.device_info().name.clone());
        fig.upload_seconds = Some(up.upload_seconds);
        fig.upload_bytes = Some(up.bytes);
        fig.gpu_seconds = r.gpu_seconds;
        fig.submissions = Some(r.submissions);
        let msgs = g.validation_messages();
        if g.validation_enabled() {
            fig.validation_messages = Some(msgs.len());
        }
        for m in &msgs {
            eprintln!("eyerays: validation: {m}");
        }
    } else {
        let mut rt = RayTracer::with_preset(args.bvh_preset);
        rt.set_geometry(geom);
        if let Some((x, y)) = args.pixel {
            let trace = rt.debug_pixel(&settings, &camera, x, y)?;
            print!("{}", trace.describe(&scene.lights));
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
    let render_seconds = t1.elapsed().as_secs_f64();
    let pixels = if args.pixel.is_some() {
        1
    } else {
        settings.pixel_count()
    };
    let rays_per_second = (settings.spp as u64 * pixels) as f64 / render_seconds.max(1e-12);
    let t_write = Instant::now();
    if let Some(o) = &output {
        match OutputFormat::from_path(o)? {
            OutputFormat::Exr => {
                eyerays::tiles::write_exr(o, &image, settings.region(), (width, height), &id)?
            }
            OutputFormat::Png => image.save_with(o, &display)?,
        }
    }
    let write_seconds = t_write.elapsed().as_secs_f64();
    if args.json {
        print_json(&RenderReport {
            run: RunIdentity {
                scene: scene.source.display().to_string(),
                triangles: scene.triangles.len(),
                width,
                height,
                spp: settings.spp,
                engine,
                accel: settings.accel.name(),
                bvh_preset: args.bvh_preset.name(),
                threads: (engine != "vulkan").then_some(threads),
                device: fig.device,
            },
            load_seconds,
            decode_seconds: scene.decode_seconds,
            mip_seconds,
            build_seconds,
            upload_seconds: fig.upload_seconds,
            upload_bytes: fig.upload_bytes,
            compile_seconds: fig.compile_seconds,
            render_seconds,
            gpu_seconds: fig.gpu_seconds,
            submissions: fig.submissions,
            write_seconds,
            time_to_image_seconds: t0.elapsed().as_secs_f64(),
            rays_per_second,
            non_finite_pixels: image.non_finite_count(),
            zero_pixels: image.pixels.iter().filter(|p| **p == Vec3::ZERO).count(),
            background_pixels: image
                .pixels
                .iter()
                .filter(|p| **p == scene.background)
                .count(),
            peak_memory_bytes: peak_memory_bytes(),
            scene_bytes,
            output: output.as_ref().map(|o| o.display().to_string()),
            validation_messages: fig.validation_messages,
        })?;
    } else if let Some(o) = &output {
        let on = match &fig.device {
            Some(d) => d.clone(),
            None => format!("{threads} thread(s)"),
        };
        eprintln!(
            "eyerays: {width}x{height} {} triangles, {engine} {} {on}: render {render_seconds:.3} s ({:.2} Mrays/s) -> {}",
            scene.triangles.len(),
            settings.accel.name(),
            rays_per_second / 1e6,
            o.display()
        );
    }
    Ok(())
}

/// Fails early (before any work) when the output cannot be written.
fn check_output_path(o: &Path) -> Result<()> {
    OutputFormat::from_path(o)?;
    let dir = o
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    if !dir.is_dir() {
        bail!("{}: output directory does not exist", o.display());
    }
    Ok(())
}
