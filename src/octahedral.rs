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

use crate::lights::Real;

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

/// The 32 bits of unit vector `n` (any length > 0 is normalised first; zero or non-finite gives
/// [`NO_NORMAL`]).
pub fn encode(n: Vec3) -> u32 {
    let n = n.as_dvec3();
    let l1 = n.x.abs() + n.y.abs() + n.z.abs();
    if !(l1 > 0.0 && l1.is_finite()) {
        return NO_NORMAL;
    }
    let (x, y) = (n.x / l1, n.y / l1);
    let sign = |c: f64| if c >= 0.0 { 1.0 } else { -1.0 };
    let (x, y) = if n.z < 0.0 {
        ((1.0 - y.abs()) * sign(x), (1.0 - x.abs()) * sign(y))
    } else {
        (x, y)
    };
    let unit = n.normalize();
    let mut best = (f64::NEG_INFINITY, 0);
    for (ux, uy) in [(false, false), (true, false), (false, true), (true, true)] {
        let bits = pack(snorm(x, ux), snorm(y, uy));
        let cos = DVec3::from(octahedron_point::<f64>(bits))
            .normalize()
            .dot(unit);
        if cos > best.0 {
            best = (cos, bits);
        }
    }
    best.1
}

/// The unit vector of `bits` (zero for [`NO_NORMAL`]), in the f32 steps the shader takes.
#[inline(always)]
pub fn decode(bits: u32) -> [f32; 3] {
    decode_as(bits)
}

/// [`decode`] in the precision `R` (f64: the f64 reference's normals). Branch-free (selects
/// only), as the shader's decode is.
#[inline(always)]
pub fn decode_as<R: Real>(bits: u32) -> [R; 3] {
    let [x, y, z] = octahedron_point::<R>(bits);
    let len = (x * x + y * y + z * z).sqrt();
    let n = [x / len, y / len, z / len];
    if bits == NO_NORMAL {
        [R::ZERO; 3]
    } else {
        n
    }
}

/// The point of the octahedron |x| + |y| + |z| = 1 that `bits` store (before normalising).
#[inline(always)]
fn octahedron_point<R: Real>(bits: u32) -> [R; 3] {
    // Each half as a signed 16-bit snorm; −32768 (only in NO_NORMAL) clamps to −1.
    let snorm = |half: i32| (R::of(half as f32) / R::of(32767.0)).max(-R::ONE);
    let abs = |c: R| if c < R::ZERO { -c } else { c };
    let sign = |c: R| if c >= R::ZERO { R::ONE } else { -R::ONE };
    let x = snorm(((bits << 16) as i32) >> 16);
    let y = snorm((bits as i32) >> 16);
    let z = R::ONE - abs(x) - abs(y);
    let (fx, fy) = ((R::ONE - abs(y)) * sign(x), (R::ONE - abs(x)) * sign(y));
    let (x, y) = if z < R::ZERO { (fx, fy) } else { (x, y) };
    [x, y, z]
}
