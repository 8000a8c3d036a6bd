//! `eyerays info`: what a scene holds and what it costs once packed.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;

use eyerays::accel::bvh::BvhPreset;
use eyerays::packed::PackedScene;

use crate::args::LoadArgs;
use crate::report::{print_json, InfoReport};

#[derive(Args)]
pub struct InfoArgs {
    /// A .gltf, .glb or .toml scene manifest.
    scene: PathBuf,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    load: LoadArgs,
}

pub fn run(args: InfoArgs) -> Result<()> {
    let scene = args.load.load(&args.scene)?;
    let geom = PackedScene::new_filtered(&scene, BvhPreset::Fast, args.load.filter.into());
    let r = InfoReport::new(&scene, &geom);
    if args.json {
        return print_json(&r);
    }
    let b = &r.bytes;
    let n = r.triangles.max(1) as f64;
    println!("scene      {}", args.scene.display());
    println!("triangles  {}", r.triangles);
    println!("bounds     {:?} .. {:?}", r.bounds_min, r.bounds_max);
    println!("materials  {}", r.materials);
    for (i, m) in scene.materials.iter().enumerate() {
        println!(
            "  {i}: {} base colour {:?} {:?}",
            m.name, m.base_color, m.alpha_mode
        );
    }
    println!("textures   {} decoded (base colour only)", r.textures);
    for (i, im) in scene.images.iter().enumerate() {
        println!("  {i}: {} {}x{}", im.name, im.width, im.height);
    }
    println!("lights     {}", r.lights);
    for (i, l) in scene.lights.iter().enumerate() {
        println!(
            "  {i}: {:?} at {:?} power {:?} W",
            l.kind,
            l.position.to_array(),
            l.power.to_array()
        );
    }
    println!("cameras    {}", r.cameras);
    println!("source     {} bytes of buffers", r.source_bytes);
    println!(
        "prepared   {} bytes: geometry {} (triangles {}, shading {}, uvs {}), bvh {} ({} nodes, depth {}), texels {}, materials {}, lights {}",
        b.total,
        b.geometry,
        b.arrays.triangles,
        b.arrays.shading,
        b.arrays.uvs,
        b.arrays.bvh,
        r.bvh_nodes,
        r.bvh_depth,
        b.arrays.texels,
        b.arrays.materials,
        b.arrays.lights,
    );
    println!(
        "per triangle {:.1} bytes without texels, {:.1} with",
        (b.total - b.arrays.texels) as f64 / n,
        b.total as f64 / n
    );
    Ok(())
}
