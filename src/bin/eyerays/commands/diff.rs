//! `eyerays diff`: error metrics between two images and an amplified difference image.

use std::path::PathBuf;

use anyhow::{bail, Result};
use clap::Args;

use eyerays::image::RadianceImage;

#[derive(Args)]
pub struct DiffArgs {
    a: PathBuf,
    b: PathBuf,
    /// Output PNG of the amplified difference.
    #[arg(short, long)]
    output: Option<PathBuf>,
    /// Multiplier of the difference image.
    #[arg(long, default_value_t = 1.0)]
    scale: f32,
}

pub fn run(args: DiffArgs) -> Result<()> {
    let (a, b) = (&args.a, &args.b);
    let (ia, ib) = (RadianceImage::read(a)?, RadianceImage::read(b)?);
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
    if let Some(o) = &args.output {
        let d = RadianceImage {
            width: ia.width,
            height: ia.height,
            pixels: ia
                .pixels
                .iter()
                .zip(&ib.pixels)
                .map(|(p, q)| (*p - *q).abs() * args.scale)
                .collect(),
        };
        d.save(o)?;
    }
    Ok(())
}
