//! The machine-readable output of `render --json`, `bench --json`, `info --json` and
//! `devices --json`: typed records, one schema (README, "JSON output"). Durations are
//! `*_seconds`; a figure a run could not measure is `null`, never NaN.

use serde::Serialize;

use eyerays::packed::{PackedBytes, PackedScene};
use eyerays::scene::Scene;

/// Bytes of the packed scene by category (as `eyerays info`).
#[derive(Serialize)]
pub struct SceneBytes {
    #[serde(flatten)]
    pub arrays: PackedBytes,
    /// triangles + shading + uvs.
    pub geometry: u64,
    pub total: u64,
}

impl SceneBytes {
    pub fn of(packed: &PackedScene) -> SceneBytes {
        let b = packed.bytes();
        SceneBytes {
            arrays: b,
            geometry: b.triangles + b.shading + b.uvs,
            total: b.total(),
        }
    }
}

/// Median, minimum and maximum of repeated timings.
#[derive(Clone, Copy, Serialize)]
pub struct Spread {
    pub median: f64,
    pub min: f64,
    pub max: f64,
}

impl Spread {
    /// `None` for no samples or any non-finite one (e.g. a device without timestamps).
    pub fn of(samples: &[f64]) -> Option<Spread> {
        if samples.is_empty() || samples.iter().any(|s| !s.is_finite()) {
            return None;
        }
        let mut v = samples.to_vec();
        v.sort_by(f64::total_cmp);
        Some(Spread {
            median: v[v.len() / 2],
            min: v[0],
            max: v[v.len() - 1],
        })
    }
}

/// What identifies a render: the scene, the image and the engine that made it (the first keys
/// of every `render` and `bench` run record).
#[derive(Serialize)]
pub struct RunIdentity {
    pub scene: String,
    pub triangles: usize,
    pub width: u32,
    pub height: u32,
    pub spp: u32,
    /// "cpu", "vulkan" or "reference-f64".
    pub engine: &'static str,
    pub accel: &'static str,
    pub bvh_preset: &'static str,
    /// CPU worker threads; null on Vulkan.
    pub threads: Option<usize>,
    /// Vulkan device name; null on the CPU.
    pub device: Option<String>,
}

/// `render --json`: one object.
#[derive(Serialize)]
pub struct RenderReport {
    #[serde(flatten)]
    pub run: RunIdentity,
    pub load_seconds: f64,
    pub decode_seconds: f64,
    /// Mip chains of the textures (trilinear filtering), after decoding.
    pub mip_seconds: f64,
    pub build_seconds: f64,
    pub upload_seconds: Option<f64>,
    pub upload_bytes: Option<u64>,
    /// Kernel compile time (after the upload, before the render is timed).
    pub compile_seconds: Option<f64>,
    pub render_seconds: f64,
    /// Device time of the render from timestamps; null without them.
    pub gpu_seconds: Option<f64>,
    pub submissions: Option<u32>,
    /// Encoding and writing the output file (part of time_to_image_seconds).
    pub write_seconds: f64,
    pub time_to_image_seconds: f64,
    pub rays_per_second: f64,
    pub non_finite_pixels: usize,
    /// Pixels of radiance exactly 0.
    pub zero_pixels: usize,
    /// Pixels exactly the background (misses, when no lit surface takes that colour).
    pub background_pixels: usize,
    /// Peak resident memory of the whole process (Linux VmHWM), not of the scene alone.
    pub peak_memory_bytes: Option<u64>,
    pub scene_bytes: SceneBytes,
    pub output: Option<String>,
    /// Messages of the validation layer; null when it is off.
    pub validation_messages: Option<usize>,
}

/// `bench --json`: one object per timed configuration (`"record": "run"`) and per paired ratio
/// (`"record": "ratio"`).
#[derive(Serialize)]
#[serde(tag = "record", rename_all = "snake_case")]
#[allow(clippy::large_enum_variant)] // one at a time, made to be printed
pub enum BenchRecord {
    Run(BenchRun),
    Ratio(BenchRatio),
}

#[derive(Serialize)]
pub struct BenchRun {
    #[serde(flatten)]
    pub run: RunIdentity,
    pub load_seconds: f64,
    /// Of the load, decoding the images.
    pub decode_seconds: f64,
    /// Building the mip chains (median of the builds).
    pub mip_seconds: f64,
    pub build_seconds: f64,
    pub upload_seconds: Option<f64>,
    pub compile_seconds: Option<f64>,
    pub render_seconds: Spread,
    /// Encoding the checked image as a PNG in memory (once).
    pub encode_seconds: f64,
    /// Device time from timestamps; null without them.
    pub gpu_seconds: Option<Spread>,
    /// Null when the check failed (the run is then not a result).
    pub rays_per_second: Option<f64>,
    pub check: BenchCheck,
}

/// What a bench run was checked against before its time counts.
#[derive(Serialize)]
pub struct BenchCheck {
    pub ok: bool,
    /// CPU: pixels compared bit for bit with the other closest-hit query.
    pub checked_pixels: Option<usize>,
    pub mismatches: Option<usize>,
    /// Vulkan: against the CPU image.
    pub same_triangle_fraction: Option<f64>,
    pub relative_rmse: Option<f64>,
    pub non_finite: usize,
}

/// A median of per-repeat ratios of back-to-back renders.
#[derive(Serialize)]
pub struct BenchRatio {
    /// "speedup_over_1_thread", "vulkan_over_cpu_throughput" or
    /// "textured_over_untextured_throughput".
    pub ratio: &'static str,
    pub accel: &'static str,
    pub threads: usize,
    pub median: f64,
    pub min: f64,
    pub max: f64,
    pub pairs: usize,
}

/// `info --json`: one object.
#[derive(Serialize)]
pub struct InfoReport {
    pub scene: String,
    pub triangles: usize,
    pub bounds_min: [f32; 3],
    pub bounds_max: [f32; 3],
    pub materials: usize,
    pub textures: usize,
    pub textured_materials: usize,
    pub lights: usize,
    pub cameras: usize,
    pub source_bytes: u64,
    pub bytes: SceneBytes,
    pub bytes_per_triangle: f64,
    pub bvh_nodes: usize,
    pub bvh_depth: usize,
}

impl InfoReport {
    pub fn new(scene: &Scene, packed: &PackedScene) -> InfoReport {
        let b = scene.bounds();
        let bytes = SceneBytes::of(packed);
        InfoReport {
            scene: scene.source.display().to_string(),
            triangles: scene.triangles.len(),
            bounds_min: b.min.to_array(),
            bounds_max: b.max.to_array(),
            materials: scene.materials.len(),
            textures: scene.images.len(),
            textured_materials: scene
                .materials
                .iter()
                .filter(|m| m.base_color_texture.is_some())
                .count(),
            lights: scene.lights.len(),
            cameras: scene.cameras.len(),
            source_bytes: scene.source_bytes,
            bytes_per_triangle: bytes.total as f64 / scene.triangles.len().max(1) as f64,
            bytes,
            bvh_nodes: packed.nodes.len(),
            bvh_depth: packed.bvh_depth,
        }
    }
}

/// Prints one record as a line of JSON.
pub fn print_json(record: &impl Serialize) -> anyhow::Result<()> {
    println!("{}", serde_json::to_string(record)?);
    Ok(())
}

/// Peak resident memory of this process in bytes (Linux `VmHWM`), if known.
pub fn peak_memory_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}
