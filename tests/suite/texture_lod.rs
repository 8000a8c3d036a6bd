//! Texture level of detail: the mip chains built at load, the ray-cone level against its
//! closed form, the log2 both engines share, and trilinear filtering against the supersampled
//! truth (and the GPU against the CPU).

use eyerays::accel::bvh::BvhPreset;
use eyerays::camera::Camera;
use eyerays::cpu::RayTracer;
use eyerays::layout::INVALID_INDEX;
use eyerays::metrics::compare;
use eyerays::packed::PackedScene;
use eyerays::scene::{Image, Material, Scene, TextureRef, Triangle, IDENTITY_UV_TRANSFORM};
use eyerays::settings::{Accel, RenderSettings};
use eyerays::texture::{self, log2_approx, TextureFilter, Textures};
use glam::{Vec2, Vec3};

use crate::common;

fn rgba(r: u32, g: u32, b: u32, a: u32) -> u32 {
    r | g << 8 | b << 16 | a << 24
}

fn image(width: u32, height: u32, texels: Vec<u32>) -> Image {
    Image {
        name: format!("{width}x{height}"),
        width,
        height,
        texels,
    }
}

#[test]
fn mip_chains_average_in_linear_light_and_follow_their_image() {
    // 4 × 2: the left 2 × 2 block black and white in a checker (alpha 255 and 0, which no mip
    // level keeps), the right
    // block one grey; then a 1 × 1 image (no chain) and a 3 × 1 one (odd: one level of all 3).
    let (k, w) = (rgba(0, 0, 0, 255), rgba(255, 255, 255, 0));
    let g = rgba(100, 100, 100, 255);
    let a = image(4, 2, vec![k, w, g, g, w, k, g, g]);
    let one = image(1, 1, vec![g]);
    let three = image(3, 1, vec![k, w, w]);
    let t = Textures::new(
        &[a.clone(), one.clone(), three.clone()],
        TextureFilter::Trilinear,
    );
    // Levels 0 first, in order; then a's 2 × 1 and 1 × 1 levels, then three's 1 × 1.
    let dims: Vec<(u32, u32)> = t.images.iter().map(|i| (i.width, i.height)).collect();
    assert_eq!(dims, [(4, 2), (1, 1), (3, 1), (2, 1), (1, 1), (1, 1)]);
    assert_eq!(
        [
            t.images[0].first_mip,
            t.images[1].first_mip,
            t.images[2].first_mip
        ],
        [3, INVALID_INDEX, 5]
    );
    assert_eq!(texture::mip_levels(4, 2), 3);
    assert_eq!(texture::mip_levels(3, 1), 2);
    let texels = |i: usize| {
        let img = &t.images[i];
        &t.texels[img.offset as usize..(img.offset + img.width * img.height) as usize]
    };
    // Levels ≥ 1 hold linear light as 10-bit square roots, no alpha (red bits 0–9, green
    // 10–19, blue 20–29). Half black, half white is linear 0.5: code round(√0.5 · 1023) = 723.
    let grey = |c: u32| c | c << 10 | c << 20;
    assert!(t.images[3..].iter().all(texture::is_mip_level));
    assert!(!t.images[..3].iter().any(texture::is_mip_level));
    // Grey: sRGB 100 is linear 0.12744 (((100/255 + 0.055)/1.055)^2.4), code 365.
    assert_eq!(texels(3), [grey(723), grey(365)]);
    assert_eq!(texture::mip_rgb(grey(723))[0], (723.0f32 / 1023.0).powi(2));
    // Level 2 from level 1's codes: ((723/1023)² + (365/1023)²) / 2 = 0.31339, code 573.
    assert_eq!(texels(4), [grey(573)]);
    // 3 × 1 to 1 × 1: (0 + 1 + 1) / 3, code round(√(2/3) · 1023) = 835.
    assert_eq!(texels(5), [grey(835)]);
    // White and black keep their ends of the scale.
    let bw = Textures::new(
        &[image(2, 1, vec![w, w]), image(2, 1, vec![k, k])],
        TextureFilter::Trilinear,
    );
    assert_eq!(bw.texels[4..], [grey(1023), grey(0)]);
    // Without trilinear filtering no chain is built.
    for f in [TextureFilter::Bilinear, TextureFilter::Nearest] {
        let t = Textures::new(&[a.clone(), one.clone(), three.clone()], f);
        assert_eq!(t.images.len(), 3, "{f:?}");
        assert!(t.images.iter().all(|i| i.first_mip == INVALID_INDEX));
    }
}

#[test]
fn log2_approx_is_within_its_bound_and_exact_at_powers_of_two() {
    for e in -126..128 {
        let x = 2f32.powi(e);
        assert_eq!(log2_approx(x), e as f32, "2^{e}");
    }
    let mut worst = 0f64;
    for i in 0..100_000 {
        let x = 1.0e-6f32 * 1.000_3f32.powi(i);
        worst = worst.max((log2_approx(x) as f64 - (x as f64).log2()).abs());
    }
    assert!(worst < 2.5e-5, "worst error {worst}");
    assert_eq!(log2_approx(0.0), -128.0);
    assert_eq!(log2_approx(f32::NAN), -128.0);
    assert_eq!(log2_approx(-1.0), -128.0);
    assert_eq!(log2_approx(f32::INFINITY), 128.0);
}

/// A 2 × 2 quad through the origin, its normal turned `angle` radians about y from +z, with
/// the unit uv square on it and an n × n image.
fn turned_quad(angle: f32, n: u32) -> Scene {
    let r = glam::Mat3::from_rotation_y(angle);
    let p =
        [(-1.0, 1.0), (1.0, 1.0), (1.0, -1.0), (-1.0, -1.0)].map(|(x, y)| r * Vec3::new(x, y, 0.0));
    let uv = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)].map(|(u, v)| Vec2::new(u, v));
    let tri = |i: [usize; 3]| Triangle {
        positions: i.map(|k| p[k]),
        normals: [r * Vec3::Z; 3],
        uvs: Some(i.map(|k| uv[k])),
        material: 0,
    };
    let mut s = common::scene_from(&[]);
    s.triangles = vec![tri([0, 2, 1]), tri([0, 3, 2])];
    s.materials = vec![Material {
        base_color_texture: Some(TextureRef {
            image: 0,
            sampler: Default::default(),
            tex_coord: 0,
            transform: IDENTITY_UV_TRANSFORM,
        }),
        ..Material::default()
    }];
    s.images = vec![image(
        n,
        n,
        vec![rgba(128, 128, 128, 255); (n * n) as usize],
    )];
    s
}

/// The level at the image centre: the surface's terms plus the image's ½·log2(texels).
fn centre_level(s: &Scene, cam: &Camera, height: u32) -> f32 {
    let geom = PackedScene::new(s, BvhPreset::Fast);
    let frame = cam.frame(height, height);
    let ray = frame.ray_at(height / 2, height / 2, 0.0, 0.0);
    let hit = geom
        .closest_hit(&ray, Accel::Bvh)
        .expect("the centre ray hits the quad");
    let tri = &geom.triangles[hit.slot as usize];
    let n = s.images[0].width as f32;
    geom.surface_lod(tri, hit.t, ray.dir, frame.cone(1)) + 0.5 * log2_approx(n * n)
}

/// Ray cones: λ = log2(texels a pixel covers) = log2(n/2 · spread · d / cos θ) for n texels
/// across 2 world units seen at distance d with spread 2·tan(vfov/2)/height; for an
/// orthographic camera, log2(n/2 · 2·half_height/height / cos θ).
#[test]
fn ray_cone_level_matches_the_footprint_in_closed_form() {
    let (n, height, d) = (256u32, 64u32, 4.0f32);
    let vfov = 40f32.to_radians();
    let spread = 2.0 * (vfov / 2.0).tan() / height as f32;
    for angle in [0.0f32, 1.0, 1.2] {
        let s = turned_quad(angle, n);
        let cam = Camera {
            eye: Vec3::new(0.0, 0.0, d),
            target: Vec3::ZERO,
            up: Vec3::Y,
            vfov,
            ortho_half_height: None,
        };
        // The centre pixel's corner ray passes just off the origin; its distance is d to 1e-3.
        let want = (n as f32 / 2.0 * spread * d / angle.cos()).log2();
        let got = centre_level(&s, &cam, height);
        assert!(
            (got - want).abs() < 2e-3,
            "perspective, θ = {angle}: {got} vs {want}"
        );
        let ortho = Camera {
            ortho_half_height: Some(1.5),
            ..cam
        };
        let want = (n as f32 / 2.0 * (2.0 * 1.5 / height as f32) / angle.cos()).log2();
        let got = centre_level(&s, &ortho, height);
        assert!(
            (got - want).abs() < 1e-3,
            "orthographic, θ = {angle}: {got} vs {want}"
        );
    }
}

/// The reason for trilinear filtering: on the texture showcase (a far-receding textured floor)
/// at 1 sample a pixel, it is nearer the 64-sample full-resolution truth than bilinear; the GPU
/// gives the CPU's image bit for bit.
#[test]
fn trilinear_beats_bilinear_against_the_supersampled_truth_on_both_engines() {
    let scene = common::load_repo_scene("scenes/texture-showcase.gltf");
    let cam = scene.camera(None).unwrap();
    let (w, h) = (160, 100);
    let bilinear = PackedScene::new_filtered(&scene, BvhPreset::Fast, TextureFilter::Bilinear);
    let trilinear = PackedScene::new(&scene, BvhPreset::Fast);
    let truth = eyerays::reference::render(&bilinear, &cam, w, h, 8, 2).image;
    let settings = RenderSettings::new(w, h, 2, Accel::Bvh);
    let render = |g: &PackedScene| {
        let mut rt = RayTracer::new();
        rt.set_geometry(g.clone());
        rt.render(&settings, &cam, None).unwrap()
    };
    let (bi, tri) = (render(&bilinear), render(&trilinear));
    assert!(
        bi != tri,
        "the showcase is minified somewhere: the levels must be used"
    );
    let (e_bi, e_tri) = (
        compare(&bi, None, &truth).rel_rmse,
        compare(&tri, None, &truth).rel_rmse,
    );
    assert!(e_tri < e_bi, "trilinear {e_tri:.4e} vs bilinear {e_bi:.4e}");
    let mut gpu = common::gpu();
    gpu.set_scene(&trilinear).unwrap();
    assert!(
        gpu.render(&settings, &cam).unwrap().image == tri,
        "GPU = CPU, trilinear"
    );
}

/// Packets decode, filter and blend their lanes' textures together
/// (`texture::BaseColorLanes`), the scalar path one ray at a time: with every filter, the
/// showcase's wrap modes and nearest sampler, a texture transform and an emissive texture, both
/// give the same bits.
#[test]
fn packet_texturing_equals_the_scalar_path_for_every_filter() {
    let mut scene = common::load_repo_scene("scenes/texture-showcase.gltf");
    let lit = scene.materials[1].base_color_texture.unwrap();
    let t = scene.materials[0].base_color_texture.as_mut().unwrap();
    t.transform = [[2.0, 0.5, 0.1], [-0.3, 1.5, 0.2]];
    scene.materials[1].emissive = [0.2, 0.1, 0.05];
    scene.materials[1].emissive_texture = Some(TextureRef {
        transform: [[0.5, 0.0, 0.25], [0.0, 3.0, 0.0]],
        ..lit
    });
    let cam = scene.camera(None).unwrap();
    let (w, h) = (64, 40);
    let settings = RenderSettings::new(w, h, 2, Accel::Bvh);
    let frame = cam.frame(w, h);
    for filter in [
        TextureFilter::Nearest,
        TextureFilter::Bilinear,
        TextureFilter::Trilinear,
    ] {
        let geom = PackedScene::new_filtered(&scene, BvhPreset::Fast, filter);
        let mut rt = RayTracer::new();
        rt.set_geometry(geom.clone());
        let img = rt.render(&settings, &cam, None).unwrap();
        for y in 0..h {
            for x in 0..w {
                let scalar = eyerays::cpu::trace_pixel(&geom, &frame, Accel::Bvh, 1, x, y);
                assert_eq!(img.get(x, y), scalar, "{filter:?}: pixel ({x}, {y})");
            }
        }
        // The emissive texture is in view (so the emission path was compared too).
        let mut dark = scene.clone();
        dark.materials[1].emissive = [0.0; 3];
        let mut rt = RayTracer::new();
        rt.set_geometry(PackedScene::new_filtered(&dark, BvhPreset::Fast, filter));
        assert!(
            rt.render(&settings, &cam, None).unwrap() != img,
            "{filter:?}"
        );
    }
}
