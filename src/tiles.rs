//! Tiles of a frame as OpenEXR files, and their merge.
//!
//! A region of a `W`×`H` render is written as an EXR whose *display window* is the whole
//! frame and whose *data window* is the region (the format's own convention, which compositors
//! read), with linear f32 RGB samples, lossless. The header also carries what identifies the
//! render (the text attribute `eyeraysIdentity`: scene and its hash, camera, size, samples,
//! engine, acceleration, lights, eyerays version), so that [`merge`] only joins tiles of one
//! render, and refuses gaps, overlaps, other renders and unreadable files by name.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use exr::prelude::*;
use glam::Vec3;

use crate::error::{Error, Result};
use crate::image::{write_atomic, RadianceImage};
use crate::settings::Region;

/// What identifies a render: attribute name (without the `eyerays/` prefix) → value. Two tiles
/// belong to one render when their identities are equal.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Identity(pub BTreeMap<String, String>);

impl Identity {
    /// Adds an entry, as the EXR header will hold it (Latin-1, one line), so an identity read
    /// back from a tile equals the one it was written from.
    pub fn with(mut self, key: &str, value: impl std::fmt::Display) -> Identity {
        let v: String = value
            .to_string()
            .chars()
            .map(|c| {
                if (c as u32) < 256 && c != '\n' {
                    c
                } else {
                    '?'
                }
            })
            .collect();
        self.0.insert(key.to_string(), v);
        self
    }
}

/// The one text attribute that holds the identity, a `key: value` line per entry in key
/// order (one attribute, so the header's bytes do not depend on a hash map's order).
const ATTRIBUTE: &str = "eyeraysIdentity";

/// A tile read back: its pixels, where they sit in which frame, and whose render it is.
#[derive(Clone, Debug)]
pub struct Tile {
    pub region: Region,
    /// The frame's size (the display window).
    pub frame: (u32, u32),
    pub identity: Identity,
    pub image: RadianceImage,
}

/// 64-bit FNV-1a of `bytes`, as 16 hex digits (the scene-file hash of the identity).
pub fn fnv1a64(bytes: &[u8]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    format!("{h:016x}")
}

/// EXR text is Latin-1 bytes: other characters become `?`.
fn latin1(s: &str) -> String {
    s.chars()
        .map(|c| if (c as u32) < 256 { c } else { '?' })
        .collect()
}

fn text(s: &str) -> Text {
    Text::new_or_none(latin1(s)).unwrap_or_else(|| Text::new_or_panic("?"))
}

/// Writes `image`, the pixels of `region` of a `frame`-sized render, as an EXR tile (atomically:
/// a temporary file renamed into place).
pub fn write_exr(
    path: &Path,
    image: &RadianceImage,
    region: Region,
    frame: (u32, u32),
    identity: &Identity,
) -> Result<()> {
    assert_eq!(
        (image.width, image.height),
        (region.width(), region.height()),
        "the image is the region's pixels"
    );
    let bad = |message: String| Error::Image {
        path: path.to_path_buf(),
        message,
    };
    if !region.fits(frame.0, frame.1) {
        return Err(bad(format!(
            "region {region} is outside the {}x{} frame",
            frame.0, frame.1
        )));
    }
    let w = image.width as usize;
    let pixels = |p: Vec2<usize>| {
        let v = image.pixels[p.y() * w + p.x()];
        (v.x, v.y, v.z)
    };
    let mut attributes = LayerAttributes::named("rgb");
    attributes.layer_position = Vec2(region.x0 as i32, region.y0 as i32);
    attributes.software_name = Some(text(concat!("eyerays ", env!("CARGO_PKG_VERSION"))));
    if !identity.0.is_empty() {
        let lines: Vec<String> = identity
            .0
            .iter()
            .map(|(k, v)| format!("{k}: {v}"))
            .collect();
        attributes.other.insert(
            text(ATTRIBUTE),
            exr::meta::attribute::AttributeValue::Text(text(&lines.join("\n"))),
        );
    }
    let layer = Layer::new(
        (w, image.height as usize),
        attributes,
        Encoding::FAST_LOSSLESS,
        SpecificChannels::rgb(pixels),
    );
    let mut exr_image = Image::from_layer(layer);
    exr_image.attributes.display_window =
        exr::meta::attribute::IntegerBounds::new((0, 0), (frame.0 as usize, frame.1 as usize));
    let mut bytes = std::io::Cursor::new(Vec::new());
    exr_image
        .write()
        .to_buffered(&mut bytes)
        .map_err(|e| bad(format!("cannot encode EXR: {e}")))?;
    write_atomic(path, bytes.get_ref())
}

/// Reads an EXR tile written by [`write_exr`] (or any RGB EXR: an empty identity, its data
/// window as the region).
pub fn read_exr(path: &Path) -> Result<Tile> {
    let bad = |message: String| Error::Image {
        path: path.to_path_buf(),
        message,
    };
    let img = read()
        .no_deep_data()
        .largest_resolution_level()
        .rgb_channels(
            |size: Vec2<usize>, _| (size.width(), vec![Vec3::ZERO; size.area()]),
            |(w, px): &mut (usize, Vec<Vec3>), p: Vec2<usize>, (r, g, b): (f32, f32, f32)| {
                px[p.y() * *w + p.x()] = Vec3::new(r, g, b)
            },
        )
        .first_valid_layer()
        .all_attributes()
        .from_file(path)
        .map_err(|e| bad(format!("not a readable EXR tile: {e}")))?;
    let display = img.attributes.display_window;
    let layer = &img.layer_data;
    let pos = layer.attributes.layer_position;
    let (size_x, size_y) = (layer.size.width(), layer.size.height());
    if display.position != Vec2(0, 0) || pos.x() < 0 || pos.y() < 0 {
        return Err(bad(format!(
            "display window at {:?} or data window at {pos:?} is not a region of a frame from (0, 0)",
            display.position
        )));
    }
    let region = Region {
        x0: pos.x() as u32,
        y0: pos.y() as u32,
        x1: pos.x() as u32 + size_x as u32,
        y1: pos.y() as u32 + size_y as u32,
    };
    let side = crate::settings::MAX_DIMENSION as usize;
    if display.size.width() > side || display.size.height() > side {
        return Err(bad(format!(
            "the {}x{} display window exceeds the {side} pixel limit per side",
            display.size.width(),
            display.size.height()
        )));
    }
    let frame = (display.size.width() as u32, display.size.height() as u32);
    if !region.fits(frame.0, frame.1) {
        return Err(bad(format!(
            "data window {region} lies outside the {}x{} display window",
            frame.0, frame.1
        )));
    }
    let mut identity = Identity::default();
    if let Some(exr::meta::attribute::AttributeValue::Text(t)) =
        layer.attributes.other.get(&text(ATTRIBUTE))
    {
        for line in String::from(t.clone()).lines() {
            let (k, v) = line.split_once(": ").unwrap_or((line, ""));
            identity.0.insert(k.to_string(), v.to_string());
        }
    }
    let (_, pixels) = layer.channel_data.pixels.clone();
    Ok(Tile {
        region,
        frame,
        identity,
        image: RadianceImage {
            width: size_x as u32,
            height: size_y as u32,
            pixels,
        },
    })
}

/// Joins the tiles of one render into its frame. Every tile must have the first one's identity
/// and frame size, and together they must cover the frame exactly once; the error names the
/// tile and the problem (a missing region is given as its first uncovered pixel).
pub fn merge(tiles: &[(PathBuf, Tile)]) -> Result<RadianceImage> {
    let Some((first_path, first)) = tiles.first() else {
        return Err(Error::Invalid("merge: no tiles given".into()));
    };
    let (w, h) = first.frame;
    let mut owner: Vec<u32> = vec![u32::MAX; w as usize * h as usize];
    let mut out = RadianceImage::new(w, h);
    for (i, (path, t)) in tiles.iter().enumerate() {
        let bad = |message: String| Error::Image {
            path: path.clone(),
            message,
        };
        if t.frame != first.frame {
            return Err(bad(format!(
                "a tile of a {}x{} frame, but {} is of {w}x{h}",
                t.frame.0,
                t.frame.1,
                first_path.display()
            )));
        }
        if t.identity != first.identity {
            let differ: Vec<String> = t
                .identity
                .0
                .iter()
                .filter(|(k, v)| first.identity.0.get(*k) != Some(v))
                .map(|(k, _)| k.clone())
                .chain(
                    first
                        .identity
                        .0
                        .keys()
                        .filter(|k| !t.identity.0.contains_key(*k))
                        .cloned(),
                )
                .collect();
            return Err(bad(format!(
                "belongs to another render than {} (different: {})",
                first_path.display(),
                differ.join(", ")
            )));
        }
        let r = t.region;
        for y in r.y0..r.y1 {
            for x in r.x0..r.x1 {
                let k = (y * w + x) as usize;
                if owner[k] != u32::MAX {
                    return Err(bad(format!(
                        "overlaps {} at pixel ({x}, {y})",
                        tiles[owner[k] as usize].0.display()
                    )));
                }
                owner[k] = i as u32;
                out.pixels[k] = t.image.get(x - r.x0, y - r.y0);
            }
        }
    }
    if let Some(k) = owner.iter().position(|&o| o == u32::MAX) {
        let (x, y) = (k as u32 % w, k as u32 / w);
        return Err(Error::Invalid(format!(
            "merge: the tiles leave pixel ({x}, {y}) of the {w}x{h} frame uncovered (a tile is missing)"
        )));
    }
    Ok(out)
}
