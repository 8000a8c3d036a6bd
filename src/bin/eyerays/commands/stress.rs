//! `eyerays stress`: the hard-case leak suite at scale, printing rays, leaks and bad distances
//! per case and engine (docs/robustness.md).

use std::time::Instant;

use anyhow::Result;
use clap::Args;
use rayon::prelude::*;

use eyerays::accel::bvh::BvhPreset;
use eyerays::hardcases::{self, LeakRow};
use eyerays::packed::PackedScene;
use eyerays::scene::Scene;
use eyerays::settings::Accel;

#[derive(Args)]
pub struct StressArgs {
    /// CPU rays in all (BVH; the exhaustive loop gets a hundredth of them).
    #[arg(long, default_value_t = 10_000_000)]
    rays: usize,
    /// Vulkan rays in all (BVH; the loop gets a hundredth); 0 skips the Vulkan engine.
    #[arg(long, default_value_t = 1_000_000)]
    gpu_rays: usize,
    #[command(flatten)]
    gpu: crate::args::GpuArgs,
}

fn geometry(tris: &[[glam::Vec3; 3]]) -> PackedScene {
    PackedScene::new(&Scene::from_triangles(tris), BvhPreset::Fast)
}

fn print(engine: &str, accel: Accel, rows: &[LeakRow], seconds: f64) {
    for r in rows {
        println!(
            "| {} | {} | {} | {engine} | {} | {} | {} | {} |",
            r.mesh,
            r.placement,
            r.kind.name(),
            accel.name(),
            r.rays,
            r.leaks,
            r.bad_t
        );
    }
    let rays: usize = rows.iter().map(|r| r.rays).sum();
    let leaks: usize = rows.iter().map(|r| r.leaks).sum();
    let bad: usize = rows.iter().map(|r| r.bad_t).sum();
    println!(
        "| **all** | | | **{engine}** | **{}** | **{rays}** | **{leaks}** | **{bad}** |",
        accel.name()
    );
    eprintln!(
        "{engine} {}: {rays} rays, {leaks} leaks, {bad} bad distances in {seconds:.1} s",
        accel.name()
    );
}

/// Rays per row so that the whole suite has at least `total` rays: the three kinds with random
/// origins or directions carry the count (the centre-aimed kinds have one ray per target).
fn per_case(total: usize) -> usize {
    let rows = hardcases::closed_meshes().len() * hardcases::PLACEMENTS.len() * 3;
    total.div_ceil(rows).max(1)
}

pub fn run(args: StressArgs) -> Result<()> {
    let meshes = hardcases::closed_meshes();
    println!("| mesh | placement | rays | engine | accel | rays | leaks | NaN/Inf/≤0 t |");
    println!("|---|---|---|---|---|---|---|---|");
    let mut failed = false;
    for (accel, total) in [(Accel::Bvh, args.rays), (Accel::Array, args.rays / 100)] {
        let t = Instant::now();
        let rows = hardcases::leak_suite(per_case(total), &meshes, |tris, rays| {
            let g = geometry(tris);
            rays.par_iter()
                .map(|r| g.closest_hit(r, accel).map(|h| h.t))
                .collect()
        });
        print("cpu", accel, &rows, t.elapsed().as_secs_f64());
        failed |= rows.iter().any(|r| r.leaks + r.bad_t > 0);
    }
    if args.gpu_rays > 0 {
        let mut g = eyerays::gpu::GpuEngine::new(&args.gpu.options())?;
        for (accel, total) in [
            (Accel::Bvh, args.gpu_rays),
            (Accel::Array, args.gpu_rays / 100),
        ] {
            let t = Instant::now();
            let mut err = None;
            let rows = hardcases::leak_suite(per_case(total), &meshes, |tris, rays| {
                let r = g
                    .set_scene(&geometry(tris))
                    .and_then(|_| g.trace_rays(rays, accel));
                match r {
                    Ok(h) => h.into_iter().map(|h| h.map(|(_, t)| t)).collect(),
                    Err(e) => {
                        err = Some(e);
                        vec![None; rays.len()]
                    }
                }
            });
            if let Some(e) = err {
                return Err(e.into());
            }
            print(
                &format!("vulkan ({})", g.device_info().name),
                accel,
                &rows,
                t.elapsed().as_secs_f64(),
            );
            failed |= rows.iter().any(|r| r.leaks + r.bad_t > 0);
        }
    }
    if failed {
        anyhow::bail!("rays leaked out of closed meshes");
    }
    Ok(())
}
