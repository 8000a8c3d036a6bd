//! `eyerays bench`: timed renders, each checked first (CPU: sampled pixels bit-identical to the
//! other closest-hit query; Vulkan: against the CPU image); `eyerays bench matrix`: the report's
//! timing matrix (`matrix.rs`).

use std::time::Instant;

use anyhow::{bail, Result};
use clap::{Args, Subcommand};

use eyerays::accel::bvh::{BvhBuild, BvhPreset};
use eyerays::cpu::{self, RayTracer};
use eyerays::packed::PackedScene;
use eyerays::settings::{parse_size, Accel, RenderSettings};

use crate::args::{default_threads, Engine, GpuArgs, SceneArgs};
use crate::report::{
    print_json, BenchCheck, BenchRatio, BenchRecord, BenchRun, RunIdentity, Spread,
};

#[derive(Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct BenchArgs {
    #[command(subcommand)]
    matrix: Option<BenchCommand>,
    #[command(flatten)]
    one: OneSceneArgs,
}

#[derive(Subcommand)]
enum BenchCommand {
    /// The whole matrix (scenes × engines × accelerations × sizes, then speed against error and
    /// BVH presets); writes matrix.md/.csv/.json and SVG plots to --out.
    Matrix(super::matrix::MatrixArgs),
    /// The viewer's preview loop without a window: frame time and camera-move latency.
    #[cfg(feature = "viewer")]
    Preview(super::preview::PreviewArgs),
}

/// One scene's timed renders.
#[derive(Args)]
struct OneSceneArgs {
    #[command(flatten)]
    scene: SceneArgs,
    /// Image size WxH.
    #[arg(long, default_value = "1280x720", value_parser = parse_size)]
    size: (u32, u32),
    /// Thread counts to time, comma-separated (default: 1 and all cores).
    #[arg(long, value_delimiter = ',')]
    threads: Vec<usize>,
    /// Accelerations to time, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "bvh")]
    accel: Vec<Accel>,
    /// BVH build preset.
    #[arg(long, default_value = "fast")]
    bvh_preset: BvhPreset,
    /// Most triangles in a BVH leaf (the same image for any value).
    #[arg(long, default_value_t = eyerays::accel::bvh::MAX_LEAF, value_parser = clap::value_parser!(u32).range(1..=255))]
    bvh_max_leaf: u32,
    /// Untimed renders before timing.
    #[arg(long, default_value_t = 1)]
    warmup: usize,
    /// Timed renders; the median is reported.
    #[arg(long, default_value_t = 5)]
    repeats: usize,
    /// Timed BVH and mip builds, the median reported (default: as many as --repeats).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    build_repeats: Option<u32>,
    /// Pixels checked against the exhaustive reference (spread evenly over the image).
    #[arg(long, default_value_t = 256)]
    check_pixels: usize,
    /// Print JSON lines instead of a Markdown table.
    #[arg(long)]
    json: bool,
    /// Samples per pixel (a square: 1, 4, 9, 16, …), stratified.
    #[arg(long, default_value_t = 1)]
    spp: u32,
    /// Engines to time, comma-separated: cpu, vulkan.
    #[arg(long, value_delimiter = ',', default_value = "cpu")]
    engine: Vec<Engine>,
    /// Also time the CPU engine on the scene loaded without textures, each untextured render
    /// back to back with a textured one (the two swap order every other repeat), and print
    /// textured / untextured throughput as the median of those pairs (what textures cost,
    /// unmoved by a change in the machine's load).
    #[arg(long, conflicts_with = "no_textures")]
    against_untextured: bool,
    #[command(flatten)]
    gpu: GpuArgs,
}

pub fn run(args: BenchArgs) -> Result<()> {
    match args.matrix {
        Some(BenchCommand::Matrix(m)) => super::matrix::run(m),
        #[cfg(feature = "viewer")]
        Some(BenchCommand::Preview(p)) => super::preview::run(p),
        None => run_one(args.one),
    }
}

/// The stages before a render: the load (of it, the image decode), the mip chains and the BVH
/// build (medians of the builds).
#[derive(Clone, Copy)]
struct Stages {
    load: f64,
    decode: f64,
    mips: f64,
    build: f64,
}

/// Seconds to encode `image` as the PNG `render` would write (in memory, default display).
fn time_png_encode(image: &eyerays::image::RadianceImage) -> Result<f64> {
    let t = Instant::now();
    let png = image.png_bytes(&eyerays::image::Display::default())?;
    std::hint::black_box(png);
    Ok(t.elapsed().as_secs_f64())
}

fn run_one(args: OneSceneArgs) -> Result<()> {
    if args.repeats == 0 {
        bail!("--repeats must be at least 1");
    }
    if args.against_untextured && !want_cpu(&args) {
        bail!("--against-untextured times the CPU engine: add cpu to --engine");
    }
    let t0 = Instant::now();
    let (scene, camera) = args.scene.load_lit()?;
    let load_seconds = t0.elapsed().as_secs_f64();
    let (w, h) = args.size;

    // Build timing: median of the build repeats (the build is part of time to first image).
    let build_repeats = args.build_repeats.map_or(args.repeats, |n| n as usize);
    let bvh = BvhBuild {
        preset: args.bvh_preset,
        max_leaf: args.bvh_max_leaf,
    };
    let mut builds = Vec::new();
    let mut mips = Vec::new();
    let mut geom = None;
    for _ in 0..build_repeats {
        let g = PackedScene::new_filtered(&scene, bvh, args.scene.load.filter.into());
        builds.push(g.build_seconds);
        mips.push(g.textures.mip_seconds);
        geom = Some(g);
    }
    let geom = geom.expect("at least one build");
    let stages = Stages {
        load: load_seconds,
        decode: scene.decode_seconds,
        mips: Spread::of(&mips).expect("repeats ≥ 1").median,
        build: Spread::of(&builds).expect("repeats ≥ 1").median,
    };
    let triangles = scene.triangles.len();
    let nodes = geom.nodes.len();
    let mut rt = RayTracer::with_preset(args.bvh_preset);
    rt.set_geometry(geom);
    let geom = rt.geometry().expect("set");
    let frame = camera.frame(w, h);
    let untextured = if args.against_untextured {
        let mut load = args.scene.clone();
        load.load.no_textures = true;
        let (scene, _) = load.load_lit()?;
        let mut rt = RayTracer::with_preset(args.bvh_preset);
        rt.set_geometry(PackedScene::new(&scene, bvh));
        Some(rt)
    } else {
        None
    };

    let threads = if args.threads.is_empty() {
        let all = default_threads();
        if all > 1 {
            vec![1, all]
        } else {
            vec![1]
        }
    } else {
        args.threads.clone()
    };
    if !args.json {
        println!("scene: {} ({} triangles, BVH {} preset: {} nodes, build {:.3} s median of {}), load {:.3} s (decode {:.3} s), mip chains {:.3} s, {}x{}",
            scene.source.display(), triangles, args.bvh_preset.name(), nodes, stages.build, builds.len(), stages.load, stages.decode, stages.mips, w, h);
        println!();
        println!("| engine | accel | threads | render s (median) | min | max | Mrays/s | ray–tri tests/s | check |");
        println!("|---|---|---|---|---|---|---|---|---|");
    }
    let want_cpu = want_cpu(&args);
    let want_gpu = args.engine.contains(&Engine::Vulkan);
    let mut gpu = if want_gpu {
        Some(GpuBench::new(&args, geom)?)
    } else {
        None
    };
    for &accel in &args.accel {
        let all_settings: Vec<RenderSettings> = if want_cpu {
            threads
                .iter()
                .map(|&t| RenderSettings::new(w, h, t, accel).with_spp(args.spp))
                .collect()
        } else {
            vec![]
        };
        let mut gpu_run = match gpu.as_mut() {
            Some(g) => Some(g.prepare(&args, &rt, &camera, accel)?),
            None => None,
        };
        for settings in &all_settings {
            settings.validate()?;
            for _ in 0..args.warmup {
                rt.render(settings, &camera, None)?;
                if let Some(u) = &untextured {
                    u.render(settings, &camera, None)?;
                }
            }
        }
        // The engines and thread counts take turns within each repeat, so a change in the
        // machine's load hits all of them alike and the paired ratios below compare like with
        // like.
        let mut all_times = vec![Vec::new(); threads.len()];
        let mut images = vec![None; threads.len()];
        let mut untextured_times = vec![Vec::new(); threads.len()];
        let mut untextured_images = vec![None; threads.len()];
        for repeat in 0..args.repeats {
            if let (Some(g), Some(run)) = (gpu.as_mut(), gpu_run.as_mut()) {
                g.time_render(run, &camera)?;
            }
            for (k, settings) in all_settings.iter().enumerate() {
                // The textured and untextured renders swap places every other repeat, so
                // neither always follows the other.
                for untextured_turn in [repeat % 2 == 1, repeat % 2 == 0] {
                    let (rt, times, image) = match (&untextured, untextured_turn) {
                        (None, true) => continue,
                        (Some(u), true) => (u, &mut untextured_times[k], &mut untextured_images[k]),
                        (_, false) => (&rt, &mut all_times[k], &mut images[k]),
                    };
                    let s = Instant::now();
                    let img = rt.render(settings, &camera, None)?;
                    times.push(s.elapsed().as_secs_f64());
                    *image = Some(img);
                }
            }
        }
        if let (Some(g), Some(run)) = (gpu.as_ref(), gpu_run.as_mut()) {
            g.report(&args, run, &scene, stages)?;
        }
        if !want_cpu {
            continue;
        }
        for (k, (settings, image)) in all_settings.iter().zip(images).enumerate() {
            let t = threads[k];
            let times = &all_times[k];
            let settings = *settings;
            let image = image.expect("repeats >= 1");
            let (mismatches, checked) =
                check_pixels(geom, &frame, &settings, &image, args.check_pixels);
            let nonfinite = image.non_finite_count();
            let ok = mismatches == 0 && nonfinite == 0;
            let encode_seconds = time_png_encode(&image)?;
            let spread = Spread::of(times).expect("repeats ≥ 1, finite times");
            let (med, tmin, tmax) = (spread.median, spread.min, spread.max);
            let rays = settings.pixel_count() as f64 * settings.spp as f64;
            let tests = if accel == Accel::Array {
                rays * triangles as f64 / med
            } else {
                f64::NAN
            };
            if args.json {
                print_json(&BenchRecord::Run(BenchRun {
                    run: run_identity(&args, &scene, &settings, "cpu", (Some(t), None)),
                    load_seconds: stages.load,
                    decode_seconds: stages.decode,
                    mip_seconds: stages.mips,
                    build_seconds: stages.build,
                    upload_seconds: None,
                    compile_seconds: None,
                    render_seconds: spread,
                    encode_seconds,
                    gpu_seconds: None,
                    rays_per_second: ok.then_some(rays / med),
                    check: BenchCheck {
                        ok,
                        checked_pixels: Some(checked),
                        mismatches: Some(mismatches),
                        same_triangle_fraction: None,
                        relative_rmse: None,
                        non_finite: nonfinite,
                    },
                }))?;
            } else if ok {
                println!(
                    "| cpu | {} | {} | {:.4} | {:.4} | {:.4} | {:.2} | {} | {} px identical; PNG encode {:.3} s |",
                    accel.name(),
                    t,
                    med,
                    tmin,
                    tmax,
                    rays / med / 1e6,
                    if tests.is_nan() {
                        "–".to_string()
                    } else {
                        format!("{:.3e}", tests)
                    },
                    checked,
                    encode_seconds
                );
            } else {
                println!("| cpu | {} | {} | FAILED: {mismatches} of {checked} checked pixels differ, {nonfinite} non-finite | | | | | | |",
                    accel.name(), t);
            }
            if !ok {
                bail!("benchmark result disagrees with the reference");
            }
        }
        print_speedups(args.json, accel, &threads, &all_times)?;
        if let Some(u) = &untextured {
            let geom = u.geometry().expect("set");
            for (k, (settings, image)) in all_settings.iter().zip(untextured_images).enumerate() {
                let image = image.expect("repeats >= 1");
                let (mismatches, checked) =
                    check_pixels(geom, &frame, settings, &image, args.check_pixels);
                let nonfinite = image.non_finite_count();
                if mismatches != 0 || nonfinite != 0 {
                    bail!("the untextured benchmark result disagrees with the reference: {mismatches} of {checked} checked pixels differ, {nonfinite} non-finite");
                }
                let t = threads[k];
                // Equal work per render: throughput ratio = untextured time / textured time.
                let r = paired_ratio(
                    "textured_over_untextured_throughput",
                    accel,
                    t,
                    &untextured_times[k],
                    &all_times[k],
                );
                let s = if t == 1 { "" } else { "s" };
                print_ratio(
                    args.json,
                    r,
                    &format!("textured / untextured throughput on {t} thread{s} (untextured: {checked} px identical)"),
                )?;
            }
        }
        if let Some(run) = &gpu_run {
            print_engine_ratios(args.json, accel, &threads, &all_times, &run.times)?;
        }
    }
    Ok(())
}

/// Whether `args` time the CPU engine.
fn want_cpu(args: &OneSceneArgs) -> bool {
    args.engine.iter().any(|e| *e != Engine::Vulkan)
}

/// Sampled pixels of CPU render `image` against the other closest-hit query (exact equality):
/// `(mismatches, checked)` over about `count` pixels spread evenly over the image.
fn check_pixels(
    geom: &PackedScene,
    frame: &eyerays::camera::CameraFrame,
    settings: &RenderSettings,
    image: &eyerays::image::RadianceImage,
    count: usize,
) -> (usize, usize) {
    let other = match settings.accel {
        Accel::Array => Accel::Bvh,
        Accel::Bvh => Accel::Array,
    };
    let w = settings.width as usize;
    let n = (w * settings.height as usize).max(1);
    let step = (n / count.max(1)).max(1);
    let mut mismatches = 0;
    let mut checked = 0;
    for i in (0..n).step_by(step) {
        let (x, y) = ((i % w) as u32, (i / w) as u32);
        if cpu::trace_pixel(geom, frame, other, settings.spp_side(), x, y) != image.get(x, y) {
            mismatches += 1;
        }
        checked += 1;
    }
    (mismatches, checked)
}

/// The identity of a bench run: scene, image, engine, acceleration, threads or device.
fn run_identity(
    args: &OneSceneArgs,
    scene: &eyerays::scene::Scene,
    settings: &RenderSettings,
    engine: &'static str,
    (threads, device): (Option<usize>, Option<String>),
) -> RunIdentity {
    RunIdentity {
        scene: scene.source.display().to_string(),
        triangles: scene.triangles.len(),
        width: settings.width,
        height: settings.height,
        spp: settings.spp,
        engine,
        accel: settings.accel.name(),
        bvh_preset: args.bvh_preset.name(),
        threads,
        device,
    }
}

/// The paired ratio `num[i] / den[i]` of back-to-back runs: its median, min and max.
fn paired_ratio(
    ratio: &'static str,
    accel: Accel,
    threads: usize,
    num: &[f64],
    den: &[f64],
) -> BenchRatio {
    let ratios: Vec<f64> = num.iter().zip(den).map(|(a, b)| a / b).collect();
    let s = Spread::of(&ratios).expect("one ratio per repeat, of finite times");
    BenchRatio {
        ratio,
        accel: accel.name(),
        threads,
        median: s.median,
        min: s.min,
        max: s.max,
        pairs: ratios.len(),
    }
}

/// Prints a ratio as a JSON record or as a line of text after `what`.
fn print_ratio(json: bool, r: BenchRatio, what: &str) -> Result<()> {
    if json {
        return print_json(&BenchRecord::Ratio(r));
    }
    println!(
        "{what} ({}): {:.2}× (median of {} interleaved pairs; {:.2}–{:.2}×)",
        r.accel, r.median, r.pairs, r.min, r.max
    );
    Ok(())
}

/// Speed-up of each thread count over one thread: the median of the per-repeat ratios of
/// back-to-back renders (min and max beside it).
fn print_speedups(json: bool, accel: Accel, threads: &[usize], times: &[Vec<f64>]) -> Result<()> {
    let Some(one) = threads.iter().position(|&t| t == 1) else {
        return Ok(());
    };
    for (k, &t) in threads.iter().enumerate().filter(|&(_, &t)| t != 1) {
        let r = paired_ratio("speedup_over_1_thread", accel, t, &times[one], &times[k]);
        print_ratio(json, r, &format!("{t}-thread speed-up over 1 thread"))?;
    }
    Ok(())
}

/// Throughput of the Vulkan engine over the CPU engine at each thread count: the median of
/// the per-repeat ratios of back-to-back renders (min and max beside it).
fn print_engine_ratios(
    json: bool,
    accel: Accel,
    threads: &[usize],
    cpu_times: &[Vec<f64>],
    gpu_times: &[f64],
) -> Result<()> {
    for (k, &t) in threads.iter().enumerate() {
        // Equal work per render: throughput ratio = CPU time / GPU time.
        let r = paired_ratio(
            "vulkan_over_cpu_throughput",
            accel,
            t,
            &cpu_times[k],
            gpu_times,
        );
        let s = if t == 1 { "" } else { "s" };
        print_ratio(
            json,
            r,
            &format!("vulkan / cpu throughput on {t} thread{s}"),
        )?;
    }
    Ok(())
}

/// The Vulkan engine of a bench, with the scene uploaded.
struct GpuBench {
    gpu: eyerays::gpu::GpuEngine,
    device: String,
    upload: eyerays::gpu::UploadStats,
}

/// One acceleration's timed Vulkan renders, and what they are checked against.
struct GpuRun {
    settings: RenderSettings,
    reference: eyerays::image::RadianceImage,
    ref_ids: Vec<u32>,
    compile: f64,
    times: Vec<f64>,
    gpu_times: Vec<f64>,
    last: Option<eyerays::gpu::GpuRender>,
}

impl GpuBench {
    fn new(args: &OneSceneArgs, geom: &PackedScene) -> Result<GpuBench> {
        let mut gpu = eyerays::gpu::GpuEngine::new(&args.gpu.options())?;
        let upload = gpu.set_scene(geom)?;
        let device = gpu.device_info().name.clone();
        if !args.json {
            println!(
                "vulkan device: {device}; upload {:.4} s ({} bytes)",
                upload.upload_seconds, upload.bytes
            );
        }
        Ok(GpuBench {
            gpu,
            device,
            upload,
        })
    }

    /// The CPU reference image and hit ids, the pipeline compiled, the warm-up renders done.
    fn prepare(
        &mut self,
        args: &OneSceneArgs,
        rt: &RayTracer,
        camera: &eyerays::camera::Camera,
        accel: Accel,
    ) -> Result<GpuRun> {
        let geom = rt.geometry().expect("set");
        let (w, h) = args.size;
        let settings = RenderSettings::new(w, h, default_threads(), accel).with_spp(args.spp);
        let reference = rt.render(&settings.with_accel(Accel::Bvh), camera, None)?;
        let ref_ids = cpu::hit_ids(geom, &camera.frame(w, h), Accel::Bvh, settings.spp_side());
        let compile = self.gpu.prepare(accel)?;
        for _ in 0..args.warmup {
            self.gpu.render(&settings, camera)?;
        }
        Ok(GpuRun {
            settings,
            reference,
            ref_ids,
            compile,
            times: Vec::new(),
            gpu_times: Vec::new(),
            last: None,
        })
    }

    fn time_render(&mut self, run: &mut GpuRun, camera: &eyerays::camera::Camera) -> Result<()> {
        let s = Instant::now();
        let r = self.gpu.render(&run.settings, camera)?;
        run.times.push(s.elapsed().as_secs_f64());
        run.gpu_times.push(r.gpu_seconds.unwrap_or(f64::NAN));
        run.last = Some(r);
        Ok(())
    }

    /// Checks the last render against the CPU image (same triangle in ≥ 99.99 % of pixels,
    /// relative RMSE ≤ 1e-5) and prints the times only if it passes.
    fn report(
        &self,
        args: &OneSceneArgs,
        run: &mut GpuRun,
        scene: &eyerays::scene::Scene,
        stages: Stages,
    ) -> Result<()> {
        let triangles = scene.triangles.len();
        let (device, accel, compile) = (&self.device, run.settings.accel, run.compile);
        let r = run.last.as_ref().expect("repeats >= 1");
        let e =
            eyerays::metrics::compare(&r.image, Some((&r.hit_ids, &run.ref_ids)), &run.reference);
        let (same, rel_rmse, nonfinite) = (1.0 - e.hit_mismatch, e.rel_rmse, e.non_finite);
        let ok = same >= 0.9999 && rel_rmse <= 1e-5 && nonfinite == 0;
        let spread = Spread::of(&run.times).expect("repeats ≥ 1, finite times");
        let (med, tmin, tmax) = (spread.median, spread.min, spread.max);
        let gpu_seconds = Spread::of(&run.gpu_times);
        let rays = run.settings.pixel_count() as f64 * run.settings.spp as f64;
        let encode_seconds = time_png_encode(&r.image)?;
        if args.json {
            print_json(&BenchRecord::Run(BenchRun {
                run: run_identity(
                    args,
                    scene,
                    &run.settings,
                    "vulkan",
                    (None, Some(device.clone())),
                ),
                load_seconds: stages.load,
                decode_seconds: stages.decode,
                mip_seconds: stages.mips,
                build_seconds: stages.build,
                upload_seconds: Some(self.upload.upload_seconds),
                compile_seconds: Some(compile),
                render_seconds: spread,
                encode_seconds,
                gpu_seconds,
                rays_per_second: ok.then_some(rays / med),
                check: BenchCheck {
                    ok,
                    checked_pixels: None,
                    mismatches: None,
                    same_triangle_fraction: Some(same),
                    relative_rmse: Some(rel_rmse),
                    non_finite: nonfinite,
                },
            }))?;
        } else if ok {
            let tests = if accel == Accel::Array {
                format!("{:.3e}", rays * triangles as f64 / med)
            } else {
                "–".into()
            };
            println!("| vulkan | {} | {device} | {:.4} | {:.4} | {:.4} | {:.2} | {tests} | same triangle {:.4} %, rel. RMSE {:.1e}; GPU time {}; compile {:.2} s; PNG encode {:.3} s |",
                accel.name(), med, tmin, tmax, rays / med / 1e6, same * 100.0, rel_rmse,
                gpu_seconds.map_or("no timestamps".into(), |g| format!("{:.4} s", g.median)), compile, encode_seconds);
        } else {
            println!("| vulkan | {} | {device} | FAILED: same triangle {:.4} %, rel. RMSE {:.1e}, {nonfinite} non-finite | | | | | |",
                accel.name(), same * 100.0, rel_rmse);
        }
        if !ok {
            bail!("Vulkan result disagrees with the CPU reference");
        }
        Ok(())
    }
}
