//! `eyerays merge`: joins the EXR tiles of one render into its frame.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;

use eyerays::image::OutputFormat;
use eyerays::settings::Region;
use eyerays::tiles::{self, Tile};

#[derive(Args)]
pub struct MergeArgs {
    /// The tiles (EXR files of `render --region` or `--tile`).
    #[arg(required = true)]
    tiles: Vec<PathBuf>,
    /// The frame: .exr (linear, with the render's identity) or .png (8-bit sRGB).
    #[arg(short, long)]
    output: PathBuf,
}

pub fn run(args: MergeArgs) -> Result<()> {
    // Checked before any tile is read, so nothing is half-done on a bad name.
    let format = OutputFormat::from_path(&args.output)?;
    let tiles: Vec<(PathBuf, Tile)> = args
        .tiles
        .iter()
        .map(|p| Ok((p.clone(), tiles::read_exr(p)?)))
        .collect::<Result<_>>()?;
    let frame = tiles::merge(&tiles)?;
    let (w, h) = (frame.width, frame.height);
    match format {
        OutputFormat::Exr => tiles::write_exr(
            &args.output,
            &frame,
            Region::full(w, h),
            (w, h),
            &tiles[0].1.identity,
        )?,
        OutputFormat::Png => frame.save(&args.output)?,
    }
    eprintln!(
        "eyerays: merged {} tiles into {w}x{h} -> {}",
        tiles.len(),
        args.output.display()
    );
    Ok(())
}
