//! Texture sampling, shared step for step with `shaders/texture.wgsl`: level 0's sRGB decoded
//! through one 256-entry table (built here, uploaded to the GPU) and the mip levels' 10-bit
//! square roots by a square ([`mip_channel`]), wrap modes, nearest, bilinear and trilinear
//! filtering, the texture transform, and the alpha-mask test.
//!
//! Level of detail comes from ray cones (Akenine-Möller, Nilsson, Andersson, Barré-Brisebois,
//! Toth and Karras, "Texture Level of Detail Strategies for Real-Time Ray Tracing", Ray Tracing
//! Gems, 2019, §20.3.4): an eye ray's cone is one pixel wide at distance 1 (its spread) and
//! λ = Δ + log2(width at t) − log2|cos θ| + ½·log2(texels · |det T|), with Δ the triangle's
//! ½·log2(uv area / world area) ([`lod_bias`], precomputed per triangle), θ between the ray and
//! the geometric normal, and T the texture transform. The logarithms are [`log2_approx`]: plain
//! multiplies and adds, so the GPU gets the same bits as the CPU.
//!
//! Mip chains are built at load in linear light (2 × 2 box, 3 texels wide at an odd edge) for
//! the images a scene samples, only with [`TextureFilter::Trilinear`]; they keep no alpha. Alpha
//! tests read level 0 whatever the filter, so what a ray hits never depends on it.

use std::ops::{Add, Mul};

use glam::{Vec2, Vec3, Vec4};
use rayon::prelude::*;

use crate::layout::{GpuImage, GpuMaterial, GpuTriangle, INVALID_INDEX};
use crate::scene::Image;

/// How textures are filtered.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum TextureFilter {
    /// The nearest texel of level 0, whatever the file's sampler says.
    Nearest,
    /// Level 0 with the sampler's magnification filter (bilinear unless the file asks for
    /// nearest): no mip chain.
    Bilinear,
    /// Ray-cone level of detail on a mip chain: bilinear on the two nearest levels, blended;
    /// where a texel covers more than the ray's footprint, level 0 as [`Bilinear`] reads it.
    ///
    /// [`Bilinear`]: TextureFilter::Bilinear
    #[default]
    Trilinear,
}

/// The footprint of an eye ray: `width + spread · t` wide at distance t. The camera's
/// [`CameraFrame::cone`](crate::camera::CameraFrame::cone) gives its rays'.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RayCone {
    pub width: f32,
    pub spread: f32,
}

impl RayCone {
    /// No footprint: textures read at level 0 (rays that are not a camera's).
    pub const POINT: RayCone = RayCone {
        width: 0.0,
        spread: 0.0,
    };
}

/// The level of detail of a ray without a footprint: far below every level, so level 0.
pub const NO_LOD: f32 = -1.0e30;

/// Coefficients of log2(1 + y) ≈ y·(c1 + y·(c2 + y·(c3 + y·(c4 + y·c5)))) on [0, 1), a least-
/// squares fit within 2.2 × 10⁻⁵ that is exactly 0 at y = 0 (powers of two are exact).
pub const LOG2_POLY: [f32; 5] = [
    1.441_740_3,
    -0.707_770_2,
    0.412_344_25,
    -0.190_319_05,
    0.044_004_7,
];

/// log2(x) within 2.2 × 10⁻⁵ from the float's exponent and a polynomial in its mantissa: plain
/// f32 multiplies and adds, which WGSL evaluates to the same bits (a GPU's builtin `log2` need not
/// round like Rust's). 0, negatives, subnormals and NaN give −128; +∞ gives 128.
#[inline(always)]
pub fn log2_approx(x: f32) -> f32 {
    if x.is_nan() || x < f32::MIN_POSITIVE {
        return -128.0;
    }
    let bits = x.min(f32::MAX).to_bits();
    let e = (bits >> 23) as i32 - 127;
    let y = f32::from_bits((bits & 0x007f_ffff) | 0x3f80_0000) - 1.0;
    let [c1, c2, c3, c4, c5] = LOG2_POLY;
    e as f32 + y * (c1 + y * (c2 + y * (c3 + y * (c4 + y * c5))))
}

/// Δ = ½·log2(uv area / world area) of a triangle (f64, computed once at load); a triangle
/// without uv area reads level 0 (−64), one without world area is never hit (0).
pub fn lod_bias(uv: [Vec2; 3], world: [Vec3; 3]) -> f32 {
    let (a, b, c) = (uv[0].as_dvec2(), uv[1].as_dvec2(), uv[2].as_dvec2());
    let uv_area = (b - a).perp_dot(c - a).abs();
    let (p, q, r) = (
        world[0].as_dvec3(),
        world[1].as_dvec3(),
        world[2].as_dvec3(),
    );
    let world_area = (q - p).cross(r - p).length();
    if !(world_area > 0.0 && world_area.is_finite()) {
        return 0.0;
    }
    if uv_area <= 0.0 || uv_area.is_nan() {
        return -64.0;
    }
    (0.5 * (uv_area / world_area).log2()).clamp(-64.0, 64.0) as f32
}

/// The texture coordinates of a triangle's three corners (read through its shading vertices).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TriangleUv(pub [[f32; 2]; 3]);

/// The level-of-detail terms a hit at distance `t` along `dir` on textured triangle `tri`
/// shares among its textures: Δ + log2(width at t) − ½·log2(cos² θ). [`NO_LOD`] for a cone
/// without width.
#[inline]
pub fn surface_lod(cone: RayCone, t: f32, tri: &GpuTriangle, dir: Vec3) -> f32 {
    cone_lod(
        cone,
        t,
        [tri.v0, tri.v1, tri.v2],
        tri.lod_bias,
        dir.to_array(),
    )
}

/// [`surface_lod`] of the triangle with vertices `v` and Δ `lod_bias`, in plain f32 arithmetic
/// (glam's operation order) so a loop over a packet's lanes vectorises; branch-free but for
/// selects.
#[inline(always)]
pub fn cone_lod(cone: RayCone, t: f32, v: [[f32; 3]; 3], lod_bias: f32, dir: [f32; 3]) -> f32 {
    let w = cone.width + cone.spread * t;
    let e1 = [v[1][0] - v[0][0], v[1][1] - v[0][1], v[1][2] - v[0][2]];
    let e2 = [v[2][0] - v[0][0], v[2][1] - v[0][1], v[2][2] - v[0][2]];
    let n = [
        e1[1] * e2[2] - e2[1] * e1[2],
        e1[2] * e2[0] - e2[2] * e1[0],
        e1[0] * e2[1] - e2[0] * e1[1],
    ];
    let dot = |a: [f32; 3], b: [f32; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    let nd = dot(n, dir);
    // Grazing hits are capped at cos² = 10⁻⁸ (13.3 levels); so is a NaN (a normal that
    // overflows), by a compare that WGSL evaluates alike (its `max` of a NaN is not defined).
    let c = nd * nd / (dot(n, n) * dot(dir, dir));
    let cos2 = if c >= 1.0e-8 { c } else { 1.0e-8 };
    let lod = lod_bias + log2_approx(w) - 0.5 * log2_approx(cos2);
    if w.is_nan() || w <= 0.0 {
        NO_LOD
    } else {
        lod
    }
}

/// Texels of the levels ≥ 1 of a `width` × `height` image's chain.
fn chain_texels(width: u32, height: u32) -> usize {
    let (mut w, mut h, mut sum) = (width, height, 0);
    for _ in 1..mip_levels(width, height) {
        (w, h) = ((w / 2).max(1), (h / 2).max(1));
        sum += (w * h) as usize;
    }
    sum
}

/// Levels of a `width` × `height` image's full chain down to 1 × 1 (each halves, rounding down).
#[inline]
pub fn mip_levels(width: u32, height: u32) -> u32 {
    32 - width.max(height).max(1).leading_zeros()
}

/// The texels of one level below the `w` × `h` level `src`, averaged in linear light (each
/// source texel's RGB by `decode`) and stored as mip codes ([`mip_texel`]): texel (x, y) covers
/// (2x, 2y) to (2x + 1, 2y + 1), and the last one of an odd row or column also its third
/// neighbour, so every source texel counts.
#[inline(always)]
fn downsample(
    src: &[u32],
    w: u32,
    h: u32,
    decode: impl Fn(u32) -> [f32; 3] + Copy,
    out: &mut [u32],
) {
    let (nw, nh) = ((w / 2).max(1), (h / 2).max(1));
    let (xs, ys) = (spans(w), spans(h));
    assert_eq!(out.len(), (nw * nh) as usize, "the level below {w} × {h}");
    let w = w as usize;
    // Output texels of a row whose span is 2 × 2 (all but an odd row's or column's last).
    let pairs = if w.is_multiple_of(2) { nw } else { nw - 1 } as usize;
    for (&(y0, y1), out) in ys.iter().zip(out.chunks_exact_mut(nw as usize)) {
        let mut x_from = 0;
        if y1 - y0 == 2 {
            // `span_average` for a 2 × 2 span, written out: the same sums in the same order, so
            // the same bits, in a loop without the spans' bookkeeping (a third faster).
            let (r0, r1) = (&src[y0 * w..][..w], &src[(y0 + 1) * w..][..w]);
            for (x, o) in out[..pairs].iter_mut().enumerate() {
                let t = [r0[2 * x], r0[2 * x + 1], r1[2 * x], r1[2 * x + 1]].map(decode);
                let c = |k: usize| t[0][k] + t[1][k] + t[2][k] + t[3][k];
                *o = mip_texel([c(0), c(1), c(2)], 4);
            }
            x_from = pairs;
        }
        for (&x, o) in xs[x_from..].iter().zip(&mut out[x_from..]) {
            *o = span_average(src, w, x, (y0, y1), decode);
        }
    }
}

crate::cpu::simd::simd_variants! {
    /// [`downsample`] of a level 0 (sRGB through `lut`), compiled for the widest vectors the CPU
    /// has (the table reads become gathers).
    fn downsample_srgb(src: &[u32], w: u32, h: u32, lut: &[f32; 256], out: &mut [u32]) {
        downsample(src, w, h, |t| srgb_rgb(t, lut), out)
    }
}

crate::cpu::simd::simd_variants! {
    /// [`downsample`] of a mip level (its codes), compiled for the widest vectors the CPU has.
    fn downsample_mip(src: &[u32], w: u32, h: u32, out: &mut [u32]) {
        downsample(src, w, h, mip_rgb, out)
    }
}

/// The source texels [lo, hi) each texel of the level below an `n`-texel side covers: texel i
/// covers 2i and 2i + 1, and the last of an odd side also the third neighbour.
fn spans(n: u32) -> Vec<(usize, usize)> {
    let nn = (n / 2).max(1);
    (0..nn)
        .map(|i| {
            let lo = (2 * i).min(n - 1);
            let hi = if i + 1 == nn { n } else { (2 * i + 2).min(n) };
            (lo as usize, hi as usize)
        })
        .collect()
}

/// The texel of the level below averaging source texels [x0, x1) × [y0, y1) of `src` (`w`
/// wide) in linear light, row by row: [`downsample`]'s rule for any span.
fn span_average(
    src: &[u32],
    w: usize,
    (x0, x1): (usize, usize),
    (y0, y1): (usize, usize),
    decode: impl Fn(u32) -> [f32; 3],
) -> u32 {
    let mut sum = [0f32; 3];
    for row in src[y0 * w..y1 * w].chunks_exact(w) {
        for &t in &row[x0..x1] {
            let c = decode(t);
            for k in 0..3 {
                sum[k] += c[k];
            }
        }
    }
    mip_texel(sum, ((y1 - y0) * (x1 - x0)) as u32)
}

/// `GpuImage::first_mip` of a mip level's table entry (levels ≥ 1): what tells a reader that the
/// level's texels are mip codes ([`mip_rgb`]) rather than sRGB RGBA8. A level 0's entry never
/// holds it (its chain's index is past every level 0, or [`INVALID_INDEX`]).
pub const MIP_LEVEL: u32 = 0;

/// The largest code of a mip texel's channel: 10 bits each, red in bits 0–9, green 10–19, blue
/// 20–29 (a mip level keeps no alpha: alpha tests read level 0).
pub const MIP_CODE_MAX: u32 = 1023;

/// 1 / [`MIP_CODE_MAX`] in f32: channel code c decodes to (c · `MIP_CODE_SCALE`)².
pub const MIP_CODE_SCALE: f32 = 1.0 / MIP_CODE_MAX as f32;

/// Whether table entry `img` is a mip level (its texels mip codes).
#[inline(always)]
pub fn is_mip_level(img: &GpuImage) -> bool {
    img.first_mip == MIP_LEVEL
}

/// Linear channel `c` (0 red, 1 green, 2 blue) of mip texel `t`: the square of its 10-bit code
/// over 1023. Square roots in 10 bits are finer than sRGB's 8 bits at every level of light
/// (a step of at most 2/1023 near white against sRGB's 9 × 10⁻³, and 10⁻⁶ near black against
/// 3 × 10⁻⁴), and decode with a multiply where sRGB needs a table read.
#[inline(always)]
pub fn mip_channel(t: u32, c: usize) -> f32 {
    let x = ((t >> (10 * c)) & MIP_CODE_MAX) as f32 * MIP_CODE_SCALE;
    x * x
}

/// Linear RGB of mip texel `t` ([`mip_channel`]).
#[inline(always)]
pub fn mip_rgb(t: u32) -> [f32; 3] {
    [mip_channel(t, 0), mip_channel(t, 1), mip_channel(t, 2)]
}

/// The mip texel of the average of `count` linear RGB values summing to `sum`: each channel's
/// square root rounded to the nearest of 1023 steps.
#[inline(always)]
fn mip_texel(sum: [f32; 3], count: u32) -> u32 {
    let k = 1.0 / count as f32;
    let code = |v: f32| {
        let c = ((v * k).sqrt() * MIP_CODE_MAX as f32 + 0.5).min(MIP_CODE_MAX as f32);
        // SAFETY: `c` is finite and in [0.5, MIP_CODE_MAX]: the square root is NaN, ±0 or
        // positive (+∞ included), so · MIP_CODE_MAX + 0.5 is NaN, at least 0.5 or +∞, and `min`
        // (which returns its non-NaN operand) maps NaN and +∞ to MIP_CODE_MAX. The conversion is
        // then the one `as` would make, without its saturation (a tenth of the mip build's
        // instructions, experiments.md).
        unsafe { c.to_int_unchecked::<u32>() }
    };
    code(sum[0]) | code(sum[1]) << 10 | code(sum[2]) << 20
}

/// [`Textures::srgb_table`] of table `lut`.
#[inline(always)]
fn fixed_table(lut: &[f32]) -> &[f32; 256] {
    lut.try_into()
        .expect("a textured scene's sRGB table has 256 entries")
}

/// Linear RGB of level-0 texel `t` (sRGB RGBA8) through `lut` ([`srgb_lut`]).
#[inline(always)]
fn srgb_rgb(t: u32, lut: &[f32; 256]) -> [f32; 3] {
    [
        lut[(t & 0xff) as usize],
        lut[((t >> 8) & 0xff) as usize],
        lut[((t >> 16) & 0xff) as usize],
    ]
}

/// The images as both engines read them: an image table (levels 0 in material-index order, then
/// the mip levels), the texels of every level back to back (levels 0 packed sRGB RGBA8 as the
/// files hold them, levels ≥ 1 mip codes of linear RGB, [`mip_rgb`]), and the sRGB → linear
/// table; and the alpha planes only the CPU reads. All empty when untextured.
#[derive(Clone, Debug, Default)]
pub struct Textures {
    pub images: Vec<GpuImage>,
    pub texels: Vec<u32>,
    pub srgb_lut: Vec<f32>,
    /// Seconds spent building the mip chains.
    pub mip_seconds: f64,
    /// Level 0's alpha bytes of the images alpha tests read ([`Textures::add_alpha_planes`]),
    /// one after the other, and where each image's starts (by image; [`INVALID_INDEX`] for
    /// the others). The CPU's alpha test reads these: a plane is a quarter of its image's
    /// bytes, so more of it stays in cache between the scattered reads of a cut-out surface.
    pub alpha: Vec<u8>,
    pub alpha_offset: Vec<u32>,
}

impl Textures {
    /// Packs `images` (in material-index order) into one texel array.
    pub fn new(images: &[Image], filter: TextureFilter) -> Textures {
        Textures::pack(images.iter().collect(), filter)
    }

    /// As [`Textures::new`], taking the images: each one's texels are freed as soon as they are
    /// copied into the one array.
    pub fn from_images(images: Vec<Image>, filter: TextureFilter) -> Textures {
        Textures::pack(images, filter)
    }

    fn pack<B: std::borrow::Borrow<Image>>(images: Vec<B>, filter: TextureFilter) -> Textures {
        if images.is_empty() {
            return Textures::default();
        }
        let mut table = Vec::with_capacity(images.len());
        let total: usize = images.iter().map(|i| i.borrow().texels.len()).sum();
        // Room for the mip chains too (a third more for square images), so they are written in
        // place.
        let mips = if filter == TextureFilter::Trilinear {
            images
                .iter()
                .map(|i| chain_texels(i.borrow().width, i.borrow().height))
                .sum()
        } else {
            0
        };
        // The loader's limit on a scene's images keeps every index a signed 32-bit one, as the
        // packet path's gathers take them (a scene built in code past it panics here).
        assert!(
            total + mips <= i32::MAX as usize,
            "{} texels with mip chains: beyond 2^31",
            total + mips
        );
        let mut texels = Vec::with_capacity(total + mips);
        for img in images {
            let img = img.borrow();
            table.push(GpuImage {
                offset: texels.len() as u32,
                width: img.width,
                height: img.height,
                first_mip: INVALID_INDEX,
            });
            texels.extend_from_slice(&img.texels);
        }
        let mut tex = Textures {
            images: table,
            texels,
            srgb_lut: srgb_lut(),
            mip_seconds: 0.0,
            alpha: Vec::new(),
            alpha_offset: Vec::new(),
        };
        if filter == TextureFilter::Trilinear {
            tex.build_mips();
        }
        tex
    }

    /// Appends every image's mip chain (levels ≥ 1, built in parallel) and links it from the
    /// image's level 0. The levels are written in place: the table and the texel array are
    /// sized first, then each chain fills its own slice of the array.
    fn build_mips(&mut self) {
        let t0 = std::time::Instant::now();
        let base = self.texels.len();
        let level0 = self.images.len();
        // The table entries of every level ≥ 1, chain after chain, back to back after the
        // levels 0.
        let mut next = base;
        for i in 0..level0 {
            let (mut w, mut h) = (self.images[i].width, self.images[i].height);
            let levels = mip_levels(w, h);
            if levels > 1 {
                self.images[i].first_mip = self.images.len() as u32;
            }
            for _ in 1..levels {
                (w, h) = ((w / 2).max(1), (h / 2).max(1));
                self.images.push(GpuImage {
                    offset: next as u32,
                    width: w,
                    height: h,
                    first_mip: MIP_LEVEL,
                });
                next += (w * h) as usize;
            }
        }
        self.texels.resize(next, 0);
        let (levels0, mut rest) = self.texels.split_at_mut(base);
        let mut jobs = Vec::new();
        for img in &self.images[..level0] {
            if img.first_mip == INVALID_INDEX {
                continue;
            }
            let first = img.first_mip as usize;
            let chain = &self.images[first..first + mip_levels(img.width, img.height) as usize - 1];
            let len: usize = chain.iter().map(|l| (l.width * l.height) as usize).sum();
            let (mine, tail) = rest.split_at_mut(len);
            rest = tail;
            jobs.push((img, chain, mine));
        }
        // The field, not `srgb_table`: the texel array is borrowed for writing here.
        let lut = fixed_table(&self.srgb_lut);
        jobs.into_par_iter().for_each(|(img, chain, mut dst)| {
            // Each level reads the one above it, written just before in the same slice: level 1
            // decodes level 0's sRGB, the others their mip codes.
            let start = img.offset as usize;
            let mut src: &[u32] = &levels0[start..start + (img.width * img.height) as usize];
            let (mut w, mut h) = (img.width, img.height);
            for (k, level) in chain.iter().enumerate() {
                let (out, tail) =
                    std::mem::take(&mut dst).split_at_mut((level.width * level.height) as usize);
                if k == 0 {
                    downsample_srgb(src, w, h, lut, out);
                } else {
                    downsample_mip(src, w, h, out);
                }
                (src, dst) = (out, tail);
                (w, h) = (level.width, level.height);
            }
        });
        self.mip_seconds = t0.elapsed().as_secs_f64();
    }

    pub fn is_empty(&self) -> bool {
        self.images.is_empty()
    }

    /// The sRGB → linear table ([`srgb_lut`]) as an array of its fixed size, whose reads need
    /// no bounds check (a slice's checks had kept the mip downsampling from vectorising).
    /// Panics for tables of untextured scenes, which are empty.
    #[inline(always)]
    pub fn srgb_table(&self) -> &[f32; 256] {
        fixed_table(&self.srgb_lut)
    }

    /// Copies level 0's alpha of each image an alpha-masked material of `materials` samples
    /// into its alpha plane.
    pub fn add_alpha_planes(&mut self, materials: &[GpuMaterial]) {
        self.alpha_offset = vec![INVALID_INDEX; self.images.len()];
        for m in materials {
            let i = m.texture as usize;
            if m.alpha_mode != crate::layout::ALPHA_MASK
                || m.texture == INVALID_INDEX
                || self.alpha_offset[i] != INVALID_INDEX
            {
                continue;
            }
            let img = &self.images[i];
            self.alpha_offset[i] = self.alpha.len() as u32;
            let level0 = &self.texels[img.offset as usize..][..(img.width * img.height) as usize];
            self.alpha.extend(level0.iter().map(|t| (t >> 24) as u8));
        }
    }

    /// Bytes of the tables: texels, images, the sRGB table and the alpha planes.
    pub fn bytes(&self) -> u64 {
        use std::mem::size_of_val;
        (size_of_val(self.texels.as_slice())
            + size_of_val(self.images.as_slice())
            + size_of_val(self.srgb_lut.as_slice())
            + size_of_val(self.alpha.as_slice())
            + size_of_val(self.alpha_offset.as_slice())) as u64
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

/// Texel index along one axis of size `n` for integer coordinate `i`. The packet path's
/// `wrap_by_select` gives the same index where `wraps_by_select` says so (a `match` here:
/// routing this scalar path through those selects measured 1–2 % slower textured).
#[inline(always)]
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
        // A power of two (every level of most scenes' images) needs no division.
        _ if n & (n - 1) == 0 => i & (n - 1),
        _ => i.rem_euclid(n),
    }
}

/// [`wrap`] for the modes that need no division (clamp, and repeat on a power of two), as
/// selects that vectorise; [`wraps_by_select`] says which.
#[inline(always)]
fn wrap_by_select(i: i32, n: i32, mode: u32) -> i32 {
    // Not `clamp`: its assertion (n ≥ 1) would stop the packet loop from vectorising.
    if mode == WRAP_CLAMP {
        i.max(0).min(n - 1)
    } else {
        i & (n - 1)
    }
}

/// Whether [`wrap_by_select`] is [`wrap`] for this mode and size (else it still returns an
/// index in 0..n, which the packet path replaces).
#[inline(always)]
fn wraps_by_select(n: u32, mode: u32) -> bool {
    mode == WRAP_CLAMP || (mode != WRAP_MIRROR && n & (n - 1) == 0)
}

/// Index in the texel array of texel (x, y) of the level at `offset`, `width` texels wide.
#[inline(always)]
fn texel_index(offset: u32, width: u32, x: i32, y: i32) -> u32 {
    offset + y as u32 * width + x as u32
}

/// Texel coordinate as an integer, saturating far outside the texture (and 0 for NaN).
#[inline(always)]
fn to_index(x: f32) -> i32 {
    let x = if x.is_nan() {
        0.0
    } else {
        x.clamp(-16_777_216.0, 16_777_216.0)
    };
    // SAFETY: `x` is finite and within ±2²⁴ here, so it converts to an i32 exactly as `as`
    // would. (`as` saturates, and LLVM turns that into one scalar conversion per lane: an
    // eighth of a textured packet's shading under `perf`.)
    unsafe { x.to_int_unchecked() }
}

/// The first texel a sample at texel coordinate `x` reads along one axis (before wrapping) and
/// the weight of the next: bilinear between the two texel centres around `x`; nearest, the
/// texel holding `x` at weight 0 (its footprint reads it four times).
#[inline(always)]
fn first_texel(x: f32, bilinear: bool) -> (i32, f32) {
    let fx = if bilinear { x - 0.5 } else { x };
    let x0 = fx.floor();
    (to_index(x0), if bilinear { fx - x0 } else { 0.0 })
}

/// `a · (1 − f) + b · f`: the one blend every filter step uses (per channel, or on a Vec4 of
/// channels: the same f32 operations), so the scalar and the packet paths cannot drift.
#[inline(always)]
fn lerp<T: Copy + Mul<f32, Output = T> + Add<Output = T>>(a: T, b: T, f: f32) -> T {
    a * (1.0 - f) + b * f
}

/// The bilinear blend of footprint corners `c` (top-left, top-right, bottom-left,
/// bottom-right): first along x by `tx`, then along y by `ty`.
#[inline(always)]
fn bilerp<T: Copy + Mul<f32, Output = T> + Add<Output = T>>(c: [T; 4], tx: f32, ty: f32) -> T {
    lerp(lerp(c[0], c[1], tx), lerp(c[2], c[3], tx), ty)
}

/// The four texels one sample of one level reads and its bilinear weights: top-left, top-right,
/// bottom-left, bottom-right, blended by (`tx`, `ty`) as [`Footprint::blend`] does. A nearest
/// sample reads one texel four times with weights 0, which blends to that texel exactly.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Footprint {
    pub texels: [u32; 4],
    pub tx: f32,
    pub ty: f32,
    /// Whether the texels are a mip level's codes ([`mip_rgb`]) rather than sRGB RGBA8.
    pub mip: bool,
}

impl Footprint {
    /// The footprint of level `img` at texture coordinate `uv` (v = 0 is the image's top row)
    /// with the sampler's wrap modes and filter (bit 4: bilinear).
    #[inline(always)]
    pub fn new(tex: &Textures, img: &GpuImage, sampler: u32, uv: Vec2) -> Footprint {
        let (texels, tx, ty) = corners(img, sampler, uv, |k| tex.texels[k]);
        let mip = is_mip_level(img);
        Footprint {
            texels,
            tx,
            ty,
            mip,
        }
    }

    /// Linear RGBA: the texels decoded (level 0 through `lut`, sRGB → linear, its alpha linear
    /// as in glTF; a mip level's codes squared, alpha 1) and blended, first along x, then
    /// along y.
    #[inline(always)]
    pub fn blend(&self, lut: &[f32; 256]) -> Vec4 {
        let c = self.texels.map(|t| {
            if self.mip {
                Vec3::from(mip_rgb(t)).extend(1.0)
            } else {
                Vec3::from(srgb_rgb(t, lut)).extend(alpha_of((t >> 24) as u8))
            }
        });
        bilerp(c, self.tx, self.ty)
    }

    /// The alpha of [`Footprint::blend`] alone (the same operations on that channel) at level
    /// 0, the only level that keeps alpha.
    #[inline(always)]
    pub fn alpha(&self) -> f32 {
        debug_assert!(!self.mip, "a mip level keeps no alpha");
        let c = self.texels.map(|t| alpha_of((t >> 24) as u8));
        bilerp(c, self.tx, self.ty)
    }
}

/// The four texels (top-left, top-right, bottom-left, bottom-right) that a sample of level
/// `img` at `uv` reads through `fetch` (given each one's index in the level's array, whose
/// first texel is at `img.offset`), and its bilinear weights: [`Footprint::new`]'s rule, for
/// the texel array and for an alpha plane alike.
#[inline(always)]
fn corners<T>(
    img: &GpuImage,
    sampler: u32,
    uv: Vec2,
    fetch: impl Fn(usize) -> T,
) -> ([T; 4], f32, f32) {
    let (w, h) = (img.width as i32, img.height as i32);
    let (ws, wt) = (sampler & 3, (sampler >> 2) & 3);
    let bilinear = sampler & 16 != 0;
    let (x0, tx) = first_texel(uv.x * img.width as f32, bilinear);
    let (y0, ty) = first_texel(uv.y * img.height as f32, bilinear);
    let at = |x: i32, y: i32| fetch(texel_index(img.offset, img.width, x, y) as usize);
    let (xa, ya) = (wrap(x0, w, ws), wrap(y0, h, wt));
    let (xb, yb) = if bilinear {
        (
            wrap(x0.saturating_add(1), w, ws),
            wrap(y0.saturating_add(1), h, wt),
        )
    } else {
        (xa, ya)
    };
    ([at(xa, ya), at(xb, ya), at(xa, yb), at(xb, yb)], tx, ty)
}

/// The alpha of an alpha byte, as [`Footprint::blend`] decodes it.
#[inline(always)]
fn alpha_of(byte: u8) -> f32 {
    byte as f32 / 255.0
}

/// The two levels one lookup blends, the sampler it reads them with and the weight of the
/// second: level 0 with the sampler's filter where λ ≤ 0 or without a mip chain (`b` is `a`,
/// `f` 0), else bilinear on levels ⌊λ⌋ and ⌊λ⌋ + 1 blended by the fraction (the last level for
/// λ beyond it).
struct Levels<'a> {
    a: &'a GpuImage,
    b: &'a GpuImage,
    sampler: u32,
    f: f32,
}

impl<'a> Levels<'a> {
    #[inline(always)]
    fn at_lambda(tex: &'a Textures, image: u32, sampler: u32, lambda: f32) -> Levels<'a> {
        let img = &tex.images[image as usize];
        let c = LevelChoice::new(image, img, lambda);
        Levels {
            a: &tex.images[c.a as usize],
            b: &tex.images[c.b as usize],
            sampler: if c.mipped { sampler | 16 } else { sampler },
            f: c.f,
        }
    }
}

/// [`Levels`]' choice as plain numbers, so the packet path computes it for every lane at once
/// (branch-free: both arms are computed and one selected): the table indices of the two levels,
/// the second's weight, and whether the lookup reads the mip chain (bilinear) or level 0 with
/// the sampler's filter.
#[derive(Clone, Copy)]
struct LevelChoice {
    a: u32,
    b: u32,
    f: f32,
    mipped: bool,
}

impl LevelChoice {
    /// The choice for image `image` (level 0 `img`) at λ `lambda`.
    #[inline(always)]
    fn new(image: u32, img: &GpuImage, lambda: f32) -> LevelChoice {
        LevelChoice::of(image, img.first_mip, top_level(img), lambda)
    }

    /// [`LevelChoice::new`] from the image's first mip index and last level's number.
    #[inline(always)]
    fn of(image: u32, first_mip: u32, top: u32, lambda: f32) -> LevelChoice {
        // `lambda > 0` is false for NaN: level 0, as for λ ≤ 0 or no chain.
        let mipped = first_mip != INVALID_INDEX && lambda > 0.0;
        let l = lambda.min(top as f32);
        let l0 = l.floor();
        // 0 ≤ l0 ≤ top where mipped; the select keeps NaN and negatives out of the conversion.
        let k = to_index(if mipped { l0 } else { 0.0 }) as u32;
        // Wrapping: both arms are computed for every lane, also with no chain.
        let level = |k: u32| {
            if k == 0 {
                image
            } else {
                first_mip.wrapping_add(k.wrapping_sub(1))
            }
        };
        if mipped {
            LevelChoice {
                a: level(k),
                b: level((k + 1).min(top)),
                f: l - l0,
                mipped,
            }
        } else {
            LevelChoice {
                a: image,
                b: image,
                f: 0.0,
                mipped,
            }
        }
    }
}

/// The number of the last level of level 0 `img`'s full chain.
#[inline(always)]
fn top_level(img: &GpuImage) -> u32 {
    mip_levels(img.width, img.height) - 1
}

/// What one texture lookup reads: the footprints of the two levels it blends and the weight of
/// the second (`f`); a lookup of one level has `b == a` and `f == 0`, which blends to `a` exactly.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lookup {
    pub a: Footprint,
    pub b: Footprint,
    pub f: f32,
}

impl Lookup {
    /// The lookup of image `image` at texture coordinate `uv` for a footprint of level of detail
    /// `lod` (the surface's terms and the transform's; the image adds its own ½·log2(texels)):
    /// level 0 with the sampler's filter where λ ≤ 0 or without a mip chain, else bilinear on
    /// levels ⌊λ⌋ and ⌊λ⌋ + 1 blended by the fraction (the last level for λ beyond it).
    #[inline(always)]
    pub fn new(tex: &Textures, image: u32, sampler: u32, uv: Vec2, lod: f32) -> Lookup {
        let img = &tex.images[image as usize];
        let lambda = plus_half_log2(lod, texel_count(img));
        Lookup::at_lambda(tex, image, sampler, uv, lambda)
    }

    /// [`Lookup::new`] given λ, the level of detail with the image's term added.
    #[inline(always)]
    pub fn at_lambda(tex: &Textures, image: u32, sampler: u32, uv: Vec2, lambda: f32) -> Lookup {
        let l = Levels::at_lambda(tex, image, sampler, lambda);
        let a = Footprint::new(tex, l.a, l.sampler, uv);
        let b = if std::ptr::eq(l.a, l.b) {
            a
        } else {
            Footprint::new(tex, l.b, l.sampler, uv)
        };
        Lookup { a, b, f: l.f }
    }

    /// Linear RGBA: the two levels blended, `a · (1 − f) + b · f` (alpha is the texture's only
    /// where both are level 0: a mip level decodes to alpha 1).
    #[inline(always)]
    pub fn blend(&self, lut: &[f32; 256]) -> Vec4 {
        let a = self.a.blend(lut);
        // Exact: a · 1 + b · 0 = a (texels decode to finite values ≥ 0).
        if self.f == 0.0 {
            return a;
        }
        lerp(a, self.b.blend(lut), self.f)
    }
}

/// Linear RGBA (alpha as [`Lookup::blend`]'s) of image `image` at texture coordinate `uv` for
/// a footprint of level of detail `lod` ([`Lookup::new`]).
#[inline]
pub fn sample(tex: &Textures, image: u32, sampler: u32, uv: Vec2, lod: f32) -> Vec4 {
    Lookup::new(tex, image, sampler, uv, lod).blend(tex.srgb_table())
}

/// The transform's level-of-detail term ½·log2|det T| added to the surface's `lod`.
#[inline]
fn transformed_lod(lod: f32, r0: &[f32], r1: &[f32]) -> f32 {
    plus_half_log2(lod, transform_det(r0, r1))
}

/// |det T| of the 2×3 texture transform of rows `r0`, `r1`.
#[inline(always)]
fn transform_det(r0: &[f32], r1: &[f32]) -> f32 {
    (r0[0] * r1[1] - r0[1] * r1[0]).abs()
}

/// Texels of level `img`, as the level-of-detail term ½·log2(texels) reads them.
#[inline(always)]
fn texel_count(img: &GpuImage) -> f32 {
    img.width as f32 * img.height as f32
}

/// `lod` + ½·log2(`x`): each term a transform or an image adds to a level of detail.
#[inline(always)]
fn plus_half_log2(lod: f32, x: f32) -> f32 {
    lod + 0.5 * log2_approx(x)
}

/// The transformed texture coordinate of a textured triangle at barycentrics `b`.
#[inline]
pub fn interpolate_uv(m: &GpuMaterial, uv: &TriangleUv, b: [f32; 3]) -> Vec2 {
    uv_at(uv, b, &m.uv_row0[..3], &m.uv_row1[..3])
}

/// The texture coordinate at barycentrics `b` through the 2×3 transform of rows `r0`, `r1`.
#[inline]
fn uv_at(uv: &TriangleUv, b: [f32; 3], r0: &[f32], r1: &[f32]) -> Vec2 {
    let [u0, u1, u2] = uv.0.map(Vec2::from);
    let p = b[0] * u0 + b[1] * u1 + b[2] * u2;
    Vec2::new(
        r0[0] * p.x + r0[1] * p.y + r0[2],
        r1[0] * p.x + r1[1] * p.y + r1[2],
    )
}

/// Linear RGBA base colour (its alpha the texture's at level 0 only; see [`base_alpha`]) of
/// material `m` (factor × texture) at barycentrics `b` of a triangle with texture coordinates
/// `uv` (`None`: untextured triangle), for a footprint of level of detail `lod`
/// ([`surface_lod`]; [`NO_LOD`] reads level 0, as the alpha test does).
pub fn base_color(
    tex: &Textures,
    m: &GpuMaterial,
    uv: Option<&TriangleUv>,
    b: [f32; 3],
    lod: f32,
) -> Vec4 {
    let factor = Vec4::from(m.base_color);
    match uv {
        Some(uv) if m.texture != INVALID_INDEX => {
            let lod = transformed_lod(lod, &m.uv_row0, &m.uv_row1);
            factor
                * sample(
                    tex,
                    m.texture,
                    m.sampler_bits,
                    interpolate_uv(m, uv, b),
                    lod,
                )
        }
        _ => factor,
    }
}

/// The alpha of [`base_color`] at level 0 (what the alpha-mask test reads), without decoding
/// the colour.
#[inline]
pub fn base_alpha(tex: &Textures, m: &GpuMaterial, uv: Option<&TriangleUv>, b: [f32; 3]) -> f32 {
    match uv {
        Some(uv) if m.texture != INVALID_INDEX => {
            let img = &tex.images[m.texture as usize];
            let st = interpolate_uv(m, uv, b);
            let alpha = match tex.alpha_offset.get(m.texture as usize) {
                // The same texels' alpha bytes, from the image's plane.
                Some(&plane) if plane != INVALID_INDEX => {
                    let (plane, level0) = (plane as usize, img.offset as usize);
                    let (a, tx, ty) =
                        corners(img, m.sampler_bits, st, |k| tex.alpha[plane + (k - level0)]);
                    bilerp(a.map(alpha_of), tx, ty)
                }
                _ => Footprint::new(tex, img, m.sampler_bits, st).alpha(),
            };
            m.base_color[3] * alpha
        }
        _ => m.base_color[3],
    }
}

/// Linear emitted radiance of material `m` (factor × emissive texture RGB) at barycentrics `b`
/// of a triangle with texture coordinates `uv` (the emissive texture shares the base colour's
/// coordinate set; the loader sees to it), for a footprint of level of detail `lod`.
#[inline]
pub fn emission(
    tex: &Textures,
    m: &GpuMaterial,
    uv: Option<&TriangleUv>,
    b: [f32; 3],
    lod: f32,
) -> Vec3 {
    let factor = Vec3::from(m.emissive);
    match uv {
        Some(uv) if m.emissive_texture != INVALID_INDEX => {
            let (r0, r1) = (&m.emissive_uv_row0, &m.emissive_uv_row1);
            let st = uv_at(uv, b, r0, r1);
            let lod = transformed_lod(lod, r0, r1);
            factor * sample(tex, m.emissive_texture, m.emissive_sampler_bits, st, lod).truncate()
        }
        _ => factor,
    }
}

/// The base colours of a packet's lanes, in three steps: each lane's material and texture
/// coordinate one lane at a time ([`BaseColorLanes::set`], or [`BaseColorLanes::set_all`] for a
/// packet on one triangle); then [`BaseColorLanes::resolve`] computes every lane's λ together
/// (the logarithms vectorise), picks each lane's two levels, computes every lane's texel
/// indices and weights together, then fetches, decodes and blends the texels together (the
/// texel fetches, and sRGB table reads where a level 0 is read, become gathers, the weights
/// vectorise). Each lane gets the bits of [`base_color`]'s RGB: the same f32 operations in the
/// same order.
#[cfg_attr(test, derive(Debug))]
pub struct BaseColorLanes<const N: usize> {
    image: [u32; N],
    sampler: [u32; N],
    uv: [[f32; N]; 2],
    /// |det T| and the image's texel count, the two terms λ adds to a lane's level of detail.
    det: [f32; N],
    count: [f32; N],
    /// The image's first mip index and last level ([`LevelChoice::of`]).
    first_mip: [u32; N],
    top: [u32; N],
    /// Scratch of `resolve` (as its locals they measured 3–5 % slower): per level (a, b) and
    /// lane, the level's table index, first texel and size, whether the lane filters
    /// bilinearly; per level, footprint corner and lane, the texel's index; the lanes whose wrap
    /// modes need the scalar footprint; the weights and the level blend.
    level: [[u32; N]; 2],
    offset: [[u32; N]; 2],
    size: [[[u32; N]; 2]; 2],
    bilinear: [bool; N],
    index: [[[u32; N]; 4]; 2],
    slow: [bool; N],
    tx: [[f32; N]; 2],
    ty: [[f32; N]; 2],
    f: [f32; N],
    factor: [[f32; N]; 3],
    textured: [bool; N],
}

impl<const N: usize> Default for BaseColorLanes<N> {
    fn default() -> Self {
        BaseColorLanes {
            image: [0; N],
            sampler: [0; N],
            uv: [[0.0; N]; 2],
            det: [1.0; N],
            count: [1.0; N],
            // Image 0 without a chain: its level 0, in the table whenever a lane is textured.
            first_mip: [INVALID_INDEX; N],
            top: [0; N],
            level: [[0; N]; 2],
            offset: [[0; N]; 2],
            // Overwritten by every `resolve` (image 0's level 0 for a lane never textured).
            size: [[[1; N]; 2]; 2],
            bilinear: [false; N],
            index: [[[0; N]; 4]; 2],
            slow: [false; N],
            tx: [[0.0; N]; 2],
            ty: [[0.0; N]; 2],
            f: [0.0; N],
            factor: [[0.0; N]; 3],
            textured: [false; N],
        }
    }
}

impl<const N: usize> BaseColorLanes<N> {
    /// How many lanes [`BaseColorLanes::set`] or [`BaseColorLanes::set_all`] textured.
    #[cfg(test)]
    pub fn textured_lanes(&self) -> usize {
        self.textured.iter().filter(|&&t| t).count()
    }

    /// Starts a packet: no lane is textured until [`BaseColorLanes::set`] says so. The other
    /// arrays keep an earlier packet's values, which `resolve` reads only as valid inputs: an
    /// untextured lane's image is one of the table (the defaults' image 0 without a chain, or an
    /// earlier lookup's), so its levels and texel indices stay inside the arrays, and its result
    /// is the factor alone.
    #[inline(always)]
    pub fn clear(&mut self) {
        self.textured = [false; N];
    }

    /// Lane `i` looks up material `m` at barycentrics `b` of a triangle with texture
    /// coordinates `uv`, as [`base_color`] does.
    #[inline(always)]
    pub fn set(
        &mut self,
        i: usize,
        tex: &Textures,
        m: &GpuMaterial,
        uv: Option<&TriangleUv>,
        b: [f32; 3],
    ) {
        for c in 0..3 {
            self.factor[c][i] = m.base_color[c];
        }
        self.textured[i] = false;
        if let Some(uv) = uv.filter(|_| m.texture != INVALID_INDEX) {
            let st = interpolate_uv(m, uv, b);
            self.uv[0][i] = st.x;
            self.uv[1][i] = st.y;
            self.put_terms(i, LookupTerms::of(tex, m));
        }
    }

    /// Lane `i` reads a texture with `terms`.
    #[inline(always)]
    fn put_terms(&mut self, i: usize, terms: LookupTerms) {
        self.image[i] = terms.image;
        self.sampler[i] = terms.sampler;
        self.det[i] = terms.det;
        self.count[i] = terms.count;
        self.first_mip[i] = terms.first_mip;
        self.top[i] = terms.top;
        self.textured[i] = true;
    }

    /// [`BaseColorLanes::set`] for every lane at once, all on one triangle: lane `i` at
    /// barycentrics (`b[0][i]`, `b[1][i]`, `b[2][i]`). The material's and image's terms are read
    /// once, the texture coordinates interpolated across the lanes (the same operations as
    /// `set`'s, lane by lane).
    #[inline(always)]
    pub fn set_all(
        &mut self,
        tex: &Textures,
        m: &GpuMaterial,
        uv: Option<&TriangleUv>,
        b: &[[f32; N]; 3],
    ) {
        for c in 0..3 {
            self.factor[c] = [m.base_color[c]; N];
        }
        let Some(uv) = uv.filter(|_| m.texture != INVALID_INDEX) else {
            self.textured = [false; N];
            return;
        };
        let terms = LookupTerms::of(tex, m);
        // Lane i of five arrays: an index reads more plainly than a zip of them all.
        #[allow(clippy::needless_range_loop)]
        for i in 0..N {
            let st = interpolate_uv(m, uv, [b[0][i], b[1][i], b[2][i]]);
            self.uv[0][i] = st.x;
            self.uv[1][i] = st.y;
            self.put_terms(i, terms);
        }
    }

    /// Linear RGB of every lane into `out` (per channel, per lane), lane `i` at level of
    /// detail `lod[i]` ([`surface_lod`]).
    #[inline(always)]
    pub fn resolve(&mut self, tex: &Textures, lod: &[f32; N], out: &mut [[f32; N]; 3]) {
        if !self.textured.iter().any(|&t| t) {
            *out = self.factor;
            return;
        }
        let mut lambda = [0.0f32; N];
        for i in 0..N {
            lambda[i] = plus_half_log2(plus_half_log2(lod[i], self.det[i]), self.count[i]);
        }
        // Every lane's two levels at once ([`Levels::at_lambda`] lane by lane), then those
        // levels' entries of the image table (an untextured lane's are valid ones, see `clear`).
        for (i, &lambda) in lambda.iter().enumerate() {
            let c = LevelChoice::of(self.image[i], self.first_mip[i], self.top[i], lambda);
            self.level[0][i] = c.a;
            self.level[1][i] = c.b;
            self.bilinear[i] = c.mipped || self.sampler[i] & 16 != 0;
            self.f[i] = c.f;
        }
        for p in 0..2 {
            for i in 0..N {
                let img = tex.images.get(self.level[p][i] as usize);
                self.offset[p][i] = img.map_or(0, |m| m.offset);
                self.size[p][0][i] = img.map_or(1, |m| m.width);
                self.size[p][1][i] = img.map_or(1, |m| m.height);
            }
        }
        // Every lane's footprint at once ([`Footprint::new`] lane by lane, with the wrap modes
        // that need no division; `slow` marks the lanes redone below).
        self.slow = [false; N];
        for p in 0..2 {
            for i in 0..N {
                let (w, h) = (self.size[p][0][i], self.size[p][1][i]);
                let (ws, wt) = (self.sampler[i] & 3, (self.sampler[i] >> 2) & 3);
                let bilinear = self.bilinear[i];
                let (x0, tx) = first_texel(self.uv[0][i] * w as f32, bilinear);
                let (y0, ty) = first_texel(self.uv[1][i] * h as f32, bilinear);
                let xa = wrap_by_select(x0, w as i32, ws);
                let ya = wrap_by_select(y0, h as i32, wt);
                let xb = wrap_by_select(x0.saturating_add(1), w as i32, ws);
                let yb = wrap_by_select(y0.saturating_add(1), h as i32, wt);
                let (xb, yb) = if bilinear { (xb, yb) } else { (xa, ya) };
                let at = |x: i32, y: i32| texel_index(self.offset[p][i], w, x, y);
                self.index[p][0][i] = at(xa, ya);
                self.index[p][1][i] = at(xb, ya);
                self.index[p][2][i] = at(xa, yb);
                self.index[p][3][i] = at(xb, yb);
                self.tx[p][i] = tx;
                self.ty[p][i] = ty;
                self.slow[i] |= !(wraps_by_select(w, ws) && wraps_by_select(h, wt));
            }
        }
        for i in (0..N).filter(|&i| self.slow[i] && self.textured[i]) {
            let st = Vec2::new(self.uv[0][i], self.uv[1][i]);
            // The levels and filter chosen above (Levels::at_lambda's sampler: the lane's wrap
            // modes, bilinear where it filters so).
            let sampler = (self.sampler[i] & !16) | if self.bilinear[i] { 16 } else { 0 };
            for p in 0..2 {
                let img = &tex.images[self.level[p][i] as usize];
                let (index, tx, ty) = corners(img, sampler, st, |k| k as u32);
                for (k, &t) in index.iter().enumerate() {
                    self.index[p][k][i] = t;
                }
                self.tx[p][i] = tx;
                self.ty[p][i] = ty;
            }
        }
        let lut = tex.srgb_table();
        // Runs of RUN lanes (a 512-bit vector): a run none of whose textured lanes reads a level
        // 0 decodes mip codes alone, without the sRGB table's gathers (most runs: ray cones put
        // most lookups of a view like Crytek Sponza's benchmark one on levels ≥ 1). A lane's
        // level is its image's level 0 exactly where its table index is the image's own
        // (`Textures::pack` puts every mip entry after the levels 0, so a mip level never has an
        // image's index), and only the first of its two levels can be a level 0 while the
        // second is not (`LevelChoice::of`: the second is level ≥ 1 wherever a chain is read),
        // so the first alone decides the run.
        const { assert!(N.is_multiple_of(RUN), "lanes come in whole runs") };
        for run in 0..N / RUN {
            let lanes = run * RUN;
            let mut level0 = false;
            for i in lanes..lanes + RUN {
                level0 |= self.textured[i] & (self.level[0][i] == self.image[i]);
            }
            if level0 {
                self.blend_run::<true>(tex, lut, lanes, out);
            } else {
                self.blend_run::<false>(tex, lut, lanes, out);
            }
        }
    }

    /// Lanes `lanes..lanes + RUN` of [`BaseColorLanes::resolve`]: fetch, decode and blend each
    /// lane's texels. Without `LEVEL0`, no textured lane of the run reads a level 0 and every
    /// texel decodes as mip codes (an untextured lane's result is its factor either way).
    #[inline(always)]
    fn blend_run<const LEVEL0: bool>(
        &self,
        tex: &Textures,
        lut: &[f32; 256],
        lanes: usize,
        out: &mut [[f32; N]; 3],
    ) {
        // Lane i of a dozen arrays: an index reads more plainly than a zip of them all.
        #[allow(clippy::needless_range_loop)]
        for i in lanes..lanes + RUN {
            let mut s = [[0.0f32; 3]; 2];
            for (p, level) in s.iter_mut().enumerate() {
                let (tx, ty) = (self.tx[p][i], self.ty[p][i]);
                // The texels fetched in this loop, so they become vector gathers (as a loop of
                // their own they stayed scalar loads). Every index is inside the array (see
                // `clear`): the select only spares a bounds check, and the index goes through
                // i32 (the array is shorter than 2³¹) because gathers take signed 32-bit
                // indices.
                let texel = |k: usize| {
                    let at = self.index[p][k][i] as i32 as usize;
                    tex.texels.get(at).copied().unwrap_or(0)
                };
                let t = [texel(0), texel(1), texel(2), texel(3)];
                let mip = !LEVEL0 || self.level[p][i] != self.image[i];
                debug_assert!(
                    !self.textured[i]
                        || mip == is_mip_level(&tex.images[self.level[p][i] as usize]),
                    "lane {i}, level {p}: the run's decode and the table's mark disagree"
                );
                for (c, v) in level.iter_mut().enumerate() {
                    let d = |k: usize| {
                        if mip {
                            mip_channel(t[k], c)
                        } else {
                            lut[((t[k] >> (8 * c)) & 0xff) as usize]
                        }
                    };
                    *v = bilerp([d(0), d(1), d(2), d(3)], tx, ty);
                }
            }
            let f = self.f[i];
            for c in 0..3 {
                let v = lerp(s[0][c], s[1][c], f);
                let k = self.factor[c][i];
                out[c][i] = if self.textured[i] { k * v } else { k };
            }
        }
    }
}

/// What every lane reading textured material `m` shares ([`BaseColorLanes`]' per-lane inputs
/// besides the coordinate): its image and sampler, |det T| and the image's texel count (the
/// two terms λ adds to a lane's level of detail), the image's first mip index and last level.
#[derive(Clone, Copy)]
struct LookupTerms {
    image: u32,
    sampler: u32,
    det: f32,
    count: f32,
    first_mip: u32,
    top: u32,
}

impl LookupTerms {
    #[inline(always)]
    fn of(tex: &Textures, m: &GpuMaterial) -> LookupTerms {
        let img = &tex.images[m.texture as usize];
        LookupTerms {
            image: m.texture,
            sampler: m.sampler_bits,
            det: transform_det(&m.uv_row0, &m.uv_row1),
            count: texel_count(img),
            first_mip: img.first_mip,
            top: top_level(img),
        }
    }
}

/// Lanes [`BaseColorLanes::resolve`] decodes together: one 512-bit vector of f32.
const RUN: usize = 16;

#[cfg(test)]
mod tests {
    use super::{wrap, wrap_by_select, wraps_by_select, LevelChoice};
    use crate::layout::INVALID_INDEX;

    /// Every texel of the level below, as the mip build makes it (the copy compiled for the
    /// widest vectors the CPU has), is `span_average` of its span, for even and odd sizes (the
    /// 2 × 2 spans take a loop of their own).
    #[test]
    fn downsample_averages_every_span() {
        use super::{downsample_mip, downsample_srgb, mip_rgb, span_average, spans};
        use super::{srgb_lut, srgb_rgb};
        let lut = srgb_lut();
        let lut: &[f32; 256] = lut[..].try_into().unwrap();
        let mut seed = 12345u32;
        // Small sizes for the odd edges, wide rows so the vector loops run whole vectors too.
        let wide = [(37, 3), (64, 4), (67, 5), (130, 2)];
        for (w, h) in (1..=7)
            .flat_map(|w| (1..=5).map(move |h| (w, h)))
            .chain(wide)
        {
            let src: Vec<u32> = (0..w * h)
                .map(|_| {
                    seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                    seed
                })
                .collect();
            let (nw, nh) = ((w / 2).max(1), (h / 2).max(1));
            // From a level 0 (sRGB) and from a mip level (codes).
            let srgb = |t: u32| srgb_rgb(t, lut);
            for mip in [false, true] {
                let mut out = vec![0; (nw * nh) as usize];
                let at = |x: &(usize, usize), y: &(usize, usize)| {
                    if mip {
                        span_average(&src, w as usize, *x, *y, mip_rgb)
                    } else {
                        span_average(&src, w as usize, *x, *y, srgb)
                    }
                };
                if mip {
                    downsample_mip(&src, w, h, &mut out);
                } else {
                    downsample_srgb(&src, w, h, lut, &mut out);
                }
                let (xs, ys) = (spans(w), spans(h));
                for y in 0..nh {
                    for x in 0..nw {
                        let expect = at(&xs[x as usize], &ys[y as usize]);
                        let got = out[(y * nw + x) as usize];
                        assert_eq!(got, expect, "{w} × {h}, ({x}, {y}), mip {mip}");
                    }
                }
            }
        }
    }

    /// The packet path against the scalar [`super::base_color`], bit for bit, on lanes set by
    /// hand so that both kinds of run occur: run 0 reads mip levels alone (and holds an
    /// untextured lane), run 1 mixes level 0 (magnified), a level-0/level-1 blend, a 1 × 1
    /// image without a chain, a clamped non-square image and untextured lanes. The second
    /// packet leaves the first one's values in its untextured lanes.
    #[test]
    fn packet_runs_with_and_without_level_0_match_the_scalar_path() {
        use super::{
            base_color, is_mip_level, BaseColorLanes, TextureFilter, Textures, TriangleUv, RUN,
        };
        use crate::layout::GpuMaterial;
        use crate::scene::Image;
        let mut seed = 99u32;
        let mut image = |width: u32, height: u32| Image {
            name: format!("{width}x{height}"),
            width,
            height,
            texels: (0..width * height)
                .map(|_| {
                    seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                    seed
                })
                .collect(),
        };
        let tex = Textures::new(
            &[image(8, 8), image(1, 1), image(4, 2)],
            TextureFilter::Trilinear,
        );
        assert!(tex.images[3..].iter().all(is_mip_level));
        let material = |texture: u32, sampler_bits: u32| GpuMaterial {
            base_color: [0.9, 0.7, 0.5, 1.0],
            texture,
            sampler_bits,
            uv_row0: [1.0, 0.0, 0.0, 0.0],
            uv_row1: [0.0, 1.0, 0.0, 0.0],
            ..bytemuck::Zeroable::zeroed()
        };
        // Repeat and bilinear; the 1 × 1 image; clamp (bits 0–3) and nearest; no texture.
        let mats = [
            material(0, 16),
            material(1, 16),
            material(2, 1 | 1 << 2),
            material(INVALID_INDEX, 0),
        ];
        let uv = TriangleUv([[0.1, 0.2], [1.7, 0.4], [0.3, 1.9]]);
        const N: usize = 2 * RUN;
        // (material, level of detail) per lane; the 8 × 8 image adds ½·log2(64) = 3 to λ.
        let mip_only = |i: usize| {
            if i == 5 {
                (3, 0.0)
            } else {
                (0, -2.0 + 0.13 * i as f32)
            }
        };
        let mixed = |i: usize| match i % 5 {
            0 => (0, -5.0),
            1 => (0, -2.6),
            2 => (1, 1.5),
            3 => (2, -0.4),
            _ => (3, 0.0),
        };
        let mut lanes = BaseColorLanes::<N>::default();
        for packet in 0..2 {
            let lane = |i: usize| match (packet, i < RUN) {
                (0, _) => (0, -0.5 - 0.2 * i as f32),
                (_, true) => mip_only(i),
                (_, false) => mixed(i - RUN),
            };
            lanes.clear();
            let mut lod = [0.0f32; N];
            let mut bary = [[0.0f32; 3]; N];
            for (i, (lod, b)) in lod.iter_mut().zip(&mut bary).enumerate() {
                let (m, l) = lane(i);
                *lod = l;
                let (u, v) = (0.05 + 0.029 * i as f32, 0.11 + 0.017 * i as f32);
                *b = [1.0 - u - v, u, v];
                if packet == 0 || m != 3 {
                    lanes.set(i, &tex, &mats[m], Some(&uv), *b);
                } else {
                    // An untextured lane: set as the shading gather does for a factor-only
                    // material, over the first packet's values.
                    lanes.set(i, &tex, &mats[m], None, *b);
                }
            }
            let mut out = [[0.0f32; N]; 3];
            lanes.resolve(&tex, &lod, &mut out);
            for i in 0..N {
                let (m, _) = lane(i);
                let uv = (m != 3).then_some(&uv);
                let want = base_color(&tex, &mats[m], uv, bary[i], lod[i]).truncate();
                for c in 0..3 {
                    assert_eq!(
                        out[c][i].to_bits(),
                        want[c].to_bits(),
                        "packet {packet}, lane {i}, channel {c}"
                    );
                }
            }
        }
    }

    /// The level choice by hand for the example of `GpuImage::first_mip`: image 3, 4 × 2, its
    /// levels 1 (2 × 1) and 2 (1 × 1) at table indices 5 and 6.
    #[test]
    fn level_choice_picks_the_levels_around_lambda() {
        let choose = |lambda: f32| {
            let c = LevelChoice::of(3, 5, 2, lambda);
            (c.a, c.b, c.f, c.mipped)
        };
        // No footprint wider than a texel (and NaN): level 0 with the sampler's own filter.
        for lambda in [f32::NAN, f32::NEG_INFINITY, -1.0, 0.0] {
            assert_eq!(choose(lambda), (3, 3, 0.0, false), "λ {lambda}");
        }
        assert_eq!(choose(0.25), (3, 5, 0.25, true));
        assert_eq!(choose(1.0), (5, 6, 0.0, true));
        assert_eq!(choose(1.5), (5, 6, 0.5, true));
        // At and past the last level: the last level alone.
        for lambda in [2.0, 7.0, f32::INFINITY] {
            assert_eq!(choose(lambda), (6, 6, 0.0, true), "λ {lambda}");
        }
        // Without a chain, level 0 whatever λ.
        let c = LevelChoice::of(3, INVALID_INDEX, 2, 1.5);
        assert_eq!((c.a, c.b, c.f, c.mipped), (3, 3, 0.0, false));
    }

    /// The packet path's selects give `wrap`'s index wherever `wraps_by_select` allows them,
    /// and an index inside the level everywhere (the lanes it does not allow are redone).
    #[test]
    fn select_wrap_agrees_with_wrap_and_stays_inside() {
        let mut agreed = 0;
        for n in 1..=70 {
            for mode in 0..4 {
                for i in (-300..300).chain([i32::MIN, i32::MAX - 1, -16_777_216, 16_777_217]) {
                    let s = wrap_by_select(i, n, mode);
                    assert!((0..n).contains(&s), "i {i}, n {n}, mode {mode}: {s}");
                    if wraps_by_select(n as u32, mode) {
                        assert_eq!(s, wrap(i, n, mode), "i {i}, n {n}, mode {mode}");
                        agreed += 1;
                    }
                }
            }
        }
        // Clamp for every size, repeat and mode 3 for the seven powers of two up to 64.
        assert_eq!(agreed, (70 + 2 * 7) * 604);
    }

    /// The alpha test reads the same bits from an image's alpha plane as from its texels, for
    /// every wrap mode and filter, inside and far outside the unit square; the second image
    /// (after a first, opaque one) checks the plane's offsets.
    #[test]
    fn alpha_planes_give_the_texels_alpha() {
        use super::{base_alpha, TextureFilter, Textures, TriangleUv};
        use crate::layout::{GpuMaterial, ALPHA_MASK};
        use crate::scene::Image;
        let img = |w: u32, h: u32, seed: u32| Image {
            name: String::new(),
            width: w,
            height: h,
            texels: (0..w * h)
                .map(|i| (i.wrapping_mul(2_654_435_761) ^ seed).rotate_left(7))
                .collect(),
        };
        let mut tex = Textures::new(&[img(4, 4, 1), img(7, 5, 2)], TextureFilter::Trilinear);
        let uv = TriangleUv([[-2.3, 0.1], [0.6, 3.7], [5.1, -1.9]]);
        let mut m: GpuMaterial = bytemuck::Zeroable::zeroed();
        m.alpha_mode = ALPHA_MASK;
        m.texture = 1;
        m.base_color = [1.0, 1.0, 1.0, 0.75];
        m.uv_row0 = [1.0, 0.0, 0.0, 0.0];
        m.uv_row1 = [0.0, 1.0, 0.0, 0.0];
        let mut samples = Vec::new();
        for sampler in (0..3).flat_map(|s| (0..3).map(move |t| s | t << 2)) {
            for bits in [sampler, sampler | 16] {
                m.sampler_bits = bits;
                for k in 0..200 {
                    let b1 = (k % 20) as f32 / 20.0;
                    let b2 = (k / 20) as f32 / 10.0 * (1.0 - b1);
                    samples.push((m, [1.0 - b1 - b2, b1, b2]));
                }
            }
        }
        let from_texels: Vec<u32> = samples
            .iter()
            .map(|(m, b)| base_alpha(&tex, m, Some(&uv), *b).to_bits())
            .collect();
        tex.add_alpha_planes(&[m]);
        assert_eq!(tex.alpha.len(), 35);
        assert_eq!(tex.alpha_offset[..2], [crate::layout::INVALID_INDEX, 0]);
        let from_plane: Vec<u32> = samples
            .iter()
            .map(|(m, b)| base_alpha(&tex, m, Some(&uv), *b).to_bits())
            .collect();
        assert_eq!(from_texels, from_plane);
        assert!(from_plane.iter().any(|&a| a != from_plane[0]));
    }
}
