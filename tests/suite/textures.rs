//! Textures and alpha masks on both engines: orientation, exact texel values, wrap modes,
//! bilinear filtering, cut-outs, engine parity on textured scenes, and bad images.

use crate::common;

use eyerays::accel::bvh::BvhPreset;
use eyerays::camera::Camera;
use eyerays::cpu::RayTracer;
use eyerays::packed::PackedScene;
use eyerays::scene::{
    AlphaMode, Filter, Image, Light, Material, Sampler, Scene, TextureRef, Triangle, Wrap,
    IDENTITY_UV_TRANSFORM,
};
use eyerays::settings::{Accel, RenderSettings};
use eyerays::texture::{self, TextureFilter, NO_LOD};
use glam::{Vec2, Vec3, Vec4};

/// RGBA8 texel as the packed u32 the scene stores.
fn px(r: u8, g: u8, b: u8, a: u8) -> u32 {
    u32::from_le_bytes([r, g, b, a])
}

/// 3×3 image with distinct texels: red = 40·x + 10, green = 40·y + 20, blue = 200 at (0, 0).
fn image3() -> Image {
    let texels = (0..3)
        .flat_map(|y| {
            (0..3).map(move |x| {
                px(
                    40 * x + 10,
                    40 * y + 20,
                    if x == 0 && y == 0 { 200 } else { 5 },
                    255,
                )
            })
        })
        .collect();
    Image {
        name: "test".into(),
        width: 3,
        height: 3,
        texels,
    }
}

fn textured_material(sampler: Sampler) -> Material {
    Material {
        base_color_texture: Some(TextureRef {
            image: 0,
            sampler,
            tex_coord: 0,
            transform: IDENTITY_UV_TRANSFORM,
        }),
        ..Material::default()
    }
}

/// A quad from (−1, −1, z) to (1, 1, z) facing +z; uv (0, 0) at the top-left corner (−1, 1).
fn quad(z: f32, material: u32, uv: bool) -> [Triangle; 2] {
    let p = [
        Vec3::new(-1.0, 1.0, z),
        Vec3::new(1.0, 1.0, z),
        Vec3::new(1.0, -1.0, z),
        Vec3::new(-1.0, -1.0, z),
    ];
    let t = [
        Vec2::new(0.0, 0.0),
        Vec2::new(1.0, 0.0),
        Vec2::new(1.0, 1.0),
        Vec2::new(0.0, 1.0),
    ];
    let tri = |i: [usize; 3]| Triangle {
        positions: i.map(|k| p[k]),
        normals: [Vec3::Z; 3],
        uvs: uv.then(|| i.map(|k| t[k])),
        material,
    };
    [tri([0, 2, 1]), tri([0, 3, 2])]
}

fn textured_scene(sampler: Sampler) -> Scene {
    let mut s = common::scene_from(&[]);
    s.triangles = quad(0.0, 0, true).to_vec();
    s.materials = vec![textured_material(sampler)];
    s.images = vec![image3()];
    s
}

const NEAREST_REPEAT: Sampler = Sampler {
    wrap_s: Wrap::Repeat,
    wrap_t: Wrap::Repeat,
    filter: Filter::Nearest,
};

fn lut(v: u32) -> f32 {
    texture::srgb_lut()[v as usize]
}

#[test]
fn srgb_table_matches_the_transfer_function() {
    let t = texture::srgb_lut();
    assert_eq!(t[0], 0.0);
    assert_eq!(t[255], 1.0);
    assert!((t[128] - 0.215_860_5).abs() < 1e-6);
    assert!(t.windows(2).all(|w| w[0] < w[1]));
}

#[test]
fn texel_centres_give_exact_values_and_wrap_modes_hold_at_the_borders() {
    let smp = |ws, wt, f| Sampler {
        wrap_s: ws,
        wrap_t: wt,
        filter: f,
    };
    let g = PackedScene::new(&textured_scene(NEAREST_REPEAT), BvhPreset::Fast);
    let bits = |s: Sampler| {
        g.materials[0].sampler_bits & !0x1f
            | s.wrap_s as u32
            | (s.wrap_t as u32) << 2
            | (s.filter as u32) << 4
    };
    let texel = |x: u32, y: u32| {
        Vec4::new(
            lut(40 * x + 10),
            lut(40 * y + 20),
            lut(if x == 0 && y == 0 { 200 } else { 5 }),
            1.0,
        )
    };
    // Texel centres, nearest and bilinear: exactly the texel's linear value.
    for f in [Filter::Nearest, Filter::Linear] {
        for (x, y) in [(0, 0), (1, 2), (2, 1)] {
            let uv = Vec2::new((x as f32 + 0.5) / 3.0, (y as f32 + 0.5) / 3.0);
            assert_eq!(
                texture::sample(
                    &g.textures,
                    0,
                    bits(smp(Wrap::Repeat, Wrap::Repeat, f)),
                    uv,
                    NO_LOD
                ),
                texel(x, y),
                "{f:?} ({x},{y})"
            );
        }
    }
    // Top-left texel is v = 0: row 0 of the image.
    assert_eq!(
        texture::sample(
            &g.textures,
            0,
            bits(NEAREST_REPEAT),
            Vec2::new(0.1, 0.1),
            NO_LOD
        )
        .z,
        lut(200)
    );
    // Borders: u just outside [0, 1] on each side.
    let row = 0.5;
    for (mode, left, right) in [
        (Wrap::Repeat, 2, 0),
        (Wrap::ClampToEdge, 0, 2),
        (Wrap::MirroredRepeat, 0, 2),
    ] {
        let b = bits(smp(mode, Wrap::Repeat, Filter::Nearest));
        assert_eq!(
            texture::sample(&g.textures, 0, b, Vec2::new(-0.1, row), NO_LOD),
            texel(left, 1),
            "{mode:?} left"
        );
        assert_eq!(
            texture::sample(&g.textures, 0, b, Vec2::new(1.2, row), NO_LOD),
            texel(right, 1),
            "{mode:?} right"
        );
    }
    // Mirrored repeat one period out: u in (1, 2) runs backwards.
    let m = bits(smp(Wrap::MirroredRepeat, Wrap::Repeat, Filter::Nearest));
    assert_eq!(
        texture::sample(&g.textures, 0, m, Vec2::new(1.1, row), NO_LOD),
        texel(2, 1)
    );
    assert_eq!(
        texture::sample(&g.textures, 0, m, Vec2::new(1.9, row), NO_LOD),
        texel(0, 1)
    );
    // Bilinear exactly on the edge between texels 0 and 1: their mean.
    let b = bits(smp(Wrap::Repeat, Wrap::Repeat, Filter::Linear));
    let mid = texture::sample(&g.textures, 0, b, Vec2::new(1.0 / 3.0, 0.5 / 3.0), NO_LOD);
    let expect = texel(0, 0) * 0.5 + texel(1, 0) * 0.5;
    assert!(
        (mid - expect).abs().max_element() < 1e-7,
        "{mid} vs {expect}"
    );
    // Bilinear across the repeat seam at u = 0 mixes the last and first columns.
    let seam = texture::sample(&g.textures, 0, b, Vec2::new(0.0, 0.5), NO_LOD);
    assert!(
        (seam - (texel(2, 1) * 0.5 + texel(0, 1) * 0.5))
            .abs()
            .max_element()
            < 1e-7
    );
}

/// Corner pixels of a render where the quad fills the frame show the corner texels, with the
/// radiance of the shading formula, on both engines.
#[test]
fn rendered_orientation_and_texel_values_on_both_engines() {
    let mut scene = textured_scene(NEAREST_REPEAT);
    let power = 100.0f32;
    scene.lights = vec![Light::point(Vec3::new(0.0, 0.0, 2.0), Vec3::splat(power))];
    // tan(vfov/2) = 1/2 at distance 2: the quad spans the frame exactly.
    let cam = Camera {
        eye: Vec3::new(0.0, 0.0, 2.0),
        target: Vec3::ZERO,
        up: Vec3::Y,
        vfov: 2.0 * 0.5f32.atan(),
        ortho_half_height: None,
    };
    let (w, h) = (6u32, 6u32);
    let geom = PackedScene::new(&scene, BvhPreset::Fast);
    let mut cpu = RayTracer::new();
    cpu.set_geometry(geom.clone());
    let mut g = common::gpu();
    g.set_scene(&geom).unwrap();
    for accel in [Accel::Array, Accel::Bvh] {
        let s = RenderSettings::new(w, h, 1, accel);
        let images = [
            cpu.render(&s, &cam, None).unwrap(),
            g.render(&s, &cam).unwrap().image,
        ];
        for img in &images {
            for (x, y, tx, ty) in [
                (0, 0, 0, 0),
                (w - 1, 0, 2, 0),
                (0, h - 1, 0, 2),
                (w - 1, h - 1, 2, 2),
            ] {
                // The hit point in the plane z = 0 and the formula in f64.
                let r = cam.frame(w, h).ray(x, y);
                let t = -r.origin.z as f64 / r.dir.z as f64;
                let p = [
                    r.origin.x as f64 + t * r.dir.x as f64,
                    r.origin.y as f64 + t * r.dir.y as f64,
                ];
                let d2 = p[0] * p[0] + p[1] * p[1] + 4.0;
                let cos = 2.0 / d2.sqrt();
                let k = [
                    lut(40 * tx + 10),
                    lut(40 * ty + 20),
                    lut(if tx == 0 && ty == 0 { 200 } else { 5 }),
                ];
                let l = img.get(x, y).to_array();
                for c in 0..3 {
                    let e = power as f64 / (4.0 * std::f64::consts::PI * d2) * cos * k[c] as f64
                        / std::f64::consts::PI;
                    assert!(
                        ((l[c] as f64 - e) / e).abs() < 1e-5,
                        "{accel:?} pixel ({x},{y}) channel {c}: {} vs {e}",
                        l[c]
                    );
                }
            }
        }
    }
}

/// Front quad: a 2×1 texture whose left texel is transparent; behind it, an untextured quad.
fn cut_out_scene() -> Scene {
    let mut scene = common::scene_from(&[]);
    scene.triangles = quad(0.0, 0, true)
        .into_iter()
        .chain(quad(-1.0, 1, false))
        .collect();
    scene.materials = vec![
        Material {
            alpha_mode: AlphaMode::Mask,
            alpha_cutoff: 0.5,
            double_sided: true,
            ..textured_material(NEAREST_REPEAT)
        },
        Material {
            base_color: [0.2, 0.9, 0.2, 1.0],
            ..Material::default()
        },
    ];
    scene.images = vec![Image {
        name: "hole".into(),
        width: 2,
        height: 1,
        texels: vec![px(255, 0, 0, 0), px(255, 0, 0, 255)],
    }];
    scene.lights = vec![Light::point(Vec3::new(0.0, 0.0, 3.0), Vec3::splat(50.0))];
    scene
}

#[test]
fn alpha_mask_cut_out_shows_the_quad_behind_on_both_engines() {
    let scene = cut_out_scene();
    // The frame (±0.79 × ±0.39 at the front quad) lies inside both quads.
    let cam = Camera::new(Vec3::new(0.0, 0.0, 3.0), Vec3::ZERO, Vec3::Y, 15.0);
    let geom = PackedScene::new(&scene, BvhPreset::Fast);
    let (w, h) = (16u32, 8u32);
    let f = cam.frame(w, h);
    let mut g = common::gpu();
    g.set_scene(&geom).unwrap();
    let mut cpu = RayTracer::new();
    cpu.set_geometry(geom.clone());
    for accel in [Accel::Array, Accel::Bvh] {
        let s = RenderSettings::new(w, h, 1, accel);
        let gr = g.render(&s, &cam).unwrap();
        let cimg = cpu.render(&s, &cam, None).unwrap();
        for y in 0..h {
            for x in 0..w {
                let hit = geom.closest_hit(&f.ray(x, y), accel).map(|h| h.prim);
                // Triangles 0, 1: front quad; 2, 3: back quad.
                let expect_back = x < w / 2;
                assert_eq!(
                    hit.map(|p| p >= 2),
                    Some(expect_back),
                    "cpu {accel:?} ({x},{y})"
                );
                assert_eq!(
                    gr.hit_ids[(y * w + x) as usize],
                    hit.unwrap(),
                    "gpu {accel:?} ({x},{y})"
                );
                let c = cimg.get(x, y);
                assert_eq!(c.y > c.x, expect_back, "back quad is green, front red");
            }
        }
        assert!(gr.image == cimg, "{accel:?}: GPU and CPU images differ");
    }
}

/// Untextured alpha masks: a material whose factor fails its cutoff is cut out everywhere, one
/// that passes is solid. The Vulkan engine compiles its alpha test out when no surface may be
/// cut out (`PackedScene::may_cut_out`), so both cases and the textured one are checked.
#[test]
fn untextured_alpha_masks_cut_out_whole_materials_on_both_engines() {
    assert!(PackedScene::new(&cut_out_scene(), BvhPreset::Fast).may_cut_out());
    let cam = Camera::new(Vec3::new(0.0, 0.0, 3.0), Vec3::ZERO, Vec3::Y, 15.0);
    let (w, h) = (8u32, 4u32);
    let mut g = common::gpu();
    let mut cpu = RayTracer::new();
    for (alpha, cut_out) in [(0.3f32, true), (1.0, false)] {
        let mut scene = common::scene_from(&[]);
        scene.triangles = quad(0.0, 0, false)
            .into_iter()
            .chain(quad(-1.0, 1, false))
            .collect();
        scene.materials = vec![
            Material {
                base_color: [0.9, 0.2, 0.2, alpha],
                alpha_mode: AlphaMode::Mask,
                alpha_cutoff: 0.5,
                ..Material::default()
            },
            Material {
                base_color: [0.2, 0.9, 0.2, 1.0],
                ..Material::default()
            },
        ];
        scene.lights = vec![Light::point(Vec3::new(0.0, 0.0, 3.0), Vec3::splat(50.0))];
        let geom = PackedScene::new(&scene, BvhPreset::Fast);
        assert!(!geom.textured());
        assert_eq!(geom.may_cut_out(), cut_out, "alpha {alpha}");
        g.set_scene(&geom).unwrap();
        cpu.set_geometry(geom.clone());
        for accel in [Accel::Array, Accel::Bvh] {
            let s = RenderSettings::new(w, h, 1, accel);
            let gr = g.render(&s, &cam).unwrap();
            // Triangles 0, 1: front quad; 2, 3: back quad.
            assert!(
                gr.hit_ids.iter().all(|&p| (p >= 2) == cut_out),
                "alpha {alpha} {accel:?}: {:?}",
                gr.hit_ids
            );
            assert!(
                gr.image == cpu.render(&s, &cam, None).unwrap(),
                "alpha {alpha} {accel:?}: GPU and CPU images differ"
            );
        }
    }
}

fn parity_with_light(name: &str, mut scene: Scene, w: u32, h: u32) {
    let cam = scene.camera(None).unwrap();
    if scene.lights.is_empty() {
        let d = (cam.eye - cam.target).length();
        scene.lights = vec![Light::point(
            cam.eye + Vec3::new(0.3, 0.5, 0.2) * d,
            Vec3::splat(20.0 * d * d),
        )];
    }
    let geom = PackedScene::new(&scene, BvhPreset::Fast);
    assert!(geom.textured(), "{name} is textured");
    let mut g = common::gpu();
    g.set_scene(&geom).unwrap();
    let mut cpu = RayTracer::new();
    cpu.set_geometry(geom.clone());
    let f = cam.frame(w, h);
    for accel in [Accel::Array, Accel::Bvh] {
        let s = RenderSettings::new(w, h, 2, accel);
        let reference = cpu.render(&s, &cam, None).unwrap();
        let gr = g.render(&s, &cam).unwrap();
        let ids = eyerays::cpu::hit_ids(&geom, &f, accel, 1);
        assert!(
            reference.pixels.iter().any(|p| *p != Vec3::ZERO),
            "{name}: the reference image is not black"
        );
        let e = eyerays::metrics::compare(&gr.image, Some((&gr.hit_ids, &ids)), &reference);
        let (same, err) = (1.0 - e.hit_mismatch, e.rel_rmse);
        assert!(
            same >= 0.9999 && err <= 1e-5,
            "{name} {accel:?}: same triangle {same}, relative RMSE {err:e}"
        );
        assert_eq!(gr.image.non_finite_count(), 0);
    }
}

#[test]
fn packets_mixing_cut_out_and_opaque_rays_match_the_cpu() {
    // The cut-out scene at odd sizes and with supersampling: the GPU traces pixel packets
    // (`PACKET_SHAPE`), so some packets hold rays that retrace past the cut-out texel and rays
    // that do not, and the last packet row and column stick out of the image.
    let (pw, ph) = eyerays::gpu::shader::PACKET_SHAPE;
    assert!(pw >= 2 && pw % 2 == 0, "a packet {pw} wide");
    let scene = cut_out_scene();
    let geom = PackedScene::new(&scene, BvhPreset::Fast);
    let mut g = common::gpu();
    g.set_scene(&geom).unwrap();
    let mut cpu = RayTracer::new();
    cpu.set_geometry(geom.clone());
    for (w, h) in [(15u32, 7u32), (21, 9)] {
        // Aim so that the texel edge (x = 0) falls 0.4 pixel into an odd column: between
        // two columns of one packet (packets are an even number of columns wide).
        let half_w = 3.0 * 6f32.to_radians().tan() * w as f32 / h as f32;
        let edge = (2 * (w / 4) + 1) as f32 + 0.4;
        let x = half_w - edge * 2.0 * half_w / w as f32;
        let cam = Camera::new(
            Vec3::new(x, 0.05, 3.0),
            Vec3::new(x, 0.05, 0.0),
            Vec3::Y,
            12.0,
        );
        let f = cam.frame(w, h);
        let back: Vec<bool> = (0..w * h)
            .map(|i| {
                geom.closest_hit(&f.ray(i % w, i / w), Accel::Bvh)
                    .unwrap()
                    .prim
                    >= 2
            })
            .collect();
        let mixed = (0..h / ph).any(|by| {
            (0..w / pw).any(|bx| {
                let b: Vec<bool> = (0..pw * ph)
                    .map(|k| back[((by * ph + k / pw) * w + bx * pw + k % pw) as usize])
                    .collect();
                b.contains(&true) && b.contains(&false)
            })
        });
        assert!(mixed, "{w}x{h}: no {pw}×{ph} packet mixes the two quads");
        for accel in [Accel::Array, Accel::Bvh] {
            for spp in [1, 4] {
                let s = RenderSettings::new(w, h, 1, accel).with_spp(spp);
                let gr = g.render(&s, &cam).unwrap();
                let cimg = cpu.render(&s, &cam, None).unwrap();
                let ids = eyerays::cpu::hit_ids(&geom, &f, accel, s.spp_side());
                assert_eq!(gr.hit_ids, ids, "{w}x{h} {accel:?} spp {spp}: hits");
                assert!(
                    gr.image == cimg,
                    "{w}x{h} {accel:?} spp {spp}: images differ"
                );
            }
        }
    }
}

#[test]
fn gpu_matches_cpu_on_textured_scenes() {
    let d = common::shared_scenes();
    parity_with_light(
        "BoxTextured",
        Scene::load(&d.join("BoxTextured/glTF-Binary/BoxTextured.glb")).unwrap(),
        48,
        32,
    );
    parity_with_light(
        "Duck",
        Scene::load(&d.join("Duck/glTF/Duck.gltf")).unwrap(),
        48,
        32,
    );
    parity_with_light(
        "Dabrovic",
        common::load_repo_scene("scenes/sponza.toml"),
        64,
        32,
    );
    parity_with_light(
        "Crytek",
        common::load_repo_scene("scenes/crytek-sponza.toml"),
        32,
        18,
    );
}

/// `layers` fully transparent quads stacked in front of an opaque one, seen head-on.
fn stacked_cut_outs(layers: u32) -> Scene {
    let mut scene = cut_out_scene();
    scene.images[0].texels = vec![px(255, 0, 0, 0); 2];
    let back = scene.triangles[2..].to_vec();
    scene.triangles = (0..layers)
        .flat_map(|i| quad(-(i as f32) * 1e-3, 0, true))
        .chain(back.into_iter().map(|mut t| {
            t.positions.iter_mut().for_each(|p| p.z = -2.0);
            t
        }))
        .collect();
    scene
}

#[test]
fn a_walk_cut_short_by_the_device_is_an_error_not_a_wrong_image() {
    // Every cut-out hit restarts the GPU walk past it, so a ray through n transparent layers
    // walks the BVH n + 1 times: within llvmpipe's 65 535 loop iterations per invocation for a
    // few layers, far beyond it for thousands.
    let cam = Camera::new(Vec3::new(0.0, 0.0, 3.0), Vec3::ZERO, Vec3::Y, 15.0);
    let s = RenderSettings::new(4, 2, 1, Accel::Bvh);
    for layers in [20u32, 10000] {
        let scene = stacked_cut_outs(layers);
        let geom = PackedScene::new(&scene, BvhPreset::Fast);
        let mut g = common::gpu();
        g.set_scene(&geom).unwrap();
        let mut cpu = RayTracer::new();
        cpu.set_geometry(geom.clone());
        let reference = cpu.render(&s, &cam, None).unwrap();
        let ids = eyerays::cpu::hit_ids(&geom, &cam.frame(4, 2), Accel::Bvh, 1);
        assert!(
            ids.iter().all(|&p| p >= 2 * layers),
            "the CPU sees the back quad"
        );
        let llvmpipe = g.device_info().is_llvmpipe();
        let rays: Vec<_> = (0..8).map(|i| cam.frame(4, 2).ray(i % 4, i / 4)).collect();
        match (g.render(&s, &cam), g.trace_rays(&rays, Accel::Bvh)) {
            (Ok(r), Ok(hits)) => {
                assert!(
                    !(llvmpipe && layers == 10000),
                    "llvmpipe walked {layers} layers within its loop budget?"
                );
                assert_eq!(r.hit_ids, ids, "{layers} layers");
                assert!(r.image == reference, "{layers} layers: images differ");
                let prims: Vec<u32> = hits.iter().map(|h| h.unwrap().0).collect();
                assert_eq!(prims, ids, "{layers} layers: ray list");
            }
            (r, h) => {
                assert!(llvmpipe && layers == 10000, "{layers} layers: {r:?} {h:?}");
                for e in [r.err().unwrap().to_string(), h.err().unwrap().to_string()] {
                    eprintln!("{e}");
                    assert!(e.contains("65 535") && e.contains("ended early"), "{e}");
                }
            }
        }
    }
}

#[test]
fn many_samples_per_pixel_on_the_textured_crytek_sponza_match_the_cpu() {
    // llvmpipe exits every loop of an invocation once their iterations together reach 65 535;
    // when one invocation traced all k² samples of its packet, 64 spp here ran past it
    // (relative RMSE 2e-2). The engine now dispatches each sample on its own.
    let scene = common::load_repo_scene("scenes/crytek-sponza.toml");
    let cam = scene.camera(None).unwrap();
    let geom = PackedScene::new(&scene, BvhPreset::Fast);
    let mut g = common::gpu();
    g.set_scene(&geom).unwrap();
    let mut cpu = RayTracer::new();
    cpu.set_geometry(geom.clone());
    let (w, h) = (64, 36);
    let s = RenderSettings::new(w, h, 2, Accel::Bvh).with_spp(64);
    let reference = cpu.render(&s, &cam, None).unwrap();
    let gr = g.render(&s, &cam).unwrap();
    assert_eq!(gr.submissions, 64, "one submission per sample");
    let ids = eyerays::cpu::hit_ids(&geom, &cam.frame(w, h), Accel::Bvh, s.spp_side());
    let e = eyerays::metrics::compare(&gr.image, Some((&gr.hit_ids, &ids)), &reference);
    assert!(e.hit_mismatch == 0.0 && e.rel_rmse <= 1e-5, "64 spp: {e:?}");
}

/// Distinct images that base colours sample, and emissive textures of materials whose
/// emissive factor is not zero, counted from the glTF JSON itself.
fn distinct_shaded_images(path: &std::path::Path) -> usize {
    let j: serde_json::Value = serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap();
    let mut set = std::collections::BTreeSet::new();
    for m in j["materials"].as_array().unwrap() {
        if let Some(t) = m["pbrMetallicRoughness"]["baseColorTexture"]["index"].as_u64() {
            set.insert(j["textures"][t as usize]["source"].as_u64().unwrap());
        }
        let emits = m["emissiveFactor"]
            .as_array()
            .is_some_and(|f| f.iter().any(|c| c.as_f64() != Some(0.0)));
        if let (true, Some(t)) = (emits, m["emissiveTexture"]["index"].as_u64()) {
            set.insert(j["textures"][t as usize]["source"].as_u64().unwrap());
        }
    }
    set.len()
}

#[test]
fn only_the_images_shading_samples_are_decoded() {
    let d = common::shared_scenes();
    // DamagedHelmet: its base colour and its emission; never its normal, metallic-roughness
    // or occlusion images.
    for (file, expect) in [
        ("sponza-crytek-capsaicin/Sponza.gltf", 24),
        ("sponza-dabrovic/sponza.gltf", 11),
        ("DamagedHelmet/glTF/DamagedHelmet.gltf", 2),
    ] {
        let path = d.join(file);
        let s = Scene::load(&path).unwrap();
        assert_eq!(s.images.len(), distinct_shaded_images(&path), "{file}");
        assert_eq!(s.images.len(), expect, "{file}");
    }
    // An untextured scene prepares no texel, UV or table data.
    let g = PackedScene::new(&Scene::cornell_box(), BvhPreset::Fast);
    assert!(
        !g.textured()
            && g.uvs.is_empty()
            && g.textures.texels.is_empty()
            && g.textures.srgb_lut.is_empty()
    );
}

/// A glTF whose material samples `uri`.
fn textured_gltf(uri: &str) -> String {
    let tri = [[0.0f32, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
    let mut v: serde_json::Value = serde_json::from_str(&common::gltf_json(
        &tri,
        None,
        serde_json::json!([{"mesh": 0}]),
        &[0],
        serde_json::json!({}),
    ))
    .unwrap();
    // TEXCOORD_0 reuses the first 24 bytes of the position data as 3 float pairs.
    v["accessors"].as_array_mut().unwrap().push(
        serde_json::json!({"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC2"}),
    );
    v["meshes"][0]["primitives"][0]["attributes"]["TEXCOORD_0"] = 1.into();
    v["meshes"][0]["primitives"][0]["material"] = 0.into();
    v["materials"] = serde_json::json!([{"name": "brick", "pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}]);
    v["textures"] = serde_json::json!([{"source": 0}]);
    v["images"] = serde_json::json!([{"uri": uri}]);
    v.to_string()
}

/// Every pixel layout loads as the `image` crate's RGBA8 conversion of it: RGBA and RGB decode
/// straight into the texels (PNG, lossless WebP, a one-texel-wide PNG and JPEG, each through its
/// own decoder), the others (grey, grey and alpha, 16-bit) through the conversion.
#[test]
fn images_of_every_pixel_layout_load_as_their_rgba8() {
    let tmp = common::TempDir::new("layouts");
    let rgba = image::RgbaImage::from_fn(13, 7, |x, y| {
        image::Rgba([
            (37 * x + 11 * y) as u8,
            (5 * x * y) as u8,
            (200 - 9 * y) as u8,
            (17 * x + 3) as u8,
        ])
    });
    let all = image::DynamicImage::ImageRgba8(rgba);
    let column = all.crop_imm(4, 0, 1, 7);
    let cases = [
        ("rgba.png", all.clone(), image::ImageFormat::Png),
        ("rgba.webp", all.clone(), image::ImageFormat::WebP),
        (
            "column.png",
            column.to_rgb8().into(),
            image::ImageFormat::Png,
        ),
        ("rgb.png", all.to_rgb8().into(), image::ImageFormat::Png),
        ("rgb.jpg", all.to_rgb8().into(), image::ImageFormat::Jpeg),
        ("grey.png", all.to_luma8().into(), image::ImageFormat::Png),
        (
            "grey-alpha.png",
            all.to_luma_alpha8().into(),
            image::ImageFormat::Png,
        ),
        ("rgb16.png", all.to_rgb16().into(), image::ImageFormat::Png),
    ];
    for (name, img, format) in cases {
        img.save_with_format(tmp.path(name), format).unwrap();
        let expect: Vec<u32> = image::open(tmp.path(name))
            .unwrap()
            .to_rgba8()
            .pixels()
            .map(|p| u32::from_le_bytes(p.0))
            .collect();
        let p = tmp.path(&format!("{name}.gltf"));
        std::fs::write(&p, textured_gltf(name)).unwrap();
        let scene = Scene::load(&p).unwrap();
        let got = &scene.images[0];
        assert_eq!(
            (got.width, got.height),
            (img.width(), img.height()),
            "{name}"
        );
        assert!(got.texels == expect, "{name}: texels differ");
    }
}

#[test]
fn missing_corrupt_and_huge_images_are_clear_errors() {
    let tmp = common::TempDir::new("badimg");
    let p = tmp.path("t.gltf");
    let run = |extra: &[&str]| {
        let out = tmp.path("o.png");
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_eyerays"))
            .args([
                "render",
                p.to_str().unwrap(),
                "-o",
                out.to_str().unwrap(),
                "--size",
                "8x8",
            ])
            .args(extra)
            .output()
            .unwrap();
        (
            o.status.code(),
            String::from_utf8_lossy(&o.stderr).into_owned(),
            out.exists(),
        )
    };
    // Missing file.
    std::fs::write(&p, textured_gltf("nope.png")).unwrap();
    let (code, err, out) = run(&[]);
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains("images[0]") && err.contains("brick") && err.contains("nope.png") && !out,
        "{err}"
    );
    // With the flag: a loud warning and a magenta placeholder.
    let (code, err, out) = run(&["--texture-placeholder"]);
    assert_eq!(code, Some(0), "{err}");
    assert!(
        err.contains("warning") && err.contains("placeholder") && out,
        "{err}"
    );
    // Corrupt image.
    std::fs::write(tmp.path("bad.png"), b"\x89PNG\r\n\x1a\nthis is not a png").unwrap();
    std::fs::write(&p, textured_gltf("bad.png")).unwrap();
    let (code, err, _) = run(&[]);
    assert_eq!(code, Some(1));
    assert!(err.contains("images[0]") && err.contains("cannot"), "{err}");
    // A PNG header claiming 100000×100000: refused from the header, nothing decoded.
    let mut ihdr = b"IHDR".to_vec();
    ihdr.extend(100_000u32.to_be_bytes());
    ihdr.extend(100_000u32.to_be_bytes());
    ihdr.extend([8, 6, 0, 0, 0]);
    let mut png = b"\x89PNG\r\n\x1a\n".to_vec();
    png.extend(13u32.to_be_bytes());
    png.extend(&ihdr);
    png.extend(crc32fast::hash(&ihdr).to_be_bytes());
    // An empty IDAT and IEND: a well-formed header, no pixel data at all.
    for chunk in [&b"IDAT"[..], &b"IEND"[..]] {
        png.extend(0u32.to_be_bytes());
        png.extend(chunk);
        png.extend(crc32fast::hash(chunk).to_be_bytes());
    }
    std::fs::write(tmp.path("huge.png"), &png).unwrap();
    std::fs::write(&p, textured_gltf("huge.png")).unwrap();
    let (code, err, _) = run(&[]);
    assert_eq!(code, Some(1));
    assert!(
        err.contains("100000x100000") && err.contains("refused"),
        "{err}"
    );
    assert!(!err.contains("panicked"));
}

/// A scene whose images together decode past the limit is refused from their headers, naming
/// the image that crosses it; at the limit it loads.
#[test]
fn the_scenes_images_together_are_limited_before_decoding() {
    let p = common::repo().join("scenes/texture-showcase.gltf");
    let scene = Scene::load_with(&p, &common::load_options()).unwrap();
    assert!(scene.images.len() >= 2);
    let total: u64 = scene
        .images
        .iter()
        .map(|i| i.width as u64 * i.height as u64 * 4)
        .sum();
    let with = |limit: u64| eyerays::scene::LoadOptions {
        image_bytes_limit: Some(limit),
        ..common::load_options()
    };
    let at = Scene::load_with(&p, &with(total)).unwrap();
    assert_eq!(at.images.len(), scene.images.len());
    let err = Scene::load_with(&p, &with(total - 1))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("texture-showcase.gltf")
            && err.contains("images[")
            && err.contains("refused before decoding"),
        "{err}"
    );
}

#[test]
fn texture_transform_is_loaded_per_the_extension_and_both_engines_agree() {
    // KHR_texture_transform: offset (0.5037, 0.2519), rotation π/2, scale (2, 3): M = T·R·S.
    // (An offset off the texel grid: Vulkan may fuse the transform into an fma, so a uv exactly
    // on a texel boundary could pick the neighbouring texel on the GPU.)
    let mut v: serde_json::Value = serde_json::from_str(&textured_gltf("t.png")).unwrap();
    v["extensionsUsed"] = serde_json::json!(["KHR_texture_transform"]);
    v["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"]["extensions"] = serde_json::json!({
        "KHR_texture_transform": {"offset": [0.5037, 0.2519], "rotation": std::f32::consts::FRAC_PI_2, "scale": [2.0, 3.0]}
    });
    let tmp = common::TempDir::new("xform");
    let mut png = std::io::Cursor::new(Vec::new());
    image::RgbaImage::from_fn(3, 3, |x, y| {
        image::Rgba([40 * x as u8 + 10, 40 * y as u8 + 20, 5, 255])
    })
    .write_to(&mut png, image::ImageFormat::Png)
    .unwrap();
    std::fs::write(tmp.path("t.png"), png.get_ref()).unwrap();
    let p = tmp.path("x.gltf");
    std::fs::write(&p, v.to_string()).unwrap();
    let scene = Scene::load(&p).unwrap();
    let m = scene.materials[0].base_color_texture.unwrap().transform;
    let expect = [[0.0, 3.0, 0.5037], [-2.0, 0.0, 0.2519]];
    for r in 0..2 {
        for c in 0..3 {
            assert!((m[r][c] - expect[r][c]).abs() < 1e-6, "{m:?}");
        }
    }
    // The same transformed texture on a full-frame quad: CPU and GPU give the same image.
    let mut s = textured_scene(NEAREST_REPEAT);
    s.materials[0]
        .base_color_texture
        .as_mut()
        .unwrap()
        .transform = m;
    s.lights = vec![Light::point(Vec3::new(0.0, 0.0, 2.0), Vec3::splat(50.0))];
    let cam = Camera {
        eye: Vec3::new(0.0, 0.0, 2.0),
        target: Vec3::ZERO,
        up: Vec3::Y,
        vfov: 2.0 * 0.5f32.atan(),
        ortho_half_height: None,
    };
    let geom = PackedScene::new(&s, BvhPreset::Fast);
    let mut cpu = RayTracer::new();
    cpu.set_geometry(geom.clone());
    let mut g = common::gpu();
    g.set_scene(&geom).unwrap();
    let st = RenderSettings::new(12, 12, 1, Accel::Bvh);
    let a = cpu.render(&st, &cam, None).unwrap();
    assert!(a == g.render(&st, &cam).unwrap().image);
    // Pixel (0, 0) has uv ≈ (1/24, 1/24) → (0.5037 + 3·v, 0.2519 − 2·u) ≈ (0.629, 0.169): texel (1, 0).
    let r = cam.frame(12, 12).ray(0, 0);
    let hit = geom.closest_hit(&r, Accel::Bvh).unwrap();
    let k = geom.base_color(&geom.triangles[hit.slot as usize], hit.bary, NO_LOD);
    assert_eq!(k.x, lut(50));
    assert_eq!(k.y, lut(20));
}

/// Emission: L = L_e + Σ lights with L_e = factor × emissive texel, on the CPU (scalar and
/// packet paths), the GPU and the f64 reference; the emissive texture has its own sampler and
/// transform, on the base colour's coordinates.
#[test]
fn emission_adds_factor_times_texture_on_every_engine() {
    // The quad spans the frame exactly: 3 × 3 pixels on the 3 × 3 texels (nearest).
    let cam = Camera::new(
        Vec3::new(0.0, 0.0, 2.0),
        Vec3::ZERO,
        Vec3::Y,
        2.0 * 0.5f32.atan().to_degrees(),
    );
    let factor = [0.5, 0.25, 2.0];
    let emissive = |texture: bool| {
        let mut s = common::scene_from(&[]);
        s.triangles = quad(0.0, 0, true).to_vec();
        s.images = vec![image3()];
        s.materials = vec![Material {
            base_color: [0.0, 0.0, 0.0, 1.0],
            emissive: factor,
            emissive_texture: texture.then_some(TextureRef {
                image: 0,
                sampler: NEAREST_REPEAT,
                tex_coord: 0,
                transform: IDENTITY_UV_TRANSFORM,
            }),
            ..Material::default()
        }];
        s
    };
    // Full resolution: one pixel a texel exactly (trilinear would blend in level 1 off-centre).
    let engines = |scene: &Scene| {
        let geom = PackedScene::new_filtered(scene, BvhPreset::Fast, TextureFilter::Bilinear);
        let mut cpu = RayTracer::new();
        cpu.set_geometry(geom.clone());
        let mut gpu = common::gpu();
        gpu.set_scene(&geom).unwrap();
        let s = RenderSettings::new(3, 3, 2, Accel::Bvh);
        vec![
            (
                "cpu array",
                cpu.render(&s.with_accel(Accel::Array), &cam, None).unwrap(),
            ),
            ("cpu bvh", cpu.render(&s, &cam, None).unwrap()),
            ("vulkan", gpu.render(&s, &cam).unwrap().image),
            (
                "reference",
                eyerays::reference::render(&geom, &cam, 3, 3, 1, 1).image,
            ),
        ]
    };
    // Factor only: every pixel is the factor, on a black, unlit surface.
    for (name, img) in engines(&emissive(false)) {
        assert!(
            img.pixels.iter().all(|p| *p == Vec3::from(factor)),
            "{name}: {:?}",
            img.pixels
        );
    }
    // Factor × texel (sRGB-decoded), pixel (x, y) on texel (x, y).
    for (name, img) in engines(&emissive(true)) {
        for y in 0..3 {
            for x in 0..3 {
                let b = if x == 0 && y == 0 { 200 } else { 5 };
                let want = Vec3::new(
                    lut(40 * x + 10) * factor[0],
                    lut(40 * y + 20) * factor[1],
                    lut(b) * factor[2],
                );
                let got = img.get(x, y);
                assert!(
                    (got - want).abs().max_element() <= 1e-6 * want.max_element(),
                    "{name} ({x}, {y}): {got} vs {want}"
                );
            }
        }
    }
    // With a light, emission comes first in the sum, then each light (the same bits as the
    // lit image plus L_e where the emission is exactly representable).
    let mut lit = emissive(false);
    lit.materials[0].base_color = [0.8, 0.8, 0.8, 1.0];
    lit.lights = vec![Light::point(Vec3::new(0.0, 0.0, 1.0), Vec3::splat(10.0))];
    let mut dark = lit.clone();
    dark.materials[0].emissive = [0.0; 3];
    for ((name, a), (_, b)) in engines(&lit).into_iter().zip(engines(&dark)) {
        for (p, q) in a.pixels.iter().zip(&b.pixels) {
            let want = Vec3::from(factor) + *q;
            assert!(
                (*p - want).abs().max_element() <= 1e-6 * want.max_element(),
                "{name}: {p} vs {want}"
            );
        }
    }
}

/// Back-face culling: a single-sided quad seen from behind lets the ray through to what lies
/// beyond it, on every engine; a double-sided one stays visible from both sides; without
/// culling every triangle is two-sided.
#[test]
fn backface_culling_hides_single_sided_backs_on_every_engine() {
    let mut s = common::scene_from(&[]);
    // A: z = 0, facing +z, single-sided (material 0). B: z = 1, facing −z, double-sided (1).
    let mut b: Vec<Triangle> = quad(1.0, 1, false).to_vec();
    for t in &mut b {
        t.positions.swap(1, 2);
        t.normals = [-Vec3::Z; 3];
    }
    s.triangles = quad(0.0, 0, false).into_iter().chain(b).collect();
    s.materials = vec![
        Material::default(),
        Material {
            double_sided: true,
            ..Material::default()
        },
    ];
    let (a_ids, b_ids) = ([0u32, 1], [2u32, 3]);
    let from_behind = Camera::new(Vec3::new(0.0, 0.0, -3.0), Vec3::ZERO, Vec3::Y, 10.0);
    let from_front = Camera::new(
        Vec3::new(0.0, 0.0, 4.0),
        Vec3::new(0.0, 0.0, 1.0),
        Vec3::Y,
        10.0,
    );
    let mut gpu = common::gpu();
    for (cull, cam, want, what) in [
        (false, &from_behind, a_ids, "two-sided: A's back"),
        (true, &from_behind, b_ids, "culled: through A to B"),
        (true, &from_front, b_ids, "double-sided B from behind"),
    ] {
        let mut geom = PackedScene::new(&s, BvhPreset::Fast);
        if cull {
            geom = geom.with_backface_culling(&s);
        }
        assert_eq!(geom.may_cut_out(), cull);
        let f = cam.frame(4, 4);
        let mut images = Vec::new();
        for accel in [Accel::Array, Accel::Bvh] {
            let cpu = eyerays::cpu::hit_ids(&geom, &f, accel, 1);
            assert!(
                cpu.iter().all(|id| want.contains(id)),
                "{what}, cpu {accel:?}: {cpu:?}"
            );
            gpu.set_scene(&geom).unwrap();
            let g = gpu
                .render(&RenderSettings::new(4, 4, 1, accel), cam)
                .unwrap();
            assert_eq!(g.hit_ids, cpu, "{what}, vulkan {accel:?}");
            let mut rt = RayTracer::new();
            rt.set_geometry(geom.clone());
            let img = rt
                .render(&RenderSettings::new(4, 4, 2, accel), cam, None)
                .unwrap();
            let r = eyerays::reference::render(&geom, cam, 4, 4, 1, 1);
            assert_eq!(r.hit_ids, cpu, "{what}, reference");
            images.push(img);
        }
        // The array path shades ray by ray, the BVH path in packets (culling in the lanes).
        assert!(
            images[0] == images[1],
            "{what}: packet and scalar images differ"
        );
    }
}

#[test]
fn a_cut_out_quad_coplanar_with_an_opaque_one_shows_the_opaque_one_on_both_engines() {
    // The same two triangles twice at z = 0: first fully cut out, then opaque. Every ray hits
    // both at the same distance, the cut-out first in (t, triangle) order, so the GPU's retrace
    // starts at exactly the opaque triangle's distance; with one triangle a leaf the opaque
    // ones' flat boxes end there too, and must not be skipped.
    let mut scene = cut_out_scene();
    scene.images[0].texels = vec![px(255, 0, 0, 0); 2];
    scene.triangles = quad(0.0, 0, true)
        .into_iter()
        .chain(quad(0.0, 1, false))
        .collect();
    let cam = Camera::new(Vec3::new(0.1, 0.05, 3.0), Vec3::ZERO, Vec3::Y, 20.0);
    let (w, h) = (9u32, 7u32);
    let build = eyerays::accel::bvh::BvhBuild {
        preset: BvhPreset::Fast,
        max_leaf: 1,
    };
    let geom = PackedScene::new(&scene, build);
    let mut g = common::gpu();
    g.set_scene(&geom).unwrap();
    let mut cpu = RayTracer::new();
    cpu.set_geometry(geom.clone());
    for accel in [Accel::Bvh, Accel::Array] {
        let s = RenderSettings::new(w, h, 1, accel);
        let ids = eyerays::cpu::hit_ids(&geom, &cam.frame(w, h), accel, 1);
        assert!(
            ids.iter().all(|&p| p == 2 || p == 3),
            "{accel:?}: the CPU sees the opaque quad everywhere: {ids:?}"
        );
        let gr = g.render(&s, &cam).unwrap();
        assert_eq!(gr.hit_ids, ids, "{accel:?}: hits");
        assert!(
            gr.image == cpu.render(&s, &cam, None).unwrap(),
            "{accel:?}: images"
        );
    }
}
