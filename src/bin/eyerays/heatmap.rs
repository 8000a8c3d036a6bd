//! The labelled error map of `eyerays diff --heatmap`: each pixel's relative difference on a
//! logarithmic colour scale (viridis), exactly equal pixels black, and under the image a caption
//! with the counts and a colour bar with its decades, so the picture says what it shows even when
//! nothing differs.

use eyerays::image::RadianceImage;
use image::{Rgb, RgbImage};

/// Height of the caption and colour-bar panel under the image, in pixels.
const PANEL: u32 = 48;
/// Decades the colour scale spans at most, below the largest difference.
const MAX_DECADES: i32 = 8;
/// Pixels' denominators are at least this fraction of the image's brightest channel, so a
/// difference in a nearly black pixel does not read as a huge relative error.
const DARK_FLOOR: f32 = 1e-3;

/// Each pixel's difference relative to `b`: max over channels of |a − b| divided by the pixel's
/// brightest channel of `b` (at least [`DARK_FLOOR`] of the image's brightest). 0 where equal.
pub fn relative_differences(a: &RadianceImage, b: &RadianceImage) -> Vec<f32> {
    let brightest = b
        .pixels
        .iter()
        .map(|p| p.max_element())
        .fold(0f32, f32::max);
    let floor = (brightest * DARK_FLOOR).max(f32::MIN_POSITIVE);
    a.pixels
        .iter()
        .zip(&b.pixels)
        .map(|(p, q)| {
            let d = (*p - *q).abs().max_element();
            if d == 0.0 {
                0.0
            } else {
                d / q.abs().max_element().max(floor)
            }
        })
        .collect()
}

/// The map of `relative_differences` with its caption (`caption` is the first line of text).
pub fn draw(width: u32, height: u32, rel: &[f32], caption: &str) -> RgbImage {
    assert_eq!(rel.len(), (width * height) as usize);
    let largest = rel.iter().copied().fold(0f32, f32::max);
    let smallest = rel
        .iter()
        .copied()
        .filter(|&e| e > 0.0)
        .fold(f32::INFINITY, f32::min);
    // Whole decades around the differences present (one decade when none or all alike).
    let hi = if largest > 0.0 {
        largest.log10().ceil() as i32
    } else {
        0
    };
    let lo = if smallest.is_finite() {
        (smallest.log10().floor() as i32).max(hi - MAX_DECADES)
    } else {
        hi - 1
    }
    .min(hi - 1);
    let colour = |e: f32| -> Rgb<u8> {
        if e == 0.0 {
            return Rgb([0, 0, 0]);
        }
        let t = ((e.log10() - lo as f32) / (hi - lo) as f32).clamp(0.0, 1.0);
        let c = colorous::VIRIDIS.eval_continuous(t as f64);
        Rgb([c.r, c.g, c.b])
    };
    let mut img = RgbImage::from_pixel(width, height + PANEL, Rgb([255, 255, 255]));
    for (i, &e) in rel.iter().enumerate() {
        img.put_pixel(i as u32 % width, i as u32 / width, colour(e));
    }
    let ink = Rgb([0, 0, 0]);
    text(&mut img, 4, height + 3, caption, ink);
    // Colour bar: an "equal" swatch in black, then the decades from lo to hi.
    let (bar_y, bar_h) = (height + 15, 12);
    text(&mut img, 4, bar_y + 2, "equal", ink);
    fill(&mut img, 46, bar_y, 14, bar_h, Rgb([0, 0, 0]));
    let (x0, x1) = (68, width.saturating_sub(12).max(69));
    for x in x0..x1 {
        let t = (x - x0) as f32 / (x1 - 1 - x0).max(1) as f32;
        let e = 10f32.powf(lo as f32 + t * (hi - lo) as f32);
        fill(&mut img, x, bar_y, 1, bar_h, colour(e));
    }
    // A label under every decade that has room (8 px a character).
    let per = (x1 - x0) as f32 / (hi - lo) as f32;
    let step = ((40.0 / per).ceil() as i32).max(1);
    for d in (lo..=hi).step_by(step as usize) {
        let x = x0 + ((d - lo) as f32 * per) as u32;
        fill(&mut img, x.min(x1 - 1), bar_y + bar_h, 1, 3, ink);
        let label = format!("1e{d}");
        let lx = x
            .saturating_sub(label.len() as u32 * 4)
            .min(width.saturating_sub(40));
        text(&mut img, lx, bar_y + bar_h + 4, &label, ink);
    }
    img
}

fn fill(img: &mut RgbImage, x: u32, y: u32, w: u32, h: u32, c: Rgb<u8>) {
    for yy in y..(y + h).min(img.height()) {
        for xx in x..(x + w).min(img.width()) {
            img.put_pixel(xx, yy, c);
        }
    }
}

/// ASCII text in the 8 × 8 public-domain font of `font8x8`, clipped at the image's edge.
fn text(img: &mut RgbImage, x: u32, y: u32, s: &str, c: Rgb<u8>) {
    use font8x8::UnicodeFonts;
    for (i, ch) in s.chars().enumerate() {
        let glyph = font8x8::BASIC_FONTS.get(ch).unwrap_or([0; 8]);
        for (row, bits) in glyph.iter().enumerate() {
            for col in 0..8 {
                let (px, py) = (x + i as u32 * 8 + col, y + row as u32);
                if bits >> col & 1 == 1 && px < img.width() && py < img.height() {
                    img.put_pixel(px, py, c);
                }
            }
        }
    }
}
