//! Directional lights (analytic, on the CPU scalar and packet paths, the GPU and the f64
//! reference; from glTF and manifests), the default headlight, and the exposure and tone
//! curves of 8-bit output.

use crate::common;

use std::f64::consts::PI;
use std::process::Command;

use eyerays::accel::bvh::BvhPreset;
use eyerays::camera::Camera;
use eyerays::cpu::RayTracer;
use eyerays::image::{Display, RadianceImage, ToneMap};
use eyerays::packed::PackedScene;
use eyerays::scene::{Light, LightKind, Scene};
use eyerays::settings::{Accel, RenderSettings};
use glam::Vec3;
use serde_json::json;

/// A 20 × 20 quad in the plane z = 0 (normal +z) with reflectance `k`.
fn quad(k: f32) -> Scene {
    let s = 10.0;
    let (a, b, c, d) = (
        Vec3::new(-s, -s, 0.0),
        Vec3::new(s, -s, 0.0),
        Vec3::new(s, s, 0.0),
        Vec3::new(-s, s, 0.0),
    );
    let mut scene = common::scene_from(&[[a, b, c], [a, c, d]]);
    scene.materials[0].base_color = [k, k, k, 1.0];
    scene
}

/// The centre pixel of a 3 × 3 render on every engine: CPU array, CPU BVH (packets), GPU, f64.
fn centre_on_every_engine(scene: &Scene, cam: &Camera) -> Vec<(&'static str, f64)> {
    let geom = PackedScene::new(scene, BvhPreset::Fast);
    let mut cpu = RayTracer::new();
    cpu.set_geometry(geom.clone());
    let mut out = Vec::new();
    for (name, accel) in [("cpu array", Accel::Array), ("cpu bvh", Accel::Bvh)] {
        let img = cpu
            .render(&RenderSettings::new(3, 3, 1, accel), cam, None)
            .unwrap();
        out.push((name, img.get(1, 1).x as f64));
    }
    let mut gpu = common::gpu();
    gpu.set_scene(&geom).unwrap();
    let g = gpu
        .render(&RenderSettings::new(3, 3, 1, Accel::Bvh), cam)
        .unwrap();
    out.push(("vulkan", g.image.get(1, 1).x as f64));
    let r = eyerays::reference::render(&geom, cam, 3, 3, 1, 1);
    out.push(("reference", r.image.get(1, 1).x as f64));
    out
}

#[test]
fn directional_light_matches_the_formula_on_every_engine() {
    let (k, e, theta) = (0.8f32, 3.0f32, PI / 3.0);
    let mut scene = quad(k);
    // Travelling down and sideways, 60° from the normal: L = E · cos θ · k/π.
    let dir = Vec3::new(theta.sin() as f32, 0.0, -theta.cos() as f32);
    scene.lights = vec![Light::directional(dir * 5.0, Vec3::splat(e))];
    let cam = Camera::new(Vec3::new(0.0, 0.0, 4.0), Vec3::ZERO, Vec3::Y, 30.0);
    let expected = e as f64 * theta.cos() * k as f64 / PI;
    for (engine, l) in centre_on_every_engine(&scene, &cam) {
        let rel = ((l - expected) / expected).abs();
        assert!(rel < 1e-5, "{engine}: {l} vs {expected} (rel {rel:e})");
    }
    // From below the plane, seen from above: no light reaches the side the camera sees.
    scene.lights = vec![Light::directional(Vec3::Z, Vec3::splat(e))];
    for (engine, l) in centre_on_every_engine(&scene, &cam) {
        assert_eq!(l, 0.0, "{engine}");
    }
    // With a point light too, the two add up (order of the lights as in the scene).
    scene.lights = vec![
        Light::directional(-Vec3::Z, Vec3::splat(e)),
        Light::point(Vec3::new(0.0, 0.0, 2.0), Vec3::splat(100.0)),
    ];
    let expected = (e as f64 + 100.0 / (4.0 * PI * 4.0)) * k as f64 / PI;
    for (engine, l) in centre_on_every_engine(&scene, &cam) {
        let rel = ((l - expected) / expected).abs();
        assert!(rel < 1e-5, "{engine}: {l} vs {expected} (rel {rel:e})");
    }
}

#[test]
fn directional_lights_load_from_gltf_and_manifests() {
    let tmp = common::TempDir::new("dirlight");
    // A node rotated 90° about x: its −z (the light's direction) becomes +y.
    let h = std::f32::consts::FRAC_1_SQRT_2;
    let nodes = json!([
        {"mesh": 0},
        {"rotation": [h, 0.0, 0.0, h], "extensions": {"KHR_lights_punctual": {"light": 0}}}
    ]);
    let extra = json!({
        "extensionsUsed": ["KHR_lights_punctual"],
        "extensions": {"KHR_lights_punctual": {"lights": [
            {"type": "directional", "color": [1.0, 0.5, 0.25], "intensity": 4.0}
        ]}}
    });
    let tri = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
    let gltf = tmp.path("d.gltf");
    std::fs::write(&gltf, common::gltf_json(&tri, None, nodes, &[0, 1], extra)).unwrap();
    let s = Scene::load(&gltf).unwrap();
    assert!(s.warnings.is_empty(), "{:?}", s.warnings);
    assert_eq!(s.lights.len(), 1);
    let LightKind::Directional { direction } = s.lights[0].kind else {
        panic!("{:?}", s.lights[0]);
    };
    assert!((direction - Vec3::Y).length() < 1e-6, "{direction:?}");
    assert_eq!(s.lights[0].power, Vec3::new(4.0, 2.0, 1.0), "lux × colour");

    let manifest = tmp.path("m.toml");
    let write = |lights: &str| {
        std::fs::write(&manifest, format!("model = \"d.gltf\"\n{lights}")).unwrap();
        Scene::load(&manifest)
    };
    let s =
        write("[[lights]]\ndirection = [0.0, 0.0, -2.0]\nirradiance = [1.0, 2.0, 3.0]\n").unwrap();
    assert_eq!(
        s.lights,
        vec![Light::directional(-Vec3::Z, Vec3::new(1.0, 2.0, 3.0))]
    );
    for (bad, needle) in [
        (
            "direction = [0.0, 0.0, 0.0]\nirradiance = [1.0, 1.0, 1.0]",
            "non-zero",
        ),
        (
            "direction = [0.0, 0.0, 1.0]\nirradiance = [-1.0, 1.0, 1.0]",
            "negative",
        ),
        (
            "direction = [0.0, 0.0, 1.0]\npower = [1.0, 1.0, 1.0]",
            "direction and irradiance",
        ),
        (
            "position = [0.0, 0.0, 1.0]\nirradiance = [1.0, 1.0, 1.0]",
            "direction and irradiance",
        ),
        (
            "direction = [0.0, 0.0, 1.0]\nirradiance = [1.0, 1.0, 1.0]\nspot_half_angle = 0.5",
            "direction and irradiance",
        ),
    ] {
        let e = write(&format!("[[lights]]\n{bad}\n"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("m.toml") && e.contains("lights[0]") && e.contains(needle),
            "{bad}: {e}"
        );
    }
}

#[test]
fn the_headlight_lights_a_white_surface_at_the_scene_centre_to_radiance_one() {
    let mut scene = quad(1.0);
    let eye = Vec3::new(0.0, 0.0, 7.0);
    scene.lights = vec![Light::headlight(eye, scene.bounds().center())];
    let cam = Camera::new(eye, Vec3::ZERO, Vec3::Y, 30.0);
    for (engine, l) in centre_on_every_engine(&scene, &cam) {
        assert!((l - 1.0).abs() < 1e-5, "{engine}: {l}");
    }
    // Through the CLI: a file without lights gets it, with a notice; --no-default-light not.
    let tmp = common::TempDir::new("headlight");
    let gltf = tmp.path("q.gltf");
    let (q, qi) = (common::QUAD, common::QUAD_INDICES);
    std::fs::write(
        &gltf,
        common::gltf_json(&q, Some(&qi), json!([{"mesh": 0}]), &[0], json!({})),
    )
    .unwrap();
    let run = |extra: &[&str]| {
        let out = tmp.path("q.exr");
        let o = Command::new(env!("CARGO_BIN_EXE_eyerays"))
            .args(["render", gltf.to_str().unwrap(), "--size", "9x9"])
            .args([
                "--eye", "0,0,4", "--target", "0,0,0", "--up", "0,1,0", "--vfov", "30",
            ])
            .arg("-o")
            .arg(&out)
            .args(extra)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let stderr = String::from_utf8_lossy(&o.stderr).into_owned();
        (RadianceImage::read(&out).unwrap(), stderr)
    };
    let (lit, notice) = run(&[]);
    assert!(
        notice.contains("notice: the scene has no lights"),
        "{notice}"
    );
    // The default material is white (k = 1) and the quad's centre is the bounds' centre.
    let c = lit.get(4, 4).x;
    assert!((c - 1.0).abs() < 1e-5, "{c}");
    let (dark, quiet) = run(&["--no-default-light"]);
    assert!(!quiet.contains("notice"), "{quiet}");
    assert!(dark.pixels.iter().all(|p| *p == Vec3::ZERO));
}

#[test]
fn tone_curves_and_exposure_have_their_published_values() {
    assert_eq!(ToneMap::Clamp.apply(0.25), 0.25);
    assert_eq!(ToneMap::Clamp.apply(7.0), 1.0);
    assert_eq!(ToneMap::Reinhard.apply(1.0), 0.5);
    assert_eq!(ToneMap::Reinhard.apply(3.0), 0.75);
    // Narkowicz 2015 at 1: 2.54 / 3.16.
    assert!((ToneMap::AcesFitted.apply(1.0) - 2.54 / 3.16).abs() < 1e-6);
    assert_eq!(ToneMap::AcesFitted.apply(0.0), 0.0);
    assert_eq!(ToneMap::AcesFitted.apply(1e6), 1.0);
    for t in [ToneMap::Clamp, ToneMap::Reinhard, ToneMap::AcesFitted] {
        assert_eq!(t.apply(f32::NAN), 0.0, "{t:?}");
        assert_eq!(t.apply(-1.0), 0.0, "{t:?}");
        assert_eq!(t.apply(f32::INFINITY), 1.0, "{t:?}");
        // Monotone on a grid.
        let v: Vec<f32> = (0..200).map(|i| t.apply(i as f32 * 0.05)).collect();
        assert!(v.windows(2).all(|w| w[0] <= w[1]), "{t:?}");
    }
    // The default is the plain clamped sRGB encoding; +1 EV doubles the radiance.
    let d = Display::default();
    let up = Display {
        exposure: 1.0,
        tonemap: ToneMap::Clamp,
    };
    for c in [0.0f32, 0.01, 0.2, 0.45, 0.5, 1.0, 3.0] {
        let srgb = eyerays::image::linear_to_srgb(c);
        assert_eq!(d.encode(c), (srgb * 255.0 + 0.5) as u8, "{c}");
        assert_eq!(up.encode(c * 0.5), d.encode(c), "{c}");
    }
}

#[test]
fn exposure_and_tonemap_shape_the_png_and_leave_the_exr_linear() {
    let tmp = common::TempDir::new("tonemap");
    let render = |name: &str, extra: &[&str]| {
        let out = tmp.path(name);
        let o = Command::new(env!("CARGO_BIN_EXE_eyerays"))
            .args(["render", "--size", "24x16", "-o"])
            .arg(&out)
            .args(extra)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        out
    };
    let exr = RadianceImage::read(&render(
        "a.exr",
        &["--exposure", "-1.5", "--tonemap", "aces"],
    ))
    .unwrap();
    let plain = RadianceImage::read(&render("b.exr", &[])).unwrap();
    assert!(
        exr == plain,
        "EXR is linear and unscaled whatever the display"
    );
    let png = image::open(render(
        "c.png",
        &["--exposure", "-1.5", "--tonemap", "aces"],
    ))
    .unwrap()
    .to_rgb8();
    let display = Display {
        exposure: -1.5,
        tonemap: ToneMap::AcesFitted,
    };
    let expected = plain.to_srgb8_with(&display);
    assert_eq!(png.as_raw(), &expected);
    // The Cornell box clips under the default display and not under ACES at −1.5 EV.
    let clipped = plain.to_srgb8().iter().filter(|&&c| c == 255).count();
    assert!(clipped > 0 && !expected.contains(&255), "{clipped}");
}

#[test]
fn orthographic_rays_follow_the_convention() {
    let cam = Camera::orthographic(
        Vec3::new(1.0, 2.0, 3.0),
        Vec3::new(1.0, 2.0, 0.0),
        Vec3::Y,
        2.0,
    );
    let f = cam.frame(4, 2);
    // Top-left pixel centre: u = (2·½/4 − 1)·h·(W/H) = −3, v = (1 − 2·½/2)·h = 1.
    let r = f.ray(0, 0);
    assert_eq!(r.origin, Vec3::new(-2.0, 3.0, 3.0));
    assert_eq!(r.dir, Vec3::new(0.0, 0.0, -1.0));
    // Bottom-right: u = 3, v = −1; every ray is parallel.
    let r = f.ray(3, 1);
    assert_eq!(r.origin, Vec3::new(4.0, 1.0, 3.0));
    assert_eq!(r.dir, Vec3::new(0.0, 0.0, -1.0));
    assert!(Camera::orthographic(Vec3::Z, Vec3::ZERO, Vec3::Y, 0.0)
        .validate()
        .is_err());
}

/// A 2 × 2 quad under an orthographic view 4 units high covers exactly the middle 4 × 4 pixels
/// of an 8 × 8 image, lit evenly by a directional light, on every engine.
#[test]
fn orthographic_renders_cover_exactly_their_pixels_on_every_engine() {
    let (a, b, c, d) = (
        Vec3::new(-1.0, -1.0, 0.0),
        Vec3::new(1.0, -1.0, 0.0),
        Vec3::new(1.0, 1.0, 0.0),
        Vec3::new(-1.0, 1.0, 0.0),
    );
    let mut scene = common::scene_from(&[[a, b, c], [a, c, d]]);
    scene.lights = vec![Light::directional(-Vec3::Z, Vec3::splat(2.0))];
    let cam = Camera::orthographic(Vec3::new(0.0, 0.0, 5.0), Vec3::ZERO, Vec3::Y, 2.0);
    let expected = (2.0 / std::f32::consts::PI) * 1.0;
    let check = |name: &str, img: &RadianceImage| {
        for y in 0..8 {
            for x in 0..8 {
                let inside = (2..6).contains(&x) && (2..6).contains(&y);
                let l = img.get(x, y).x;
                if inside {
                    assert!((l - expected).abs() < 1e-6, "{name} ({x}, {y}): {l}");
                } else {
                    assert_eq!(l, 0.0, "{name} ({x}, {y})");
                }
            }
        }
    };
    let geom = PackedScene::new(&scene, BvhPreset::Fast);
    let mut cpu = RayTracer::new();
    cpu.set_geometry(geom.clone());
    let mut gpu = common::gpu();
    gpu.set_scene(&geom).unwrap();
    for accel in [Accel::Array, Accel::Bvh] {
        let s = RenderSettings::new(8, 8, 2, accel);
        check("cpu", &cpu.render(&s, &cam, None).unwrap());
        check("vulkan", &gpu.render(&s, &cam).unwrap().image);
    }
    check(
        "reference",
        &eyerays::reference::render(&geom, &cam, 8, 8, 1, 1).image,
    );
    // glTF orthographic cameras load with ymag as the half-height; --ortho sets one.
    let tmp = common::TempDir::new("ortho");
    let gltf = tmp.path("o.gltf");
    let nodes = json!([{"mesh": 0}, {"translation": [0.0, 0.0, 5.0], "camera": 0}]);
    let extra = json!({"cameras": [{"type": "orthographic", "orthographic": {"xmag": 3.0, "ymag": 2.0, "znear": 0.1, "zfar": 100.0}}]});
    let (q, qi) = (common::QUAD, common::QUAD_INDICES);
    std::fs::write(
        &gltf,
        common::gltf_json(&q, Some(&qi), nodes, &[0, 1], extra),
    )
    .unwrap();
    let s = Scene::load(&gltf).unwrap();
    assert!(s.warnings.is_empty(), "{:?}", s.warnings);
    assert_eq!(s.cameras[0].ortho_half_height, Some(2.0));
    let out = tmp.path("o.exr");
    let render = |extra: &[&str]| {
        let o = Command::new(env!("CARGO_BIN_EXE_eyerays"))
            .args(["render", gltf.to_str().unwrap(), "--size", "8x8"])
            .args(["--light", "0,0,9,1,1,1"])
            .args(extra)
            .arg("-o")
            .arg(&out)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        RadianceImage::read(&out).unwrap()
    };
    let img = render(&[]);
    let lit = img.pixels.iter().filter(|p| p.x > 0.0).count();
    assert_eq!(lit, 16, "the glTF camera is orthographic");
    let img = render(&["--ortho", "1"]);
    assert!(
        img.pixels.iter().all(|p| p.x > 0.0),
        "--ortho 1: the quad fills the view"
    );
}

#[test]
fn eight_bit_output_is_each_channels_encode_in_order() {
    // An odd size (rows split among threads unevenly) and radiances across every branch of the
    // curves: negative, zero, tiny, above 1, infinite and NaN.
    let (w, h) = (7u32, 5u32);
    let values = [
        -1.0,
        0.0,
        1e-6,
        0.0031,
        0.2,
        0.9,
        1.0,
        3.5,
        f32::INFINITY,
        f32::NAN,
    ];
    let mut img = RadianceImage::new(w, h);
    for (i, p) in img.pixels.iter_mut().enumerate() {
        *p = Vec3::new(
            values[i % values.len()],
            values[(3 * i + 1) % values.len()],
            values[(7 * i + 2) % values.len()],
        );
    }
    for tonemap in [ToneMap::Clamp, ToneMap::Reinhard, ToneMap::AcesFitted] {
        for exposure in [0.0, 1.5, -2.25] {
            let display = Display { exposure, tonemap };
            let want: Vec<u8> = img
                .pixels
                .iter()
                .flat_map(|p| p.to_array())
                .map(|c| display.encode(c))
                .collect();
            assert_eq!(
                img.to_srgb8_with(&display),
                want,
                "{tonemap:?}, exposure {exposure}"
            );
        }
    }
}
