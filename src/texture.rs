//! Base-colour texture sampling, shared step for step with `shaders/texture.wgsl`: sRGB decoding
//! through one 256-entry table (built here, uploaded to the GPU), wrap modes, nearest and
//! bilinear filtering, the texture transform, and the alpha-mask test.

use glam::{Vec2, Vec3, Vec4};

use crate::layout::{GpuImage, GpuMaterial, GpuUv, INVALID_INDEX};
use crate::scene::Image;

/// The base-colour images as both engines read them: an image table, the packed sRGB RGBA8
/// texels of every image back to back, and the sRGB → linear table. All empty when untextured.
#[derive(Clone, Debug, Default)]
pub struct Textures {
    pub images: Vec<GpuImage>,
    pub texels: Vec<u32>,
    pub srgb_lut: Vec<f32>,
}

impl Textures {
    /// Packs `images` (in material-index order) into one texel array.
    pub fn new(images: &[Image]) -> Textures {
        Textures::pack(images.iter().collect())
    }

    /// As [`Textures::new`], taking the images: each one's texels are freed as soon as they are
    /// copied into the one array.
    pub fn from_images(images: Vec<Image>) -> Textures {
        Textures::pack(images)
    }

    fn pack<B: std::borrow::Borrow<Image>>(images: Vec<B>) -> Textures {
        if images.is_empty() {
            return Textures::default();
        }
        let mut table = Vec::with_capacity(images.len());
        let total = images.iter().map(|i| i.borrow().texels.len()).sum();
        let mut texels = Vec::with_capacity(total);
        for img in images {
            let img = img.borrow();
            table.push(GpuImage {
                offset: texels.len() as u32,
                width: img.width,
                height: img.height,
                _pad: 0,
            });
            texels.extend_from_slice(&img.texels);
        }
        Textures {
            images: table,
            texels,
            srgb_lut: srgb_lut(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.images.is_empty()
    }

    /// Bytes of the three tables.
    pub fn bytes(&self) -> u64 {
        use std::mem::size_of_val;
        (size_of_val(self.texels.as_slice())
            + size_of_val(self.images.as_slice())
            + size_of_val(self.srgb_lut.as_slice())) as u64
    }
}

/// sRGB-encoded 8-bit value → linear, computed in f64 and rounded once.
pub fn srgb_lut() -> Vec<f32> {
    (0..256)
        .map(|i| {
            let c = i as f64 / 255.0;
            (if c <= 0.04045 {
                c / 12.92
            } else {
                ((c + 0.055) / 1.055).powf(2.4)
            }) as f32
        })
        .collect()
}

/// Wrap mode codes of [`GpuMaterial::sampler_bits`].
pub const WRAP_REPEAT: u32 = 0;
pub const WRAP_CLAMP: u32 = 1;
pub const WRAP_MIRROR: u32 = 2;

/// Texel index along one axis of size `n` for integer coordinate `i`.
#[inline]
pub fn wrap(i: i32, n: i32, mode: u32) -> i32 {
    match mode {
        WRAP_CLAMP => i.clamp(0, n - 1),
        WRAP_MIRROR => {
            let m = i.rem_euclid(2 * n);
            if m >= n {
                2 * n - 1 - m
            } else {
                m
            }
        }
        _ => i.rem_euclid(n),
    }
}

/// Texel coordinate as an integer, saturating far outside the texture (and 0 for NaN).
#[inline]
fn to_index(x: f32) -> i32 {
    let x = if x.is_nan() {
        0.0
    } else {
        x.clamp(-16_777_216.0, 16_777_216.0)
    };
    x as i32
}

#[inline]
fn texel(tex: &Textures, img: &GpuImage, x: i32, y: i32) -> Vec4 {
    let t = tex.texels[(img.offset + y as u32 * img.width + x as u32) as usize];
    let lut = &tex.srgb_lut;
    Vec4::new(
        lut[(t & 0xff) as usize],
        lut[((t >> 8) & 0xff) as usize],
        lut[((t >> 16) & 0xff) as usize],
        // Alpha is linear in glTF.
        ((t >> 24) & 0xff) as f32 / 255.0,
    )
}

/// Linear RGBA of image `image` at texture coordinate `uv` (v = 0 is the image's top row).
pub fn sample(tex: &Textures, image: u32, sampler: u32, uv: Vec2) -> Vec4 {
    let img = &tex.images[image as usize];
    let (w, h) = (img.width as i32, img.height as i32);
    let (ws, wt) = (sampler & 3, (sampler >> 2) & 3);
    let x = uv.x * img.width as f32;
    let y = uv.y * img.height as f32;
    if sampler & 16 == 0 {
        let (ix, iy) = (to_index(x.floor()), to_index(y.floor()));
        return texel(tex, img, wrap(ix, w, ws), wrap(iy, h, wt));
    }
    // Bilinear between the four texel centres around (x, y).
    let (fx, fy) = (x - 0.5, y - 0.5);
    let (x0f, y0f) = (fx.floor(), fy.floor());
    let (tx, ty) = (fx - x0f, fy - y0f);
    let (x0, y0) = (to_index(x0f), to_index(y0f));
    let (xa, xb) = (wrap(x0, w, ws), wrap(x0.saturating_add(1), w, ws));
    let (ya, yb) = (wrap(y0, h, wt), wrap(y0.saturating_add(1), h, wt));
    let top = texel(tex, img, xa, ya) * (1.0 - tx) + texel(tex, img, xb, ya) * tx;
    let bottom = texel(tex, img, xa, yb) * (1.0 - tx) + texel(tex, img, xb, yb) * tx;
    top * (1.0 - ty) + bottom * ty
}

/// The transformed texture coordinate of a textured triangle at barycentrics `b`.
#[inline]
pub fn interpolate_uv(m: &GpuMaterial, uv: &GpuUv, b: [f32; 3]) -> Vec2 {
    uv_at(uv, b, &m.uv_row0[..3], &m.uv_row1[..3])
}

/// The texture coordinate at barycentrics `b` through the 2×3 transform of rows `r0`, `r1`.
#[inline]
fn uv_at(uv: &GpuUv, b: [f32; 3], r0: &[f32], r1: &[f32]) -> Vec2 {
    let p = b[0] * Vec2::from(uv.uv0) + b[1] * Vec2::from(uv.uv1) + b[2] * Vec2::from(uv.uv2);
    Vec2::new(
        r0[0] * p.x + r0[1] * p.y + r0[2],
        r1[0] * p.x + r1[1] * p.y + r1[2],
    )
}

/// Linear RGBA base colour of material `m` (factor × texture) at barycentrics `b` of a triangle
/// with texture coordinates `uv` (`None`: untextured triangle).
pub fn base_color(tex: &Textures, m: &GpuMaterial, uv: Option<&GpuUv>, b: [f32; 3]) -> Vec4 {
    let factor = Vec4::from(m.base_color);
    match uv {
        Some(uv) if m.texture != INVALID_INDEX => {
            factor * sample(tex, m.texture, m.sampler_bits, interpolate_uv(m, uv, b))
        }
        _ => factor,
    }
}

/// Linear emitted radiance of material `m` (factor × emissive texture RGB) at barycentrics `b`
/// of a triangle with texture coordinates `uv` (the emissive texture shares the base colour's
/// coordinate set; the loader sees to it).
#[inline]
pub fn emission(tex: &Textures, m: &GpuMaterial, uv: Option<&GpuUv>, b: [f32; 3]) -> Vec3 {
    let factor = Vec3::from(m.emissive);
    match uv {
        Some(uv) if m.emissive_texture != INVALID_INDEX => {
            let st = uv_at(uv, b, &m.emissive_uv_row0, &m.emissive_uv_row1);
            factor * sample(tex, m.emissive_texture, m.emissive_sampler_bits, st).truncate()
        }
        _ => factor,
    }
}
