//! Error of an image against a reference: relative RMSE and max absolute error of radiance,
//! the fraction of pixels whose hit triangle differs, and the NaN/Inf count.

use crate::image::RadianceImage;

/// How far an image is from a reference.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ErrorStats {
    /// sqrt(Σ|a − r|² / Σ|r|²) over all channels.
    pub rel_rmse: f64,
    /// max |a − r| over all channels.
    pub max_abs: f64,
    /// Fraction of pixels whose hit triangle differs (0 when no hit ids are compared).
    pub hit_mismatch: f64,
    /// Pixels of `image` with a NaN or infinite channel.
    pub non_finite: usize,
}

/// Compares `image` (and its hit ids, if given) with `reference`.
pub fn compare(
    image: &RadianceImage,
    hits: Option<(&[u32], &[u32])>,
    reference: &RadianceImage,
) -> ErrorStats {
    assert_eq!(
        (image.width, image.height),
        (reference.width, reference.height),
        "images differ in size"
    );
    let (mut num, mut den, mut max_abs) = (0f64, 0f64, 0f64);
    for (p, q) in image.pixels.iter().zip(&reference.pixels) {
        for c in 0..3 {
            let d = (p[c] as f64 - q[c] as f64).abs();
            num += d * d;
            den += (q[c] as f64).powi(2);
            max_abs = max_abs.max(d);
        }
    }
    let hit_mismatch = hits.map_or(0.0, |(a, b)| {
        a.iter().zip(b).filter(|(x, y)| x != y).count() as f64 / a.len().max(1) as f64
    });
    ErrorStats {
        rel_rmse: if den > 0.0 {
            (num / den).sqrt()
        } else {
            num.sqrt()
        },
        max_abs,
        hit_mismatch,
        non_finite: image.non_finite_count(),
    }
}
