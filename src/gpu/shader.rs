//! WGSL → SPIR-V with naga, and the binding table read back from the WGSL itself.
//!
//! Bounds-check policy: `Restrict` for every access. The kernel only indexes arrays with
//! indices the host has validated (BVH children, leaf ranges, material ids), so the clamp
//! never fires on valid data; but if a corrupt upload slipped through, a clamped read keeps the
//! device from faulting or reading another buffer. The exception: on a device with
//! `robustImageAccess` (VK_EXT_image_robustness, which the engine then enables) image loads
//! are left unchecked, since the device already returns a defined value for any coordinate;
//! the clamp cost 5 % of a frame on lavapipe, which checks every image load itself.

use std::collections::BTreeMap;

use naga::back::spv;
use naga::proc::{BoundsCheckPolicies, BoundsCheckPolicy};
use naga::valid::{Capabilities, ValidationFlags, Validator};

use crate::error::{Error, Result};

/// The kernel's WGSL files shared by every variant.
pub const SOURCES: [(&str, &str); 6] = [
    ("common.wgsl", include_str!("../../shaders/common.wgsl")),
    (
        "intersect.wgsl",
        include_str!("../../shaders/intersect.wgsl"),
    ),
    ("shade.wgsl", include_str!("../../shaders/shade.wgsl")),
    ("packet.wgsl", include_str!("../../shaders/packet.wgsl")),
    ("raycast.wgsl", include_str!("../../shaders/raycast.wgsl")),
    ("rays.wgsl", include_str!("../../shaders/rays.wgsl")),
];
/// The exact edge function: f64 where the device has shaderFloat64, else an fma-based f32 one.
pub const EDGE_F64: &str = include_str!("../../shaders/edge_f64.wgsl");
pub const EDGE_F32: &str = include_str!("../../shaders/edge_f32.wgsl");
/// Base colour with textures (and their bindings), or from the material factor alone.
pub const TEXTURE: &str = include_str!("../../shaders/texture.wgsl");
pub const TEXTURE_NONE: &str = include_str!("../../shaders/texture_none.wgsl");

/// The kernel's entry points.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Entry {
    /// `main`: one invocation per packet of pixels of a camera image ([`PACKET_SHAPE`]),
    /// traced together.
    Image,
    /// `trace_rays`: one invocation per packet's worth of rays of a ray list, traced together.
    Rays,
}

impl Entry {
    pub fn name(self) -> &'static str {
        match self {
            Entry::Image => "main",
            Entry::Rays => "trace_rays",
        }
    }
}

/// Which kernel source to build.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Variant {
    pub textured: bool,
    pub float64: bool,
    /// The device bounds-checks image loads itself (`robustImageAccess`): no clamp in the
    /// kernel for them.
    pub robust_images: bool,
}

/// `(PACKET_W, PACKET_H)`, which the host prepends to every kernel: the pixel block one
/// image-kernel invocation draws, whose rays are also the rays one ray-list invocation traces.
/// The same for every variant (the surface points are one loop over the rays, so eight rays do
/// not double the textured compile; docs/experiments.md).
pub const PACKET_SHAPE: (u32, u32) = (4, 2);

/// The whole kernel source of a variant: its packet shape's constants, then the files, each
/// line marked `// each ray` written once per ray of the packet ([`expand_rays`]).
pub fn kernel_source(v: Variant) -> String {
    let edge = if v.float64 { EDGE_F64 } else { EDGE_F32 };
    let tex = if v.textured { TEXTURE } else { TEXTURE_NONE };
    let (w, h) = PACKET_SHAPE;
    let shape = format!("const PACKET_W: u32 = {w}u;\nconst PACKET_H: u32 = {h}u;\n");
    std::iter::once(shape)
        .chain(
            [edge, tex]
                .into_iter()
                .chain(SOURCES.iter().map(|(_, s)| *s))
                .map(|s| expand_rays(s, (w, h))),
        )
        .collect::<Vec<_>>()
        .join("\n")
}

/// The packet's rays are written out one line each (Mesa 22.3 does not unroll a loop over an
/// array of rays, shaders/packet.wgsl): a line ending in `// each ray` becomes one line per ray
/// k of a `w` × `h` packet, row-major, with `$r` its field (a, b, c, …), `$k` its number and
/// `$x`, `$y` its pixel in the block.
pub fn expand_rays(src: &str, (w, h): (u32, u32)) -> String {
    const MARK: &str = " // each ray";
    assert!(
        w * h <= 26,
        "a packet of {w} × {h} rays has more rays than letters"
    );
    let mut out = String::with_capacity(src.len() * 2);
    for line in src.lines() {
        match line.strip_suffix(MARK) {
            Some(body) => {
                for k in 0..w * h {
                    let r = char::from(b'a' + k as u8).to_string();
                    let l = body
                        .replace("$r", &r)
                        .replace("$k", &k.to_string())
                        .replace("$x", &(k % w).to_string())
                        .replace("$y", &(k / w).to_string());
                    out.push_str(&l);
                    out.push('\n');
                }
            }
            None => {
                out.push_str(line);
                out.push('\n');
            }
        }
    }
    out
}

/// Parses and validates the textured f64 kernel (every struct and binding): for layout checks.
pub fn parse() -> Result<(naga::Module, naga::valid::ModuleInfo)> {
    parse_variant(Variant {
        textured: true,
        float64: true,
        robust_images: false,
    })
}

/// Parses and validates one variant (no overrides applied).
pub fn parse_variant(v: Variant) -> Result<(naga::Module, naga::valid::ModuleInfo)> {
    let src = kernel_source(v);
    let module = naga::front::wgsl::parse_str(&src)
        .map_err(|e| Error::Gpu(format!("WGSL parse error: {}", e.emit_to_string(&src))))?;
    let info = validator()
        .validate(&module)
        .map_err(|e| Error::Gpu(format!("WGSL validation error: {}", e.emit_to_string(&src))))?;
    Ok((module, info))
}

fn validator() -> Validator {
    Validator::new(
        ValidationFlags::all(),
        Capabilities::PUSH_CONSTANT | Capabilities::FLOAT64,
    )
}

/// A resource the kernel declares: name → binding.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct BindingInfo {
    pub binding: u32,
    pub read_only: bool,
    /// A read-only storage image (`texture_storage_2d<rgba32uint, read>`, a row image) rather
    /// than a storage buffer.
    pub image: bool,
}

/// The bindings of group 0, by variable name.
pub fn bindings(module: &naga::Module) -> BTreeMap<String, BindingInfo> {
    let mut out = BTreeMap::new();
    for (_, var) in module.global_variables.iter() {
        if let (Some(b), Some(name)) = (&var.binding, &var.name) {
            assert_eq!(b.group, 0, "the kernel uses one descriptor set");
            let read_only = match var.space {
                naga::AddressSpace::Storage { access } => {
                    !access.contains(naga::StorageAccess::STORE)
                }
                _ => true,
            };
            let image = matches!(module.types[var.ty].inner, naga::TypeInner::Image { .. });
            out.insert(
                name.clone(),
                BindingInfo {
                    binding: b.binding,
                    read_only,
                    image,
                },
            );
        }
    }
    out
}

/// `ROW_IMAGE_WIDTH` of the WGSL: the width in texels of the row images.
pub fn row_image_width() -> u32 {
    static WIDTH: std::sync::OnceLock<u32> = std::sync::OnceLock::new();
    *WIDTH.get_or_init(|| u32_constant("ROW_IMAGE_WIDTH"))
}

/// `MAX_DEPTH` of the WGSL: the walk's stack entries.
pub fn max_depth() -> u32 {
    static VALUE: std::sync::OnceLock<u32> = std::sync::OnceLock::new();
    *VALUE.get_or_init(|| u32_constant("MAX_DEPTH"))
}

/// `CUT_SHORT` of the WGSL: the hit id of a result whose loops the device ended early.
pub fn cut_short() -> u32 {
    static VALUE: std::sync::OnceLock<u32> = std::sync::OnceLock::new();
    *VALUE.get_or_init(|| u32_constant("CUT_SHORT"))
}

/// A `const NAME: u32 = literal;` of the kernel. The kernel's own source is compiled into the
/// binary, so failing to read one is a bug (a panic), not a user error.
pub fn u32_constant(name: &str) -> u32 {
    match constant(name) {
        naga::Literal::U32(w) => w,
        e => panic!("{name} is not a u32 literal: {e:?}"),
    }
}

/// A `const NAME: f32 = literal;` of the kernel, as [`u32_constant`].
pub fn f32_constant(name: &str) -> f32 {
    match constant(name) {
        naga::Literal::F32(x) => x,
        e => panic!("{name} is not an f32 literal: {e:?}"),
    }
}

fn constant(name: &str) -> naga::Literal {
    let (module, _) = parse().expect("the kernel parses");
    let c = module
        .constants
        .iter()
        .find(|(_, c)| c.name.as_deref() == Some(name))
        .unwrap_or_else(|| panic!("{name} is declared"));
    match module.global_expressions[c.1.init] {
        naga::Expression::Literal(l) => l,
        ref e => panic!("{name} is not a literal: {e:?}"),
    }
}

/// The override constants of one pipeline of a kernel.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Specialization {
    /// `USE_BVH`: walk the BVH, else loop over every triangle.
    pub use_bvh: bool,
    /// `ALPHA_CUTOUTS`: some surface may be cut out by its alpha mask
    /// ([`crate::packed::PackedScene::may_cut_out`]); false compiles the alpha test out.
    pub cutouts: bool,
    /// `EMISSION`: some material emits ([`crate::packed::PackedScene::emits`]); false compiles
    /// the emission out.
    pub emission: bool,
    /// `MIPMAPS`: some image has a mip chain ([`crate::packed::PackedScene::has_mips`]); false
    /// compiles the level-of-detail arithmetic out.
    pub mipmaps: bool,
}

/// SPIR-V for one entry point of a variant with the overrides of `spec` and image workgroups
/// of `workgroup`² invocations, and the bindings that entry
/// point uses (naga keeps only what the entry point reaches, so e.g. an untextured or ray-list
/// kernel declares no buffer it does not read).
pub fn compile(
    spec: Specialization,
    v: Variant,
    entry: Entry,
    workgroup: u32,
) -> Result<(Vec<u32>, BTreeMap<String, BindingInfo>)> {
    let (module, info) = parse_variant(v)?;
    let mut constants = naga::back::PipelineConstants::default();
    constants.insert("USE_BVH".into(), if spec.use_bvh { 1.0 } else { 0.0 });
    constants.insert("ALPHA_CUTOUTS".into(), if spec.cutouts { 1.0 } else { 0.0 });
    constants.insert("EMISSION".into(), if spec.emission { 1.0 } else { 0.0 });
    constants.insert("MIPMAPS".into(), if spec.mipmaps { 1.0 } else { 0.0 });
    constants.insert("WORKGROUP_SIDE".into(), workgroup as f64);
    let (module, _) = naga::back::pipeline_constants::process_overrides(
        &module,
        &info,
        Some((naga::ShaderStage::Compute, entry.name())),
        &constants,
    )
    .map_err(|e| Error::Gpu(format!("WGSL override error: {e}")))?;
    // The bindings of the whole variant, before the dead arms go: every pipeline of a kernel
    // shares one layout (a binding a pipeline does not use is allowed in it).
    let bindings = bindings(&module);
    let mut module = module.into_owned();
    super::fold::fold_constant_branches(&mut module);
    naga::compact::compact(&mut module, naga::compact::KeepUnused::No);
    let info = validator()
        .validate(&module)
        .map_err(|e| Error::Gpu(format!("WGSL validation after folding overrides: {e}")))?;
    let policy = BoundsCheckPolicies {
        index: BoundsCheckPolicy::Restrict,
        buffer: BoundsCheckPolicy::Restrict,
        image_load: if v.robust_images {
            BoundsCheckPolicy::Unchecked
        } else {
            BoundsCheckPolicy::Restrict
        },
        binding_array: BoundsCheckPolicy::Restrict,
    };
    let options = spv::Options {
        lang_version: (1, 0),
        flags: spv::WriterFlags::empty(),
        bounds_check_policies: policy,
        ..Default::default()
    };
    let pipeline = spv::PipelineOptions {
        shader_stage: naga::ShaderStage::Compute,
        entry_point: entry.name().into(),
    };
    let mut spirv = spv::write_vec(&module, &info, &options, Some(&pipeline))
        .map_err(|e| Error::Gpu(format!("SPIR-V generation failed: {e}")))?;
    // Every entry point reaches the walk where USE_BVH keeps it, so a BVH pipeline has its
    // stack: exactly one initializer to drop (an array pipeline none).
    let dropped = super::spirv::drop_stack_initializer(&mut spirv, max_depth());
    assert_eq!(
        dropped,
        usize::from(spec.use_bvh),
        "the walk's stack is the kernel's only array of MAX_DEPTH u32"
    );
    Ok((spirv, bindings))
}
