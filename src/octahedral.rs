//! Unit normals in 32 bits by the octahedral mapping (Cigolle, Donow, Evangelakos, Mara,
//! McGuire and Meyer, "A Survey of Efficient Representations for Independent Unit Vectors",
//! JCGT 3(2), 2014, "oct32P"): the sphere is projected onto the octahedron |x| + |y| + |z| = 1,
//! the lower half folded out over the square [−1, 1]², and each square coordinate stored as a
//! 16-bit snorm (x in the low half, y in the high half). Of the four grid points around the exact
//! position the encoder keeps the one whose decoded vector is closest. The angle between a normal
//! and its decoded vector stays under 0.0025° (`tests/suite/octahedral.rs` checks 200 000
//! directions and the seams; the worst it finds is 0.00248°).
//!
//! Example: (0, 0, 1) is the square's centre, bits 0; (0, 0, −1) folds to a corner,
//! (1, 1) → x = y = 32767: bits `0x7fff_7fff`.
//!
//! [`decode`] is the one the engines share: `shaders/common.wgsl` has the same f32 steps.

use glam::{DVec3, Vec3};

/// The bits of "no normal": a zero vector (a degenerate triangle's geometric normal). It decodes
/// to zero, so shading falls back as it does for any normal of zero length. The encoder never
/// produces it (its coordinates stay within ±32767).
pub const NO_NORMAL: u32 = 0x8000_8000;

/// The 16-bit snorm of square coordinate `c` ∈ [−1, 1], rounded down or up.
fn snorm(c: f64, up: bool) -> i16 {
    let s = c * 32767.0;
    (if up { s.ceil() } else { s.floor() }).clamp(-32767.0, 32767.0) as i16
}

fn pack(x: i16, y: i16) -> u32 {
    (x as u16 as u32) | ((y as u16 as u32) << 16)
}

/// 1 for x ≥ 0, else −1 (0 counts as positive, as in the shader).
fn sign_not_zero(x: f64) -> f64 {
    if x >= 0.0 {
        1.0
    } else {
        -1.0
    }
}

/// The 32 bits of unit vector `n` (any length > 0 is normalised first; zero or non-finite gives
/// [`NO_NORMAL`]).
pub fn encode(n: Vec3) -> u32 {
    let n = n.as_dvec3();
    let l1 = n.x.abs() + n.y.abs() + n.z.abs();
    if !(l1 > 0.0 && l1.is_finite()) {
        return NO_NORMAL;
    }
    let (x, y) = (n.x / l1, n.y / l1);
    let (x, y) = if n.z < 0.0 {
        (
            (1.0 - y.abs()) * sign_not_zero(x),
            (1.0 - x.abs()) * sign_not_zero(y),
        )
    } else {
        (x, y)
    };
    let unit = n.normalize();
    let mut best = (f64::NEG_INFINITY, 0);
    for (ux, uy) in [(false, false), (true, false), (false, true), (true, true)] {
        let bits = pack(snorm(x, ux), snorm(y, uy));
        let cos = DVec3::from(decode_f64(bits)).dot(unit);
        if cos > best.0 {
            best = (cos, bits);
        }
    }
    best.1
}

/// The unit vector of `bits` (zero for [`NO_NORMAL`]), in the f32 steps the shader takes.
/// Branch-free (selects only), so a loop over a packet's lanes vectorises.
#[inline(always)]
pub fn decode(bits: u32) -> [f32; 3] {
    let x = ((((bits << 16) as i32) >> 16) as f32 / 32767.0).max(-1.0);
    let y = (((bits as i32) >> 16) as f32 / 32767.0).max(-1.0);
    let z = 1.0 - x.abs() - y.abs();
    let sx = if x >= 0.0 { 1.0 } else { -1.0 };
    let sy = if y >= 0.0 { 1.0 } else { -1.0 };
    let (fx, fy) = ((1.0 - y.abs()) * sx, (1.0 - x.abs()) * sy);
    let (x, y) = if z < 0.0 { (fx, fy) } else { (x, y) };
    let len = (x * x + y * y + z * z).sqrt();
    let n = [x / len, y / len, z / len];
    if bits == NO_NORMAL {
        [0.0; 3]
    } else {
        n
    }
}

/// [`decode`] in f64 (the f64 reference's normals).
pub fn decode_f64(bits: u32) -> [f64; 3] {
    if bits == NO_NORMAL {
        return [0.0; 3];
    }
    let x = ((bits as u16 as i16) as f64 / 32767.0).max(-1.0);
    let y = (((bits >> 16) as u16 as i16) as f64 / 32767.0).max(-1.0);
    let z = 1.0 - x.abs() - y.abs();
    let (x, y) = if z < 0.0 {
        (
            (1.0 - y.abs()) * sign_not_zero(x),
            (1.0 - x.abs()) * sign_not_zero(y),
        )
    } else {
        (x, y)
    };
    DVec3::new(x, y, z).normalize().to_array()
}
