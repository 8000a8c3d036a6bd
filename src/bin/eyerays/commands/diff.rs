//! `eyerays diff`: error metrics between two images, an amplified difference image and a
//! labelled relative-error map.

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
    /// Output PNG of each pixel's relative difference on a log colour scale, exactly equal
    /// pixels black, with the counts and a colour bar under the image.
    #[arg(long, value_name = "PNG")]
    heatmap: Option<PathBuf>,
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
    if let Some(o) = &args.heatmap {
        let rel = crate::heatmap::relative_differences(&ia, &ib);
        let largest = rel.iter().copied().fold(0f32, f32::max);
        let caption = if differing == 0 {
            format!("0 of {} pixels differ: bit-identical", ia.pixels.len())
        } else {
            format!(
                "{differing} of {} pixels differ; rel. RMSE {:.2e}; max rel. {:.2e}",
                ia.pixels.len(),
                e.rel_rmse,
                largest
            )
        };
        let map = crate::heatmap::draw(ia.width, ia.height, &rel, &caption);
        let mut bytes = std::io::Cursor::new(Vec::new());
        map.write_to(&mut bytes, image::ImageFormat::Png)?;
        eyerays::image::write_atomic(o, bytes.get_ref())?;
    }
    Ok(())
}
