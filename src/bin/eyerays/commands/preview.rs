//! `eyerays bench preview`: the viewer's preview loop without the window. Each frame goes
//! through the viewer's own render thread (`eyerays::viewer::worker`) while the camera orbits:
//! the frame time (request to image), and the latency of a camera move that arrives while a
//! frame is in flight (that frame is cancelled; the clock runs from the move to the new
//! camera's image). The first frame of each run is checked against `RayTracer::render`.

use std::sync::mpsc::{channel, Receiver};
use std::time::{Duration, Instant};

use anyhow::{bail, Result};
use clap::Args;
use serde::Serialize;

use eyerays::cpu::RayTracer;
use eyerays::settings::{parse_size, Accel, RenderSettings};
use eyerays::viewer::catalog::SceneSource;
use eyerays::viewer::navigation::ViewCamera;
use eyerays::viewer::worker::{self, EngineChoice, Job, RenderThread, Reply};

use crate::args::{default_threads, GpuArgs, LoadArgs};
use crate::report::{print_json, Spread};

#[derive(Args)]
pub struct PreviewArgs {
    /// Scenes (default: the built-in Cornell box).
    scenes: Vec<std::path::PathBuf>,
    /// Preview sizes WxH, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "320x200,640x400", value_parser = parse_size)]
    sizes: Vec<(u32, u32)>,
    /// Engines: cpu, vulkan.
    #[arg(long, value_delimiter = ',', default_value = "cpu")]
    engines: Vec<String>,
    /// CPU threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Frames timed per scene, engine and size.
    #[arg(long, default_value_t = 20)]
    frames: usize,
    /// Print JSON lines instead of a Markdown table.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    load: LoadArgs,
    #[command(flatten)]
    gpu: GpuArgs,
}

#[derive(Serialize)]
struct PreviewRecord {
    scene: String,
    triangles: usize,
    engine: String,
    threads: Option<usize>,
    width: u32,
    height: u32,
    /// Request to image, seconds, while the camera orbits.
    frame_seconds: Spread,
    /// A camera move during a frame in flight to the new camera's image, seconds.
    move_to_frame_seconds: Spread,
    frames_per_second: f64,
}

fn wait_frame(rx: &Receiver<Reply>, id: u64) -> Result<eyerays::viewer::worker::Frame> {
    loop {
        match rx.recv_timeout(Duration::from_secs(600))? {
            Reply::Preview(Ok(f)) if f.id == id => return Ok(f),
            Reply::Preview(Err((i, e))) if i == id => bail!("preview failed: {e}"),
            _ => {}
        }
    }
}

pub fn run(args: PreviewArgs) -> Result<()> {
    let threads = args.threads.unwrap_or_else(default_threads);
    let sources: Vec<SceneSource> = if args.scenes.is_empty() {
        vec![SceneSource::CornellBox]
    } else {
        args.scenes.iter().cloned().map(SceneSource::File).collect()
    };
    if !args.json {
        println!("| scene | engine | size | frame ms (median, min–max) | frames/s | move → frame ms (median, min–max) |");
        println!("|---|---|---|---|---|---|");
    }
    for source in &sources {
        // Loaded and built once per scene: the render thread of each engine gets a copy, and
        // the check renders from another.
        let prepared = worker::prepare(source, &args.load.options()).map_err(anyhow::Error::msg)?;
        let info = &prepared.info;
        let mut reference = RayTracer::new();
        reference.set_geometry(prepared.geom.clone());
        for engine in &args.engines {
            let choice = match engine.as_str() {
                "cpu" => EngineChoice::Cpu,
                "vulkan" => EngineChoice::Vulkan,
                e => bail!("unknown engine '{e}' (cpu or vulkan)"),
            };
            let (tx, rx) = channel();
            let thread = RenderThread::start(args.gpu.options(), tx, std::sync::Arc::new(|| {}));
            thread.set_scene(
                1,
                worker::Prepared {
                    info: info.clone(),
                    geom: prepared.geom.clone(),
                },
            );
            let start_cam = ViewCamera::from_camera(
                &info
                    .cameras
                    .first()
                    .copied()
                    .unwrap_or_else(|| eyerays::camera::Camera::framing(&info.bounds)),
            );
            let mut id = 0;
            for &(w, h) in &args.sizes {
                let settings = RenderSettings::new(w, h, threads, Accel::Bvh);
                let job = |camera: &ViewCamera, id: u64| {
                    Job::new(settings, camera.camera(), choice, info.background, id)
                };
                let mut cam = start_cam;
                // Check: the first frame is the library's image of that camera.
                id += 1;
                thread.preview(job(&cam, id));
                let first = wait_frame(&rx, id)?;
                let c = cam.camera();
                reference.relight(
                    &eyerays::scene::lights_or_headlight(&info.lights, c.eye, info.bounds.center()),
                    info.background,
                )?;
                let expected = reference.render(&settings, &c, None)?;
                let worst = first
                    .image
                    .pixels
                    .iter()
                    .zip(&expected.pixels)
                    .map(|(a, b)| (*a - *b).abs().max_element())
                    .fold(0f32, f32::max);
                let tolerance = if choice == EngineChoice::Cpu {
                    0.0
                } else {
                    1e-4
                };
                if worst > tolerance {
                    bail!(
                        "{}: the preview differs from RayTracer::render by {worst}",
                        source.label()
                    );
                }
                // Small turns to and fro: every frame sees about the start camera's view.
                let mut sway = 2.0;
                let mut turn = |cam: &mut ViewCamera| {
                    cam.orbit(sway, 0.0);
                    sway = -sway;
                };
                let mut frames = Vec::new();
                for _ in 0..args.frames {
                    turn(&mut cam);
                    id += 1;
                    let t = Instant::now();
                    thread.preview(job(&cam, id));
                    wait_frame(&rx, id)?;
                    frames.push(t.elapsed().as_secs_f64());
                }
                let frame = Spread::of(&frames).expect("frames were timed");
                let mut moves = Vec::new();
                for _ in 0..args.frames {
                    turn(&mut cam);
                    id += 1;
                    thread.preview(job(&cam, id));
                    // The move comes halfway through that frame.
                    std::thread::sleep(Duration::from_secs_f64(frame.median * 0.5));
                    turn(&mut cam);
                    id += 1;
                    let t = Instant::now();
                    thread.preview(job(&cam, id));
                    wait_frame(&rx, id)?;
                    moves.push(t.elapsed().as_secs_f64());
                }
                let moved = Spread::of(&moves).expect("moves were timed");
                let rec = PreviewRecord {
                    scene: source.label(),
                    triangles: info.triangles,
                    engine: first.engine_label.clone(),
                    threads: (choice == EngineChoice::Cpu).then_some(threads),
                    width: w,
                    height: h,
                    frames_per_second: 1.0 / frame.median,
                    frame_seconds: frame,
                    move_to_frame_seconds: moved,
                };
                if args.json {
                    print_json(&rec)?;
                } else {
                    let ms = |s: &Spread| {
                        format!(
                            "{:.1} ({:.1}–{:.1})",
                            s.median * 1e3,
                            s.min * 1e3,
                            s.max * 1e3
                        )
                    };
                    let eng = match rec.threads {
                        Some(t) => format!("cpu, {t} threads"),
                        None => rec.engine.clone(),
                    };
                    println!(
                        "| {} | {eng} | {w}×{h} | {} | {:.1} | {} |",
                        rec.scene,
                        ms(&rec.frame_seconds),
                        rec.frames_per_second,
                        ms(&rec.move_to_frame_seconds)
                    );
                }
            }
        }
    }
    Ok(())
}
