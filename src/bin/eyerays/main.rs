//! The `eyerays` command line: a client of the library. Each subcommand lives in
//! `commands/<name>.rs`; shared options in `args.rs`; JSON records in `report.rs`. This is the
//! one place that reads the process environment (through clap's `env`).

mod args;
mod commands;
mod heatmap;
mod plot;
mod progress;
mod report;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "eyerays",
    version,
    about = "A reference ray caster for glTF 2.0 scenes (CPU and Vulkan engines)"
)]
struct Cli {
    /// Cap the vector extension of the CPU packet path and the mip downsampling (benchmarks; the
    /// image is the same).
    #[arg(long, global = true, env = "EYERAYS_SIMD", value_enum, hide = true)]
    simd: Option<SimdCap>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum SimdCap {
    Sse2,
    Avx2,
    Avx512,
}

#[derive(Subcommand)]
#[allow(clippy::large_enum_variant)] // parsed once per process
enum Command {
    /// Render a scene to PNG (8-bit sRGB) or EXR (linear f32).
    Render(commands::render::RenderArgs),
    /// Describe a scene: triangles, bounds, materials, lights, cameras, bytes.
    Info(commands::info::InfoArgs),
    /// Time renders and check each against the reference (see docs/benchmarks.md).
    Bench(commands::bench::BenchArgs),
    /// Count rays leaking out of closed meshes on hard cases (see docs/robustness.md).
    Stress(commands::stress::StressArgs),
    /// Compare two images (PNG or EXR): print the error metrics, write |a − b| × scale or a
    /// labelled relative-error map.
    Diff(commands::diff::DiffArgs),
    /// List Vulkan devices with the limits that matter to eyerays.
    Devices(commands::devices::DevicesArgs),
    /// Open the interactive viewer: live preview, scenes, settings, Render, pixel trace.
    View(commands::view::ViewArgs),
    /// Join the EXR tiles of one render (`render --tile` / `--region`) into its frame.
    Merge(commands::merge::MergeArgs),
}

/// glibc's malloc raises its mmap threshold to the size of each large block freed, so the
/// decoded images and the BVH build's working arrays, once freed, stay in its heap and the
/// next large arrays come on top of them: a fixed 1 MiB threshold returns every large block
/// to the system when it is freed (the peak RSS of a textured Crytek Sponza render, 264–290 →
/// 254 MB). Only for `render`, which allocates each large array once: the viewer's and the
/// benchmarks' frames reuse their buffers from the heap (the threshold cost a 640×400 preview
/// frame 1.7 ms of page faults).
fn return_large_blocks_to_the_system() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only sets a malloc tunable; it is called before any other thread exists.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 1 << 20);
    }
}

fn main() {
    std::panic::set_hook(Box::new(|info| {
        eprintln!("eyerays: internal error (please report): {info}");
    }));
    let cli = Cli::parse();
    if matches!(cli.command, Command::Render(_)) {
        return_large_blocks_to_the_system();
    }
    if let Some(cap) = cli.simd {
        use eyerays::cpu::packet::{set_simd_cap, Simd};
        set_simd_cap(match cap {
            SimdCap::Sse2 => Simd::Sse2,
            SimdCap::Avx2 => Simd::Avx2,
            SimdCap::Avx512 => Simd::Avx512,
        });
    }
    let result = match cli.command {
        Command::Render(a) => commands::render::run(a),
        Command::Info(a) => commands::info::run(a),
        Command::Bench(a) => commands::bench::run(a),
        Command::Stress(a) => commands::stress::run(a),
        Command::Devices(a) => commands::devices::run(a),
        Command::Diff(a) => commands::diff::run(a),
        Command::Merge(a) => commands::merge::run(a),
        Command::View(a) => commands::view::run(a),
    };
    if let Err(e) = result {
        eprintln!("eyerays: error: {e:#}");
        std::process::exit(1);
    }
}
