//! Render settings: the course's settings object (size, threading, acceleration).

use crate::error::{Error, Result};

/// How closest-hit queries find triangles.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Accel {
    /// Test every triangle (the reference; O(n) per ray).
    Array,
    /// Walk the bounding volume hierarchy.
    Bvh,
}

impl Accel {
    pub fn name(self) -> &'static str {
        match self {
            Accel::Array => "array",
            Accel::Bvh => "bvh",
        }
    }
}

impl std::str::FromStr for Accel {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "array" => Ok(Accel::Array),
            "bvh" => Ok(Accel::Bvh),
            _ => Err(format!("unknown accel '{s}' (expected bvh or array)")),
        }
    }
}

/// The four resolutions of the course assignment.
pub const NAMED_RESOLUTIONS: [(u32, u32); 4] = [(256, 128), (320, 200), (640, 400), (1280, 720)];

/// Most samples per pixel accepted.
pub const MAX_SPP: u32 = 1024;

/// Largest width or height accepted (keeps image allocations bounded).
pub const MAX_DIMENSION: u32 = 16384;

/// What to render and how: size, thread count (1 = single-threaded) and acceleration structure.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RenderSettings {
    pub width: u32,
    pub height: u32,
    /// Worker threads; 1 renders on the calling thread.
    pub threads: usize,
    pub accel: Accel,
    /// Samples per pixel, a square k² (1: the pixel centre; else a k×k grid of stratum centres).
    pub spp: u32,
    /// Render only these pixels of the `width`×`height` frame (`None`: all of them). The image
    /// then has the region's size, and its pixels are bit-identical to the same pixels of a full
    /// render.
    pub region: Option<Region>,
}

/// A rectangle of pixels `[x0, x1) × [y0, y1)` of a frame (y = 0 the top row).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Region {
    pub x0: u32,
    pub y0: u32,
    pub x1: u32,
    pub y1: u32,
}

impl Region {
    /// The whole `width`×`height` frame.
    pub fn full(width: u32, height: u32) -> Region {
        Region {
            x0: 0,
            y0: 0,
            x1: width,
            y1: height,
        }
    }

    /// Tile `i` of `n` equal horizontal bands of a `width`×`height` frame: rows
    /// ⌊i·H/n⌋ .. ⌊(i+1)·H/n⌋, so the bands cover the frame without gap or overlap.
    pub fn band(i: u32, n: u32, width: u32, height: u32) -> Result<Region> {
        if n == 0 || i >= n || n > height {
            return Err(Error::Invalid(format!(
                "tile {i}/{n}: need 0 ≤ I < N ≤ the image height ({height})"
            )));
        }
        let row = |k: u32| (k as u64 * height as u64 / n as u64) as u32;
        Ok(Region {
            x0: 0,
            y0: row(i),
            x1: width,
            y1: row(i + 1),
        })
    }

    pub fn width(&self) -> u32 {
        self.x1 - self.x0
    }

    pub fn height(&self) -> u32 {
        self.y1 - self.y0
    }

    pub fn pixel_count(&self) -> u64 {
        self.width() as u64 * self.height() as u64
    }

    /// Whether the region is non-empty and inside a `width`×`height` frame.
    pub fn fits(&self, width: u32, height: u32) -> bool {
        self.x0 < self.x1 && self.y0 < self.y1 && self.x1 <= width && self.y1 <= height
    }
}

impl std::fmt::Display for Region {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{},{},{},{}", self.x0, self.y0, self.x1, self.y1)
    }
}

impl Default for RenderSettings {
    fn default() -> Self {
        RenderSettings {
            width: 640,
            height: 400,
            threads: 1,
            accel: Accel::Bvh,
            spp: 1,
            region: None,
        }
    }
}

impl RenderSettings {
    pub fn new(width: u32, height: u32, threads: usize, accel: Accel) -> Self {
        RenderSettings {
            width,
            height,
            threads,
            accel,
            spp: 1,
            region: None,
        }
    }

    /// The same settings with another acceleration.
    pub fn with_accel(self, accel: Accel) -> Self {
        RenderSettings { accel, ..self }
    }

    /// The same settings with `spp` samples per pixel.
    pub fn with_spp(self, spp: u32) -> Self {
        RenderSettings { spp, ..self }
    }

    /// The same settings rendering only `region` of the frame.
    pub fn with_region(self, region: Region) -> Self {
        RenderSettings {
            region: Some(region),
            ..self
        }
    }

    /// The pixels rendered: the region, or the whole frame.
    pub fn region(&self) -> Region {
        self.region.unwrap_or(Region::full(self.width, self.height))
    }

    /// k for k² samples per pixel.
    pub fn spp_side(&self) -> u32 {
        (self.spp as f64).sqrt().round() as u32
    }

    /// Checks size and thread count.
    pub fn validate(&self) -> Result<()> {
        if self.width == 0 || self.height == 0 {
            return Err(Error::Invalid(format!(
                "image size {}x{} is empty",
                self.width, self.height
            )));
        }
        if self.width > MAX_DIMENSION || self.height > MAX_DIMENSION {
            return Err(Error::Invalid(format!(
                "image size {}x{} exceeds the {MAX_DIMENSION} pixel limit per side",
                self.width, self.height
            )));
        }
        if self.threads == 0 {
            return Err(Error::Invalid("thread count must be at least 1".into()));
        }
        if let Some(r) = self.region {
            if !r.fits(self.width, self.height) {
                return Err(Error::Invalid(format!(
                    "region {r} is empty or outside the {}x{} image",
                    self.width, self.height
                )));
            }
        }
        let k = self.spp_side();
        if self.spp == 0 || k * k != self.spp || self.spp > MAX_SPP {
            return Err(Error::Invalid(format!(
                "samples per pixel {} must be a square (1, 4, 9, 16, …) of at most {MAX_SPP}",
                self.spp
            )));
        }
        Ok(())
    }

    /// Pixels rendered (the region's).
    pub fn pixel_count(&self) -> u64 {
        self.region().pixel_count()
    }
}

/// Parses `WxH` (e.g. `640x400`).
pub fn parse_size(s: &str) -> std::result::Result<(u32, u32), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("size '{s}' is not WxH (e.g. 640x400)"))?;
    let w: u32 = w
        .trim()
        .parse()
        .map_err(|_| format!("bad width in '{s}'"))?;
    let h: u32 = h
        .trim()
        .parse()
        .map_err(|_| format!("bad height in '{s}'"))?;
    if w == 0 || h == 0 || w > MAX_DIMENSION || h > MAX_DIMENSION {
        return Err(format!(
            "size '{s}' must be between 1 and {MAX_DIMENSION} per side"
        ));
    }
    Ok((w, h))
}
