//! `eyerays bench matrix`: the timing matrix (scenes × engines × accelerations × resolutions)
//! and the speed-against-error runs, each result checked before it is timed; writes Markdown,
//! CSV, JSON and SVG plots (docs/report.md shows them).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};

use crate::args::{default_threads, GpuArgs, LoadArgs};
use crate::plot::{self, Point};
use crate::report::{peak_memory_bytes, Spread};
use eyerays::accel::bvh::BvhPreset;
use eyerays::cpu::RayTracer;
use eyerays::gpu::GpuEngine;
use eyerays::image::RadianceImage;
use eyerays::metrics::{compare, ErrorStats};
use eyerays::packed::PackedScene;
use eyerays::reference;
use eyerays::scene::{LoadOptions, Scene};
use eyerays::settings::{parse_size, Accel, RenderSettings};
use eyerays::texture::TextureFilter;

/// The scenes of the matrix: name and file (None: the built-in Cornell box).
pub const SCENES: [(&str, Option<&str>); 4] = [
    ("cornell-box", None),
    ("sponza", Some("scenes/sponza.toml")),
    ("crytek-sponza", Some("scenes/crytek-sponza.toml")),
    ("texture-showcase", Some("scenes/texture-showcase.gltf")),
];

/// The exhaustive loop runs only on scenes of at most this many triangles (the Sponzas would
/// take minutes per image).
pub const ARRAY_MAX_TRIANGLES: usize = 1000;

#[derive(clap::Args)]
pub struct MatrixArgs {
    /// Output folder.
    #[arg(long, default_value = "docs/bench")]
    out: PathBuf,
    /// Image sizes.
    #[arg(long, value_delimiter = ',', value_parser = parse_size, default_value = "256x128,320x200,640x400,1280x720")]
    sizes: Vec<(u32, u32)>,
    /// Size of the speed-against-error runs.
    #[arg(long, value_parser = parse_size, default_value = "320x200")]
    error_size: (u32, u32),
    /// Timed runs per configuration; the median is reported.
    #[arg(long, default_value_t = 5)]
    repeats: usize,
    /// Untimed runs before timing.
    #[arg(long, default_value_t = 1)]
    warmup: usize,
    /// Leave the Vulkan engine out.
    #[arg(long)]
    no_vulkan: bool,
    /// A line put first in matrix.md (ci/figures.sh: the commit, the machine and the date).
    #[arg(long)]
    stamp: Option<String>,
    #[command(flatten)]
    gpu: GpuArgs,
    #[command(flatten)]
    load: LoadArgs,
}

#[derive(Clone, Debug, serde::Serialize)]
struct Row {
    scene: String,
    triangles: usize,
    width: u32,
    height: u32,
    engine: String,
    accel: &'static str,
    threads: Option<usize>,
    load_s: f64,
    load_min_max_s: (f64, f64),
    build_s: f64,
    build_min_max_s: (f64, f64),
    upload_s: Option<f64>,
    upload_min_max_s: Option<(f64, f64)>,
    render_s: f64,
    render_min_s: f64,
    render_max_s: f64,
    time_to_image_s: f64,
    mrays_per_s: f64,
    peak_rss_mib: Option<f64>,
    rel_rmse: f64,
    max_abs: f64,
    hit_mismatch: f64,
    non_finite: usize,
    check: String,
}

#[derive(Clone, Debug, serde::Serialize)]
struct ErrorPoint {
    scene: String,
    engine: String,
    spp: u32,
    filter: &'static str,
    render_s: f64,
    rel_rmse: f64,
    pareto: bool,
}

/// matrix.csv's columns: the scalar fields of [`Row`] by their JSON names (empty where a row
/// has no figure), so the CSV and matrix.json cannot drift apart.
const CSV_COLUMNS: [&str; 20] = [
    "scene",
    "width",
    "height",
    "engine",
    "accel",
    "threads",
    "load_s",
    "build_s",
    "upload_s",
    "render_s",
    "render_min_s",
    "render_max_s",
    "time_to_image_s",
    "mrays_per_s",
    "peak_rss_mib",
    "rel_rmse",
    "max_abs",
    "hit_mismatch",
    "non_finite",
    "check",
];

/// (median, min, max) of repeated timings (at least one, all finite).
fn stats(v: Vec<f64>) -> (f64, f64, f64) {
    let s = Spread::of(&v).expect("repeats ≥ 1, finite times");
    (s.median, s.min, s.max)
}

fn timed<T>(repeats: usize, mut f: impl FnMut() -> Result<T>) -> Result<(Vec<f64>, T)> {
    let mut times = Vec::new();
    let mut last = None;
    for _ in 0..repeats.max(1) {
        let t = Instant::now();
        last = Some(f()?);
        times.push(t.elapsed().as_secs_f64());
    }
    Ok((times, last.expect("repeats >= 1")))
}

/// Resets the kernel's peak-RSS counter (Linux), so each configuration reports its own peak.
fn reset_peak() -> bool {
    std::fs::write("/proc/self/clear_refs", "5").is_ok()
}

fn load(file: Option<&str>, options: &LoadOptions) -> Result<Scene> {
    Ok(match file {
        None => Scene::cornell_box(),
        Some(f) => Scene::load_with(Path::new(f), options)
            .with_context(|| format!("matrix scene {f} (run from the repository root)"))?,
    })
}

pub fn run(o: MatrixArgs) -> Result<()> {
    if o.repeats == 0 || o.sizes.is_empty() {
        bail!("bench matrix needs --repeats of at least 1 and at least one size");
    }
    std::fs::create_dir_all(&o.out).with_context(|| format!("creating {}", o.out.display()))?;
    let all = default_threads();
    let mut gpu = match o.no_vulkan {
        false => Some(GpuEngine::new(&o.gpu.options())?),
        true => None,
    };
    let device = gpu.as_ref().map(|g| g.device_info().name.clone());
    let mut rows: Vec<Row> = Vec::new();
    let mut points: Vec<ErrorPoint> = Vec::new();
    let mut presets = String::new();
    for (name, file) in SCENES {
        let (load_t, scene) = timed(o.repeats, || load(file, &o.load.options()))?;
        let (load_s, load_min, load_max) = stats(load_t);
        let (build_t, geom) = timed(o.repeats, || Ok(PackedScene::new(&scene, BvhPreset::Fast)))?;
        let (build_s, build_min, build_max) = stats(build_t);
        let cam = scene.camera(None)?;
        let tris = scene.triangles.len();
        let mut cpu = RayTracer::new();
        cpu.set_geometry(geom.clone());
        let upload_s = match gpu.as_mut() {
            Some(g) => Some(stats(timed(o.repeats, || Ok(g.set_scene(&geom)?))?.0)),
            None => None,
        };
        eprintln!("matrix: {name} ({tris} triangles)");
        for &(w, h) in &o.sizes {
            let base = RenderSettings::new(w, h, 1, Accel::Bvh);
            let reference_f32 = cpu.render(&base, &cam, None)?;
            let ids = eyerays::cpu::hit_ids(&geom, &cam.frame(w, h), Accel::Bvh, 1);
            let truth = reference::render(&geom, &cam, w, h, 1, all);
            let accels: &[Accel] = if tris <= ARRAY_MAX_TRIANGLES {
                &[Accel::Bvh, Accel::Array]
            } else {
                &[Accel::Bvh]
            };
            for &accel in accels {
                for engine in ["cpu-1", "cpu-all", "vulkan"] {
                    let threads = match engine {
                        "cpu-1" => 1,
                        _ => all,
                    };
                    let s = RenderSettings::new(w, h, threads, accel);
                    let render =
                        |g: &mut Option<GpuEngine>| -> Result<(RadianceImage, Option<Vec<u32>>)> {
                            Ok(match engine {
                                "vulkan" => {
                                    let r = g.as_mut().expect("gpu").render(&s, &cam)?;
                                    (r.image, Some(r.hit_ids))
                                }
                                _ => (cpu.render(&s, &cam, None)?, None),
                            })
                        };
                    if engine == "vulkan" && gpu.is_none() {
                        continue;
                    }
                    // Check first; a result that disagrees is reported and not timed.
                    let (img, gids) = render(&mut gpu)?;
                    let vs_cpu = compare(
                        &img,
                        gids.as_deref().map(|g| (g, ids.as_slice())),
                        &reference_f32,
                    );
                    let ok = match engine {
                        "vulkan" => {
                            vs_cpu.hit_mismatch <= 1e-4
                                && vs_cpu.rel_rmse <= 1e-5
                                && vs_cpu.non_finite == 0
                        }
                        _ => img == reference_f32,
                    };
                    let err: ErrorStats = compare(
                        &img,
                        Some((gids.as_deref().unwrap_or(&ids), &truth.hit_ids)),
                        &truth.image,
                    );
                    let mut row = Row {
                        scene: name.into(),
                        triangles: tris,
                        width: w,
                        height: h,
                        engine: if engine == "vulkan" {
                            format!("vulkan ({})", device.clone().unwrap_or_default())
                        } else {
                            engine.into()
                        },
                        accel: accel.name(),
                        threads: (engine != "vulkan").then_some(threads),
                        load_s,
                        load_min_max_s: (load_min, load_max),
                        build_s,
                        build_min_max_s: (build_min, build_max),
                        upload_s: if engine == "vulkan" {
                            upload_s.map(|u| u.0)
                        } else {
                            None
                        },
                        upload_min_max_s: if engine == "vulkan" {
                            upload_s.map(|u| (u.1, u.2))
                        } else {
                            None
                        },
                        render_s: f64::NAN,
                        render_min_s: f64::NAN,
                        render_max_s: f64::NAN,
                        time_to_image_s: f64::NAN,
                        mrays_per_s: f64::NAN,
                        peak_rss_mib: None,
                        rel_rmse: err.rel_rmse,
                        max_abs: err.max_abs,
                        hit_mismatch: err.hit_mismatch,
                        non_finite: err.non_finite,
                        check: if ok {
                            "ok".into()
                        } else {
                            format!("FAILED vs CPU: {vs_cpu:?}")
                        },
                    };
                    if ok {
                        for _ in 0..o.warmup {
                            render(&mut gpu)?;
                        }
                        let peak = reset_peak();
                        let (t, _) = timed(o.repeats, || render(&mut gpu))?;
                        let (med, min, max) = stats(t);
                        row.render_s = med;
                        row.render_min_s = min;
                        row.render_max_s = max;
                        row.time_to_image_s = load_s + build_s + row.upload_s.unwrap_or(0.0) + med;
                        row.mrays_per_s = (w as f64 * h as f64) / med / 1e6;
                        row.peak_rss_mib = if peak {
                            peak_memory_bytes().map(|b| b as f64 / (1 << 20) as f64)
                        } else {
                            None
                        };
                    }
                    rows.push(row);
                }
            }
        }
        // Speed against error: samples per pixel × texture filter, against a 64-spp f64 reference.
        let (w, h) = o.error_size;
        let textured = geom.textured();
        let filters: &[(TextureFilter, &str)] = if textured {
            &[
                (TextureFilter::Nearest, "nearest"),
                (TextureFilter::Bilinear, "bilinear"),
                (TextureFilter::Trilinear, "trilinear"),
            ]
        } else {
            &[(TextureFilter::Trilinear, "untextured")]
        };
        // The truth reads every texture at full resolution (level 0) as the file's samplers say.
        let truth = reference::render(&geom, &cam, w, h, 8, all).image;
        for &(filter, fname) in filters {
            let g2 = match filter {
                TextureFilter::Trilinear => geom.clone(),
                f => PackedScene::new_filtered(&scene, BvhPreset::Fast, f),
            };
            let mut c2 = RayTracer::new();
            c2.set_geometry(g2.clone());
            if let Some(g) = gpu.as_mut() {
                g.set_scene(&g2)?;
            }
            for spp in [1u32, 4, 16] {
                let s = RenderSettings::new(w, h, all, Accel::Bvh).with_spp(spp);
                let (t, img) = timed(o.repeats, || Ok(c2.render(&s, &cam, None)?))?;
                points.push(ErrorPoint {
                    scene: name.into(),
                    engine: "cpu-all".into(),
                    spp,
                    filter: fname,
                    render_s: stats(t).0,
                    rel_rmse: compare(&img, None, &truth).rel_rmse,
                    pareto: false,
                });
                if let Some(g) = gpu.as_mut() {
                    let gi = g.render(&s, &cam)?.image;
                    if compare(&gi, None, &img).rel_rmse > 1e-5 {
                        bail!("{name}: Vulkan disagrees with the CPU at {spp} spp");
                    }
                    let (t, gi) = timed(o.repeats, || Ok(g.render(&s, &cam)?.image))?;
                    points.push(ErrorPoint {
                        scene: name.into(),
                        engine: "vulkan".into(),
                        spp,
                        filter: fname,
                        render_s: stats(t).0,
                        rel_rmse: compare(&gi, None, &truth).rel_rmse,
                        pareto: false,
                    });
                }
            }
        }
        // BVH presets: build time against render time (CPU, all threads, largest size).
        let &(w, h) = o.sizes.last().expect("at least one size");
        let _ = writeln!(presets, "\n**{name}** ({tris} triangles, {w}×{h}, cpu {all} threads)\n\n| preset | build s | render s | nodes |\n|---|---|---|---|");
        for p in BvhPreset::ALL {
            let (bt, g) = timed(o.repeats, || Ok(PackedScene::new(&scene, p)))?;
            let mut c = RayTracer::with_preset(p);
            let nodes = g.nodes.len();
            c.set_geometry(g);
            let s = RenderSettings::new(w, h, all, Accel::Bvh);
            let (rt, _) = timed(o.repeats, || Ok(c.render(&s, &cam, None)?))?;
            let _ = writeln!(
                presets,
                "| {} | {:.4} | {:.4} | {nodes} |",
                p.name(),
                stats(bt).0,
                stats(rt).0
            );
        }
    }
    write_outputs(&o, &rows, &mut points, &presets, device.as_deref())
}

fn write_outputs(
    o: &MatrixArgs,
    rows: &[Row],
    points: &mut [ErrorPoint],
    presets: &str,
    device: Option<&str>,
) -> Result<()> {
    // Pareto per scene (time and error both smaller is better).
    for (name, _) in SCENES {
        let idx: Vec<usize> = (0..points.len())
            .filter(|&i| points[i].scene == name)
            .collect();
        let mut pts: Vec<Point> = idx
            .iter()
            .map(|&i| Point {
                x: points[i].render_s,
                y: points[i].rel_rmse,
                label: String::new(),
                series: 0,
                pareto: false,
            })
            .collect();
        plot::mark_pareto(&mut pts);
        for (k, &i) in idx.iter().enumerate() {
            points[i].pareto = pts[k].pareto;
        }
    }
    let f = |v: f64| {
        if v.is_finite() {
            format!("{v:.4}")
        } else {
            "–".into()
        }
    };
    let mut md = String::new();
    if let Some(s) = &o.stamp {
        let _ = writeln!(md, "{s}\n");
    }
    let _ = writeln!(md, "Machine: {} CPU threads; Vulkan device: {}. Times are medians of {} runs after {} warm-up (min–max beside the render time). Every row was checked first: CPU images bit-identical to the single-thread BVH image, Vulkan within 0.01 % of pixels on another triangle and 1e-5 relative RMSE; a failed check is reported and not timed. Error columns compare with the f64 reference at the same size (1 sample per pixel). Peak RSS is the benchmark process's peak so far (all rows run in one process, so it only grows down the table), not one scene's.\n", default_threads(), device.unwrap_or("none"), o.repeats, o.warmup);
    let _ = writeln!(md, "| scene | size | engine | accel | load s (min–max) | build s (min–max) | upload s (min–max) | render s (min–max) | time to image s | Mrays/s | peak RSS MiB | rel. RMSE vs f64 | max abs | hit ≠ | NaN | check |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    let mm = |v: f64, (a, b): (f64, f64)| format!("{} ({}–{})", f(v), f(a), f(b));
    for r in rows {
        let upload = match (r.upload_s, r.upload_min_max_s) {
            (Some(u), Some(m)) => mm(u, m),
            _ => "–".into(),
        };
        let _ = writeln!(md, "| {} | {}×{} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {:.2e} | {:.2e} | {:.4} % | {} | {} |",
            r.scene, r.width, r.height, r.engine, r.accel, mm(r.load_s, r.load_min_max_s), mm(r.build_s, r.build_min_max_s), upload,
            mm(r.render_s, (r.render_min_s, r.render_max_s)), f(r.time_to_image_s), f(r.mrays_per_s),
            r.peak_rss_mib.map_or("–".into(), |m| format!("{m:.0}")), r.rel_rmse, r.max_abs, r.hit_mismatch * 100.0, r.non_finite, r.check);
    }
    let _ = writeln!(md, "\n### Speed against error ({}×{}, against a 64-spp f64 reference)\n\n| scene | engine | spp | texture filter | render s | rel. RMSE | Pareto-best |\n|---|---|---|---|---|---|---|", o.error_size.0, o.error_size.1);
    for p in points.iter() {
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {:.4} | {:.3e} | {} |",
            p.scene,
            p.engine,
            p.spp,
            p.filter,
            p.render_s,
            p.rel_rmse,
            if p.pareto { "**yes**" } else { "" }
        );
    }
    let _ = writeln!(
        md,
        "\n### BVH build presets: build time against render time\n{presets}"
    );
    std::fs::write(o.out.join("matrix.md"), &md)?;
    std::fs::write(
        o.out.join("matrix.json"),
        serde_json::to_string_pretty(&serde_json::json!({"rows": rows, "speed_error": points}))?,
    )?;
    let mut csv = csv::Writer::from_writer(Vec::new());
    csv.write_record(CSV_COLUMNS)?;
    for r in rows {
        let v = serde_json::to_value(r)?;
        csv.write_record(CSV_COLUMNS.map(|c| match &v[c] {
            serde_json::Value::Null => String::new(),
            serde_json::Value::String(s) => s.clone(),
            other => other.to_string(),
        }))?;
    }
    let csv = csv
        .into_inner()
        .map_err(|e| anyhow::anyhow!("matrix.csv: {e}"))?;
    std::fs::write(o.out.join("matrix.csv"), csv)?;
    // Throughput at the largest size, BVH, by scene and engine.
    let &(w, h) = o.sizes.last().expect("a size");
    let engines: Vec<String> = {
        let mut e: Vec<String> = rows.iter().map(|r| r.engine.clone()).collect();
        e.dedup();
        let mut u = Vec::new();
        for x in e {
            if !u.contains(&x) {
                u.push(x)
            }
        }
        u
    };
    let groups: Vec<String> = SCENES.iter().map(|s| s.0.to_string()).collect();
    let values: Vec<Vec<f64>> = groups
        .iter()
        .map(|g| {
            engines
                .iter()
                .map(|e| {
                    rows.iter()
                        .find(|r| {
                            &r.scene == g
                                && &r.engine == e
                                && r.accel == "bvh"
                                && (r.width, r.height) == (w, h)
                        })
                        .map_or(f64::NAN, |r| r.mrays_per_s)
                })
                .collect()
        })
        .collect();
    std::fs::write(
        o.out.join("throughput.svg"),
        plot::grouped_bars(
            &format!("Throughput, BVH, {w}×{h} (Mrays/s)"),
            "Mrays/s",
            &groups,
            &engines,
            &values,
        ),
    )?;
    let series: Vec<String> = vec!["cpu-all".into(), "vulkan".into()];
    let panels: Vec<(String, Vec<Point>)> = SCENES
        .iter()
        .map(|(name, _)| {
            (
                name.to_string(),
                points
                    .iter()
                    .filter(|p| p.scene == *name)
                    .map(|p| Point {
                        x: p.render_s,
                        y: p.rel_rmse,
                        label: format!(
                            "{} spp{}",
                            p.spp,
                            if p.filter == "untextured" {
                                String::new()
                            } else {
                                format!(", {}", p.filter)
                            }
                        ),
                        series: (p.engine == "vulkan") as usize,
                        pareto: p.pareto,
                    })
                    .collect(),
            )
        })
        .collect();
    std::fs::write(
        o.out.join("speed-error.svg"),
        plot::scatter_panels(
            &format!(
                "Speed against error ({}×{})",
                o.error_size.0, o.error_size.1
            ),
            "render time (s)",
            "relative RMSE vs 64-spp f64 reference",
            &series,
            &panels,
        ),
    )?;
    println!("{md}");
    eprintln!(
        "matrix: wrote matrix.md, matrix.csv, matrix.json, throughput.svg, speed-error.svg to {}",
        o.out.display()
    );
    Ok(())
}
