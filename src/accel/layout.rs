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
    pub _pad: u32,
}
const _: () = assert!(std::mem::size_of::<GpuTriangle>() == 48);

/// Per-vertex shading normals of one triangle (48 bytes), in the same order as the triangles.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct GpuShading {
    pub n0: [f32; 3],
    pub _pad0: u32,
    pub n1: [f32; 3],
    pub _pad1: u32,
    pub n2: [f32; 3],
    pub _pad2: u32,
}
const _: () = assert!(std::mem::size_of::<GpuShading>() == 48);

/// A material (32 bytes).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct GpuMaterial {
    /// Linear RGBA base colour factor.
    pub base_color: [f32; 4],
    pub alpha_cutoff: f32,
    /// 0 opaque, 1 mask, 2 blend.
    pub alpha_mode: u32,
    /// Index of the base-colour texture, or [`INVALID_INDEX`].
    pub texture: u32,
    pub _pad: u32,
}
const _: () = assert!(std::mem::size_of::<GpuMaterial>() == 32);

/// Light kinds as stored in [`GpuLight::kind`].
pub const LIGHT_POINT: u32 = 0;
pub const LIGHT_HARD_SPOT: u32 = 1;
pub const LIGHT_SMOOTH_SPOT: u32 = 2;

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
