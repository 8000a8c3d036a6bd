//! One source of truth for host↔shader layouts: every struct the WGSL shares with the host is
//! parsed with naga and its member offsets and size compared with the Rust `#[repr(C)]` twin.

use std::mem::{offset_of, size_of};

use eyerays::layout::Params;
use eyerays::layout::{BvhNode, GpuCorners, GpuImage, GpuLight, GpuMaterial, GpuRay, GpuTriangle};

macro_rules! rust_layout {
    ($t:ty { $($f:ident),* $(,)? }) => {
        (stringify!($t), size_of::<$t>() as u32, vec![$((stringify!($f), offset_of!($t, $f) as u32)),*])
    };
}

#[test]
fn wgsl_structs_match_rust_structs() {
    let (module, _) = eyerays::gpu::shader::parse().unwrap();
    #[rustfmt::skip]
    let expected = vec![
        rust_layout!(BvhNode { left_min, left_child, left_max, left_count, right_min, right_child, right_max, right_count }),
        rust_layout!(GpuTriangle { v0, prim, v1, material, v2, lod_bias }),
        rust_layout!(GpuCorners { vertex, _pad }),
        rust_layout!(GpuRay { origin, _pad0, dir, _pad1 }),
        rust_layout!(GpuImage { offset, width, height, first_mip }),
        rust_layout!(GpuMaterial { base_color, alpha_cutoff, alpha_mode, texture, sampler_bits, uv_row0, uv_row1, emissive, emissive_texture, emissive_uv_row0, emissive_sampler_bits, emissive_uv_row1, flags }),
        rust_layout!(GpuLight { position, kind, power, cos_outer, direction, cos_inner }),
        rust_layout!(Params { eye, width, forward, height, right, tan_half, true_up, aspect, background, tri_count, tile_x, tile_y, tile_w, tile_h, light_count, spp_side, row_step, sample, out_x, out_y, out_w, ortho_half_height }),
    ];
    let mut layouter = naga::proc::Layouter::default();
    layouter.update(module.to_ctx()).unwrap();
    for (name, size, fields) in expected {
        let (handle, ty) = module
            .types
            .iter()
            .find(|(_, t)| t.name.as_deref() == Some(name))
            .unwrap_or_else(|| panic!("WGSL has no struct {name}"));
        let naga::TypeInner::Struct { members, span } = &ty.inner else {
            panic!("{name} is not a struct");
        };
        assert_eq!(*span, size, "{name}: WGSL size {span} vs Rust {size}");
        assert_eq!(layouter[handle].size, size, "{name}");
        assert_eq!(members.len(), fields.len(), "{name}: member count");
        for (m, (fname, off)) in members.iter().zip(&fields) {
            assert_eq!(m.name.as_deref(), Some(*fname), "{name}: member order");
            assert_eq!(
                m.offset, *off,
                "{name}.{fname}: WGSL offset {} vs Rust {off}",
                m.offset
            );
        }
        // Each member's size fits before the next member.
        for w in members.windows(2) {
            let sz = layouter[w[0].ty].size;
            assert!(w[0].offset + sz <= w[1].offset, "{name}: members overlap");
        }
    }
}

#[test]
fn bindings_are_storage_buffers_and_row_images_in_group_0() {
    let (module, _) = eyerays::gpu::shader::parse().unwrap();
    let b = eyerays::gpu::shader::bindings(&module);
    let names: Vec<&str> = b.keys().map(|s| s.as_str()).collect();
    #[rustfmt::skip]
    let expected = ["corner_rows", "hit_ids", "image_rows", "light_rows", "material_rows", "node_rows", "normal_rows", "radiance", "ray_hits", "rays", "srgb_rows", "texel_rows", "triangle_rows", "uv_rows"];
    assert_eq!(names, expected);
    for (name, info) in &b {
        let image = name.ends_with("_rows");
        assert_eq!(info.image, image, "{name}");
    }
    let mut nums: Vec<u32> = b.values().map(|i| i.binding).collect();
    nums.sort();
    nums.dedup();
    assert_eq!(nums.len(), b.len(), "binding numbers are unique");
    assert!(!b["radiance"].read_only && !b["hit_ids"].read_only && !b["ray_hits"].read_only);
    assert!(b["node_rows"].read_only && b["rays"].read_only);
}

/// The row images hold whole 16-byte rows (a record of k rows is k texels) in an image the
/// shader's ROW_IMAGE_WIDTH wide, which every Vulkan device supports.
#[test]
fn row_image_records_are_whole_16_byte_rows() {
    assert_eq!(size_of::<BvhNode>() % 16, 0);
    assert_eq!(size_of::<GpuTriangle>() % 16, 0);
    assert_eq!(size_of::<GpuCorners>() % 16, 0);
    let w = eyerays::gpu::shader::row_image_width();
    assert!(
        (64..=4096).contains(&w),
        "{w}: Vulkan guarantees maxImageDimension2D >= 4096"
    );
}

/// Every constant the WGSL shares with the host has one value on both sides: a change on one
/// side alone fails here.
#[test]
fn wgsl_constants_match_rust_constants() {
    use eyerays::gpu::shader::u32_constant;
    use eyerays::layout;
    let rows = |bytes: usize| (bytes / 16) as u32;
    #[rustfmt::skip]
    let expected = [
        ("INVALID_INDEX", layout::INVALID_INDEX),
        ("LIGHT_HARD_SPOT", layout::LIGHT_HARD_SPOT),
        ("LIGHT_SMOOTH_SPOT", layout::LIGHT_SMOOTH_SPOT),
        ("LIGHT_DIRECTIONAL", layout::LIGHT_DIRECTIONAL),
        ("MATERIAL_CULL_BACK", layout::MATERIAL_CULL_BACK),
        ("ALPHA_MASK", layout::ALPHA_MASK),
        ("MAX_DEPTH", eyerays::accel::bvh::MAX_DEPTH as u32),
        ("WRAP_CLAMP", eyerays::texture::WRAP_CLAMP),
        ("WRAP_MIRROR", eyerays::texture::WRAP_MIRROR),
        ("MIP_LEVEL", eyerays::texture::MIP_LEVEL),
        ("MIP_CODE_MAX", eyerays::texture::MIP_CODE_MAX),
        ("NODE_ROWS", rows(size_of::<BvhNode>())),
        ("TRIANGLE_ROWS", rows(size_of::<GpuTriangle>())),
        ("CORNER_ROWS", rows(size_of::<GpuCorners>())),
        ("NO_NORMAL", eyerays::octahedral::NO_NORMAL),
        ("MATERIAL_ROWS", rows(size_of::<GpuMaterial>())),
        ("LIGHT_ROWS", rows(size_of::<GpuLight>())),
    ];
    for (name, value) in expected {
        assert_eq!(u32_constant(name), value, "WGSL {name} vs Rust");
    }
    // The level-of-detail arithmetic's constants: the same f32 bits.
    use eyerays::gpu::shader::f32_constant;
    let [c1, c2, c3, c4, c5] = eyerays::texture::LOG2_POLY;
    #[rustfmt::skip]
    let floats = [("NO_LOD", eyerays::texture::NO_LOD), ("LOG2_C1", c1), ("LOG2_C2", c2), ("LOG2_C3", c3), ("LOG2_C4", c4), ("LOG2_C5", c5), ("MIP_CODE_SCALE", eyerays::texture::MIP_CODE_SCALE)];
    for (name, value) in floats {
        assert_eq!(
            f32_constant(name).to_bits(),
            value.to_bits(),
            "WGSL {name} vs Rust"
        );
    }
    // Kinds and modes the WGSL tests by omission (`else` arms) keep the values it assumes.
    assert_eq!((layout::LIGHT_POINT, layout::ALPHA_OPAQUE), (0, 0));
    assert_eq!(eyerays::texture::WRAP_REPEAT, 0);
}

/// A kernel line marked `// each ray` becomes one line per ray of the packet, row-major, and no
/// variant's source keeps a marker or a placeholder.
#[test]
fn marked_kernel_lines_are_written_once_per_packet_ray() {
    use eyerays::gpu::shader::{expand_rays, kernel_source, Variant, PACKET_SHAPE};
    let out = expand_rays("a\n    p.$r = f($k, $x, $y); // each ray\nb\n", (4, 2));
    let lines: Vec<&str> = out.lines().collect();
    assert_eq!(lines.len(), 10, "{out}");
    assert_eq!(lines[0], "a");
    assert_eq!(lines[1], "    p.a = f(0, 0, 0);");
    assert_eq!(lines[4], "    p.d = f(3, 3, 0);");
    assert_eq!(lines[5], "    p.e = f(4, 0, 1);");
    assert_eq!(lines[8], "    p.h = f(7, 3, 1);");
    assert_eq!(lines[9], "b");
    for textured in [false, true] {
        let v = Variant {
            textured,
            float64: true,
            robust_images: false,
        };
        let (w, h) = PACKET_SHAPE;
        let src = kernel_source(v);
        for line in src.lines() {
            let code = line.split("//").next().unwrap();
            assert!(
                !line.ends_with("// each ray") && !code.contains('$'),
                "{line}"
            );
        }
        assert!(src.contains(&format!("const PACKET_W: u32 = {w}u;")));
        assert!(src.contains(&format!("const PACKET_H: u32 = {h}u;")));
        let last = char::from(b'a' + (w * h - 1) as u8);
        assert!(
            src.contains(&format!("    {last}: PacketRay,")),
            "{textured}"
        );
        // Every ray is used as often as the first: no per-ray line was left unmarked.
        let uses = |r: char| {
            src.matches(&format!("(*p).{r}")).count() + src.matches(&format!(" p.{r}")).count()
        };
        let first = uses('a');
        assert!(first > 5, "{first}");
        for k in 1..w * h {
            let r = char::from(b'a' + k as u8);
            assert_eq!(uses(r), first, "ray {r} ({textured})");
        }
    }
}
