//! The radiance image every engine returns, and atomic PNG (8-bit sRGB) / EXR (linear f32) output.

use std::io::Write;
use std::path::Path;

use glam::Vec3;

use crate::error::{Error, Result};

/// Linear RGB radiance per pixel, row-major, row 0 at the top.
#[derive(Clone, Debug, PartialEq)]
pub struct RadianceImage {
    pub width: u32,
    pub height: u32,
    pub pixels: Vec<Vec3>,
}

impl RadianceImage {
    pub fn new(width: u32, height: u32) -> Self {
        RadianceImage {
            width,
            height,
            pixels: vec![Vec3::ZERO; width as usize * height as usize],
        }
    }

    pub fn get(&self, x: u32, y: u32) -> Vec3 {
        self.pixels[y as usize * self.width as usize + x as usize]
    }

    /// Pixels with a NaN or infinite channel.
    pub fn non_finite_count(&self) -> usize {
        self.pixels.iter().filter(|p| !p.is_finite()).count()
    }

    /// 8-bit sRGB, clamped to [0, 1].
    pub fn to_srgb8(&self) -> Vec<u8> {
        self.pixels
            .iter()
            .flat_map(|p| p.to_array())
            .map(|c| (linear_to_srgb(c) * 255.0 + 0.5) as u8)
            .collect()
    }

    /// Writes PNG or EXR by the file's extension, through a temporary file renamed into place,
    /// so a failed write never leaves a partial file and never clobbers an existing one.
    pub fn save(&self, path: &Path) -> Result<()> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(|e| e.to_ascii_lowercase());
        let format = match ext.as_deref() {
            Some("png") => image::ImageFormat::Png,
            Some("exr") => image::ImageFormat::OpenExr,
            _ => {
                return Err(Error::Image {
                    path: path.to_path_buf(),
                    message: "unknown output format (expected .png or .exr)".into(),
                })
            }
        };
        let mut bytes = std::io::Cursor::new(Vec::new());
        let encoded = match format {
            image::ImageFormat::Png => {
                image::RgbImage::from_raw(self.width, self.height, self.to_srgb8())
                    .expect("buffer matches size")
                    .write_to(&mut bytes, format)
            }
            _ => image::Rgb32FImage::from_raw(
                self.width,
                self.height,
                self.pixels.iter().flat_map(|p| p.to_array()).collect(),
            )
            .expect("buffer matches size")
            .write_to(&mut bytes, format),
        };
        encoded.map_err(|e| Error::Image {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        write_atomic(path, bytes.get_ref())
    }
}

/// The sRGB transfer function of one linear channel, clamped to [0, 1].
pub fn linear_to_srgb(c: f32) -> f32 {
    let c = if c.is_nan() { 0.0 } else { c.clamp(0.0, 1.0) };
    if c <= 0.003_130_8 {
        12.92 * c
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    }
}

/// Writes `bytes` to `path` via a sibling temporary file and a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let name = path
        .file_name()
        .ok_or_else(|| Error::Invalid(format!("{}: not a file path", path.display())))?;
    let tmp = dir.join(format!(
        ".{}.tmp-{}",
        name.to_string_lossy(),
        std::process::id()
    ));
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(Error::io(path, e));
    }
    Ok(())
}
