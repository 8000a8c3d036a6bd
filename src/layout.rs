//! Host↔shader layouts: `#[repr(C)]` + `Pod` structs uploaded as-is to storage buffers.
//!
//! Each struct has a twin of the same name in `shaders/common.wgsl`; the test
//! `tests/layout.rs` parses the WGSL with naga and checks every member's offset and the
//! struct's size against these. The CPU engine reads the same arrays, so both engines walk one
//! data structure.

use bytemuck::{Pod, Zeroable};

/// Marks an unused child slot (a root that is a leaf has one empty sibling).
pub const INVALID_INDEX: u32 = u32::MAX;

/// A BVH2 node holding the boxes of both children (four explicit 16-byte rows, 64 bytes).
///
/// Child slot `c`: if `count[c] == 0` it is an inner node and `child[c]` indexes the node
/// array; otherwise it is a leaf of `count[c]` triangles starting at `child[c]` in the
/// leaf-ordered triangle array. An empty slot has an empty box (min > max) and count 0,
/// child [`INVALID_INDEX`].
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct BvhNode {
    /// Row 0: left box min, left child.
    pub left_min: [f32; 3],
    pub left_child: u32,
    /// Row 1: left box max, left count.
    pub left_max: [f32; 3],
    pub left_count: u32,
    /// Row 2: right box min, right child.
    pub right_min: [f32; 3],
    pub right_child: u32,
    /// Row 3: right box max, right count.
    pub right_max: [f32; 3],
    pub right_count: u32,
}
const _: () = assert!(std::mem::size_of::<BvhNode>() == 64);

/// One child slot of a [`BvhNode`] (32 bytes): its box, and the node or leaf it holds, in the
/// node's own order (half of a node, rows 0–1 or 2–3).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct ChildSlot {
    pub min: [f32; 3],
    /// Node index (`count == 0`), first leaf triangle (`count > 0`), or [`INVALID_INDEX`].
    pub child: u32,
    pub max: [f32; 3],
    pub count: u32,
}
// The slots are the node's halves, field for field.
const _: () = {
    use std::mem::{offset_of, size_of};
    assert!(size_of::<ChildSlot>() == offset_of!(BvhNode, right_min));
    assert!(size_of::<ChildSlot>() * 2 == size_of::<BvhNode>());
    assert!(offset_of!(ChildSlot, min) == offset_of!(BvhNode, left_min));
    assert!(offset_of!(ChildSlot, child) == offset_of!(BvhNode, left_child));
    assert!(offset_of!(ChildSlot, max) == offset_of!(BvhNode, left_max));
    assert!(offset_of!(ChildSlot, count) == offset_of!(BvhNode, left_count));
    assert!(offset_of!(BvhNode, right_child) - offset_of!(BvhNode, right_min) == 12);
    assert!(offset_of!(BvhNode, right_max) - offset_of!(BvhNode, right_min) == 16);
    assert!(offset_of!(BvhNode, right_count) - offset_of!(BvhNode, right_min) == 28);
};

impl BvhNode {
    /// The two child slots, left first: the one reading of a node every walk shares. A view of
    /// the node itself, not a copy: a walk reads each field straight from the node (copying
    /// the slots into an array on the stack stalled on store forwarding, a tenth of the packet
    /// walk's samples under `ci/perf-cpu.sh` at e96e2d6).
    #[inline(always)]
    pub fn children(&self) -> &[ChildSlot; 2] {
        bytemuck::cast_ref(self)
    }
}

/// Triangle vertices for intersection (48 bytes): three 16-byte rows.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct GpuTriangle {
    pub v0: [f32; 3],
    /// Index of the triangle in the scene (the tie-break key, stable across orderings).
    pub prim: u32,
    pub v1: [f32; 3],
    pub material: u32,
    pub v2: [f32; 3],
    /// The triangle's texture level-of-detail constant Δ = ½·log2(uv area / world area)
    /// ([`crate::texture::lod_bias`]; 0 when its material samples no texture): a triangle of
    /// 2 m² whose UVs cover ½ of the unit square has Δ = ½·log2(0.25) = −1.
    pub lod_bias: f32,
}
const _: () = assert!(std::mem::size_of::<GpuTriangle>() == 48);

/// Where one image's texels live in the texel array (16 bytes).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct GpuImage {
    pub offset: u32,
    pub width: u32,
    pub height: u32,
    /// For an image's level 0: the table index of its level 1, levels 1, 2, … at consecutive
    /// indices down to 1 × 1 ([`crate::texture::mip_levels`] in all); [`INVALID_INDEX`] without
    /// a mip chain. [`crate::texture::MIP_LEVEL`] (0) in the entries of levels ≥ 1, which is what
    /// tells both engines that those texels are mip codes, not sRGB (a level 0 never holds it:
    /// its chain's index is past every level 0). Chains follow the levels 0 in image order: with
    /// five images of which only the one at index 3 is larger than 1 × 1, a 4 × 2 one, its
    /// levels 2 × 1 and 1 × 1 are at indices 5 and 6: `first_mip` 5.
    pub first_mip: u32,
}
const _: () = assert!(std::mem::size_of::<GpuImage>() == 16);

/// The shading vertices of one scene triangle's corners (16 bytes), indexed by
/// [`GpuTriangle::prim`] (the copies of a triangle a BVH split made share it).
///
/// A shading vertex is a normal ([`crate::octahedral`], 4 bytes in the normal array) and a
/// texture coordinate (2 × f32 in the coordinate array, which is empty when no material samples
/// a texture); corners with equal normal and coordinate share one vertex wherever they are in
/// the scene. A quad of triangles (0, 1, 2) and (2, 1, 3) whose corners all differ has
/// `vertex` [0, 1, 2] and [2, 1, 3]: four vertices for six corners.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct GpuCorners {
    pub vertex: [u32; 3],
    pub _pad: u32,
}
const _: () = assert!(std::mem::size_of::<GpuCorners>() == 16);

/// Alpha modes as stored in [`GpuMaterial::alpha_mode`].
pub const ALPHA_OPAQUE: u32 = 0;
pub const ALPHA_MASK: u32 = 1;
pub const ALPHA_BLEND: u32 = 2;

/// A material (112 bytes: seven 16-byte rows).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct GpuMaterial {
    /// Linear RGBA base colour factor.
    pub base_color: [f32; 4],
    pub alpha_cutoff: f32,
    /// [`ALPHA_OPAQUE`], [`ALPHA_MASK`] or [`ALPHA_BLEND`].
    pub alpha_mode: u32,
    /// Index of the base-colour image, or [`INVALID_INDEX`].
    pub texture: u32,
    /// Sampler: wrap s in bits 0–1, wrap t in bits 2–3, filter in bit 4 (1 = bilinear).
    pub sampler_bits: u32,
    /// Rows of the 2×3 texture transform: uv' = (row0·(u, v, 1), row1·(u, v, 1)); w unused.
    pub uv_row0: [f32; 4],
    pub uv_row1: [f32; 4],
    /// Row 4: linear emitted radiance factor, and the emissive image or [`INVALID_INDEX`].
    pub emissive: [f32; 3],
    pub emissive_texture: u32,
    /// Rows 5–6: the emissive texture's transform rows (as `uv_row0/1`) and sampler bits.
    pub emissive_uv_row0: [f32; 3],
    pub emissive_sampler_bits: u32,
    pub emissive_uv_row1: [f32; 3],
    /// [`MATERIAL_CULL_BACK`] when the back of this material's triangles is invisible.
    pub flags: u32,
}
const _: () = assert!(std::mem::size_of::<GpuMaterial>() == 112);

/// [`GpuMaterial::flags`]: a single-sided material rendered with back-face culling; a ray that
/// meets its triangles from behind (dot(geometric normal, direction) ≥ 0) goes on.
pub const MATERIAL_CULL_BACK: u32 = 1;

/// Light kinds as stored in [`GpuLight::kind`].
pub const LIGHT_POINT: u32 = 0;
pub const LIGHT_HARD_SPOT: u32 = 1;
pub const LIGHT_SMOOTH_SPOT: u32 = 2;
pub const LIGHT_DIRECTIONAL: u32 = 3;

/// A punctual light (48 bytes).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct GpuLight {
    pub position: [f32; 3],
    /// [`LIGHT_POINT`], [`LIGHT_HARD_SPOT`] or [`LIGHT_SMOOTH_SPOT`].
    pub kind: u32,
    /// Power in watts per channel.
    pub power: [f32; 3],
    /// Cosine of the outer (or only) cone half-angle.
    pub cos_outer: f32,
    /// Unit spot axis.
    pub direction: [f32; 3],
    /// Cosine of the inner cone half-angle (smooth spots).
    pub cos_inner: f32,
}
const _: () = assert!(std::mem::size_of::<GpuLight>() == 48);

/// A ray of the ray-list kernel (32 bytes); the direction need not be unit length.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct GpuRay {
    pub origin: [f32; 3],
    pub _pad0: u32,
    pub dir: [f32; 3],
    pub _pad1: u32,
}
const _: () = assert!(std::mem::size_of::<GpuRay>() == 32);

/// The kernel's push constants (128 bytes, the least maxPushConstantsSize Vulkan allows); twin of `Params` in `shaders/common.wgsl`.
/// `row_step` is [`crate::gpu::dispatch::row_step`] of the dispatch's workgroup rows.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct Params {
    pub eye: [f32; 3],
    pub width: u32,
    pub forward: [f32; 3],
    pub height: u32,
    pub right: [f32; 3],
    pub tan_half: f32,
    pub true_up: [f32; 3],
    pub aspect: f32,
    pub background: [f32; 3],
    pub tri_count: u32,
    pub tile_x: u32,
    pub tile_y: u32,
    pub tile_w: u32,
    pub tile_h: u32,
    pub light_count: u32,
    /// k for k² stratified samples per pixel.
    pub spp_side: u32,
    /// The image kernel draws workgroup row `(r · row_step) mod rows` as dispatch row r.
    pub row_step: u32,
    /// The stratum this dispatch traces, 0..k² (row-major); the image kernel traces one
    /// sample per dispatch and accumulates the samples in the radiance buffer.
    pub sample: u32,
    /// The output buffers hold the region whose top-left pixel is (out_x, out_y), `out_w`
    /// pixels a row: pixel (x, y) goes to index (y − out_y) · out_w + (x − out_x).
    pub out_x: u32,
    pub out_y: u32,
    pub out_w: u32,
    /// The orthographic half-height of the camera, 0 for perspective
    /// ([`crate::camera::CameraFrame::ortho_half_height`]).
    pub ortho_half_height: f32,
}
const _: () = assert!(std::mem::size_of::<Params>() == 128);
