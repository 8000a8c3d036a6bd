//! The radiance image every engine returns, and atomic PNG (8-bit sRGB) / EXR (linear f32) output.

use std::io::Write;
use std::path::Path;

use glam::Vec3;

use crate::error::{Error, Result};

/// The image formats eyerays writes, chosen by the file's extension: the one list of them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OutputFormat {
    /// 8-bit sRGB, clamped to [0, 1].
    Png,
    /// Linear f32 RGB (OpenEXR).
    Exr,
}

impl OutputFormat {
    /// Every format with its extension (lower case).
    pub const ALL: [(OutputFormat, &'static str); 2] =
        [(OutputFormat::Png, "png"), (OutputFormat::Exr, "exr")];

    /// The format of `path` by its extension (any case), or an error naming the file.
    pub fn from_path(path: &Path) -> Result<OutputFormat> {
        let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
        Self::ALL
            .iter()
            .find(|(_, e)| ext.eq_ignore_ascii_case(e))
            .map(|(f, _)| *f)
            .ok_or_else(|| Error::Image {
                path: path.to_path_buf(),
                message: format!(
                    "unknown output format (expected {})",
                    Self::ALL
                        .iter()
                        .map(|(_, e)| format!(".{e}"))
                        .collect::<Vec<_>>()
                        .join(" or ")
                ),
            })
    }
}

/// The curve that maps exposed linear radiance to [0, 1] before sRGB encoding (8-bit outputs).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ToneMap {
    /// Clamp to [0, 1] (radiance above 1 saturates).
    #[default]
    Clamp,
    /// Reinhard, Stark, Shirley and Ferwerda 2002, "Photographic Tone Reproduction for Digital
    /// Images": x / (1 + x).
    Reinhard,
    /// Narkowicz 2015, "ACES Filmic Tone Mapping Curve": the fit
    /// x (2.51 x + 0.03) / (x (2.43 x + 0.59) + 0.14), clamped to [0, 1].
    AcesFitted,
}

impl ToneMap {
    /// The curve at one linear channel value (NaN and negative values map to 0).
    pub fn apply(self, x: f32) -> f32 {
        let x = if x.is_nan() { 0.0 } else { x.max(0.0) };
        match self {
            ToneMap::Clamp => x.min(1.0),
            ToneMap::Reinhard => {
                if x.is_infinite() {
                    1.0
                } else {
                    x / (1.0 + x)
                }
            }
            ToneMap::AcesFitted => {
                if x.is_infinite() {
                    return 1.0;
                }
                let y = (x * (2.51 * x + 0.03)) / (x * (2.43 * x + 0.59) + 0.14);
                y.clamp(0.0, 1.0)
            }
        }
    }
}

/// How linear radiance becomes an 8-bit image: × 2^exposure, the tone curve, then sRGB. The
/// default (0 EV, clamp) is the plain clamped sRGB encoding. EXR output ignores it.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Display {
    /// Exposure in stops (EV): radiance is multiplied by 2^exposure.
    pub exposure: f32,
    pub tonemap: ToneMap,
}

impl Display {
    /// The 8-bit sRGB code of one linear channel.
    pub fn encode(&self, c: f32) -> u8 {
        self.encode_scaled(c, self.exposure.exp2())
    }

    /// [`Display::encode`] with the exposure's factor 2^exposure computed once by the caller.
    #[inline]
    fn encode_scaled(&self, c: f32, scale: f32) -> u8 {
        // × 2⁰ = × 1 exactly: the default leaves radiance as it is.
        let x = c * scale;
        (linear_to_srgb(self.tonemap.apply(x)) * 255.0 + 0.5) as u8
    }
}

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
        self.to_srgb8_with(&Display::default())
    }

    /// 8-bit sRGB after the exposure and tone curve of `display`, rows in parallel (on one
    /// thread, a transfer function per channel was half of a 1280×720 PNG's write time).
    pub fn to_srgb8_with(&self, display: &Display) -> Vec<u8> {
        use rayon::prelude::*;
        let scale = display.exposure.exp2();
        let row = self.width.max(1) as usize;
        let mut out = vec![0u8; 3 * self.pixels.len()];
        out.par_chunks_mut(3 * row)
            .zip(self.pixels.par_chunks(row))
            .for_each(|(bytes, pixels)| {
                let channels = pixels.iter().flat_map(|p| p.to_array());
                for (b, c) in bytes.iter_mut().zip(channels) {
                    *b = display.encode_scaled(c, scale);
                }
            });
        out
    }

    /// The PNG file [`save_with`](RadianceImage::save_with) writes, as bytes.
    pub fn png_bytes(&self, display: &Display) -> std::result::Result<Vec<u8>, image::ImageError> {
        let mut bytes = std::io::Cursor::new(Vec::new());
        image::RgbImage::from_raw(self.width, self.height, self.to_srgb8_with(display))
            .expect("buffer matches size")
            .write_to(&mut bytes, image::ImageFormat::Png)?;
        Ok(bytes.into_inner())
    }

    /// Writes PNG or EXR by the file's extension, through a temporary file renamed into place,
    /// so a failed write never leaves a partial file and never clobbers an existing one.
    pub fn save(&self, path: &Path) -> Result<()> {
        self.save_with(path, &Display::default())
    }

    /// [`save`](RadianceImage::save) with the exposure and tone curve of `display` for PNG
    /// (EXR stays linear and unscaled).
    pub fn save_with(&self, path: &Path, display: &Display) -> Result<()> {
        let (w, h) = (self.width, self.height);
        match OutputFormat::from_path(path)? {
            OutputFormat::Exr => {
                let frame = crate::settings::Region::full(w, h);
                crate::tiles::write_exr(path, self, frame, (w, h), &Default::default())
            }
            OutputFormat::Png => {
                let bytes = self.png_bytes(display).map_err(|e| Error::Image {
                    path: path.to_path_buf(),
                    message: e.to_string(),
                })?;
                write_atomic(path, &bytes)
            }
        }
    }

    /// Reads a PNG (sRGB-encoded, decoded to linear) or an EXR (linear) written by [`save`]
    /// or any other tool, so images of both kinds compare alike.
    ///
    /// [`save`]: RadianceImage::save
    pub fn read(path: &Path) -> Result<RadianceImage> {
        if OutputFormat::from_path(path)? == OutputFormat::Exr {
            // Its data window's pixels (the whole frame unless it is a tile).
            return Ok(crate::tiles::read_exr(path)?.image);
        }
        let img = image::open(path).map_err(|e| Error::Image {
            path: path.to_path_buf(),
            message: format!("cannot read image: {e}"),
        })?;
        let rgb = img.to_rgb32f();
        Ok(RadianceImage {
            width: rgb.width(),
            height: rgb.height(),
            pixels: rgb
                .pixels()
                .map(|p| Vec3::from(p.0.map(srgb_to_linear)))
                .collect(),
        })
    }
}

/// The inverse sRGB transfer function of one encoded channel in [0, 1].
pub fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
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
