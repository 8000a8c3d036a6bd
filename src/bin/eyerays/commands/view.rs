//! `eyerays view`: the interactive viewer (`eyerays::viewer`), in builds with the `viewer`
//! feature (the default).

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;

use crate::args::{default_threads, GpuArgs, LoadArgs};

#[derive(Args)]
pub struct ViewArgs {
    /// A .gltf, .glb or .toml scene to open first (default: the built-in Cornell box).
    scene: Option<PathBuf>,
    /// Worker threads of the CPU engine (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Start on the Vulkan engine.
    #[arg(long)]
    vulkan: bool,
    #[command(flatten)]
    load: LoadArgs,
    #[command(flatten)]
    gpu: GpuArgs,
}

/// The directories whose scenes the scene list offers: `scenes/` here and beside the sources,
/// then the scene path.
fn scene_dirs(load: &LoadArgs) -> Vec<PathBuf> {
    let mut dirs = vec![
        PathBuf::from("scenes"),
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenes"),
    ];
    if let Some(p) = &load.scene_path {
        dirs.extend(std::env::split_paths(p));
    }
    dirs
}

#[cfg(feature = "viewer")]
pub fn run(args: ViewArgs) -> Result<()> {
    use eyerays::viewer::{EngineChoice, ViewerOptions};
    let options = ViewerOptions {
        scene_dirs: scene_dirs(&args.load),
        scene: args.scene,
        load: args.load.options(),
        gpu: args.gpu.options(),
        threads: args.threads.unwrap_or_else(default_threads),
        engine: if args.vulkan {
            EngineChoice::Vulkan
        } else {
            EngineChoice::Cpu
        },
    };
    eyerays::viewer::run(options).map_err(anyhow::Error::msg)
}

#[cfg(not(feature = "viewer"))]
pub fn run(args: ViewArgs) -> Result<()> {
    let _ = (args, default_threads, scene_dirs);
    anyhow::bail!(
        "this eyerays was built without the viewer; build it with the default features (`cargo install --path .`, without --no-default-features)"
    )
}
