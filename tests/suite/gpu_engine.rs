//! The Vulkan engine on lavapipe, checked against the CPU engine. These tests fail (never skip)
//! without a Vulkan device: CI installs lavapipe.

use crate::common;

use std::path::PathBuf;
use std::process::{Command, Output};

use eyerays::accel::bvh::{BvhBuild, BvhPreset};
use eyerays::camera::Camera;
use eyerays::cpu::RayTracer;
use eyerays::gpu::{DeviceSelector, GpuEngine, GpuOptions, GpuRender};
use eyerays::image::RadianceImage;
use eyerays::packed::PackedScene;
use eyerays::scene::{Light, Scene};
use eyerays::settings::{Accel, RenderSettings};
use glam::Vec3;

/// Relative RMSE of radiance over all channels.
fn rel_rmse(a: &RadianceImage, b: &RadianceImage) -> f64 {
    eyerays::metrics::compare(a, None, b).rel_rmse
}

/// Writes |gpu − cpu| scaled to [0, 1] for a failing comparison.
fn write_diff(name: &str, a: &RadianceImage, b: &RadianceImage) -> String {
    let max = a
        .pixels
        .iter()
        .zip(&b.pixels)
        .map(|(p, q)| (*p - *q).abs().max_element())
        .fold(0.0f32, f32::max);
    let diff = RadianceImage {
        width: a.width,
        height: a.height,
        pixels: a
            .pixels
            .iter()
            .zip(&b.pixels)
            .map(|(p, q)| (*p - *q).abs() / max.max(1e-30))
            .collect(),
    };
    let path = common::repo().join(format!("target/diff-{name}.png"));
    diff.save(&path).unwrap();
    path.display().to_string()
}

/// GPU vs CPU, Array and Bvh, with both edge-function fallbacks (f64 as lavapipe has it, and
/// the f32 path of devices without shaderFloat64); returns the f64 path's renders (Array first).
fn parity(name: &str, scene: &Scene, w: u32, h: u32) -> Vec<GpuRender> {
    let mut renders = Vec::new();
    for (edges, mut gpu) in common::gpus_f64_and_f32() {
        renders.push(parity_on(
            &format!("{name} ({edges})"),
            scene,
            w,
            h,
            &mut gpu,
        ));
    }
    renders.swap_remove(0)
}

fn parity_on(name: &str, scene: &Scene, w: u32, h: u32, gpu: &mut GpuEngine) -> Vec<GpuRender> {
    let cam = scene.camera(None).unwrap();
    let geom = PackedScene::new(scene, BvhPreset::Fast);
    gpu.set_scene(&geom).unwrap();
    let mut cpu = RayTracer::new();
    cpu.set_geometry(geom.clone());
    let mut gpu_images = vec![];
    for accel in [Accel::Array, Accel::Bvh] {
        let s = RenderSettings::new(w, h, 2, accel);
        let reference = cpu.render(&s, &cam, None).unwrap();
        let g = gpu.render(&s, &cam).unwrap();
        let ids = eyerays::cpu::hit_ids(&geom, &cam.frame(w, h), accel, 1);
        let same = ids.iter().zip(&g.hit_ids).filter(|(a, b)| a == b).count();
        let frac = same as f64 / ids.len() as f64;
        let err = rel_rmse(&g.image, &reference);
        assert_eq!(g.image.non_finite_count(), 0);
        if frac < 0.9999 || err > 1e-5 {
            let p = write_diff(&format!("{name}-{}", accel.name()), &g.image, &reference);
            panic!("{name} {accel:?}: same triangle in {:.4}% of pixels, relative RMSE {err:e} (diff: {p})", frac * 100.0);
        }
        eprintln!(
            "{name} {accel:?}: same triangle {:.4}%, relative RMSE {err:.3e}",
            frac * 100.0
        );
        gpu_images.push(g);
    }
    // GPU array and GPU BVH agree exactly.
    assert_eq!(
        gpu_images[0].hit_ids, gpu_images[1].hit_ids,
        "{name}: GPU array vs BVH hits"
    );
    assert!(
        gpu_images[0].image == gpu_images[1].image,
        "{name}: GPU array vs BVH radiance"
    );
    gpu_images
}

#[test]
fn gpu_matches_cpu_on_the_cornell_box() {
    parity("cornell", &Scene::cornell_box(), 160, 100);
}

#[test]
fn gpu_matches_cpu_at_odd_sizes_with_partial_packets() {
    // 4×2 pixel packets per invocation (untextured): sizes off the packet grid leave packets
    // with rays outside the image.
    for (w, h) in [(1, 1), (3, 5), (37, 23)] {
        parity(&format!("cornell-{w}x{h}"), &Scene::cornell_box(), w, h);
    }
}

#[test]
fn gpu_matches_cpu_on_dabrovic_sponza() {
    let scene = common::load_repo_scene("scenes/sponza.toml");
    let renders = parity("sponza", &scene, 64, 32);
    // The array loop's work budget splits this image into tiles (one submission each), so tile
    // edges are covered too.
    assert!(
        renders[0].submissions > 1,
        "{} submissions",
        renders[0].submissions
    );
}

/// The GPU BVH walk against the GPU's exhaustive loop for every build preset and leaf size, on a random
/// triangle soup (small overlapping triangles, so leaves of two node visits are often tested
/// together) and on the Dabrovic Sponza: the same triangle at every pixel and the same image.
#[test]
fn gpu_bvh_matches_the_array_loop_for_every_preset() {
    let mut state = 2024u64;
    let mut rnd = || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 40) as f32 / (1u64 << 24) as f32
    };
    let tris: Vec<[Vec3; 3]> = (0..3000)
        .map(|_| {
            let c = Vec3::new(rnd() * 4.0 - 2.0, rnd() * 4.0 - 2.0, rnd() * 4.0 - 2.0);
            let mut v = || c + Vec3::new(rnd() - 0.5, rnd() - 0.5, rnd() - 0.5) * 0.6;
            [v(), v(), v()]
        })
        .collect();
    let mut soup = common::scene_from(&tris);
    soup.lights = vec![Light::point(Vec3::new(3.0, 4.0, 6.0), Vec3::splat(400.0))];
    let soup_cam = Camera::new(Vec3::new(0.5, 1.0, 7.0), Vec3::ZERO, Vec3::Y, 45.0);
    let sponza = common::load_repo_scene("scenes/sponza.toml");
    let sponza_cam = sponza.camera(None).unwrap();
    let mut gpu = common::gpu();
    for (name, scene, cam, (w, h)) in [
        ("soup", &soup, &soup_cam, (61, 47)),
        ("sponza", &sponza, &sponza_cam, (48, 27)),
    ] {
        let s = RenderSettings::new(w, h, 2, Accel::Array);
        gpu.set_scene(&PackedScene::new(scene, BvhPreset::Fast))
            .unwrap();
        let brute = gpu.render(&s, cam).unwrap();
        let hits = brute.hit_ids.iter().filter(|&&i| i != u32::MAX).count();
        assert!(
            hits > (w * h) as usize / 4,
            "{name}: the view sees the scene"
        );
        // Every preset, and leaf sizes from 1 to 16 (the `--bvh-max-leaf` knob): the same image
        // on both engines.
        let builds = BvhPreset::ALL
            .map(BvhBuild::from)
            .into_iter()
            .chain([1, 2, 8, 16].map(|max_leaf| BvhBuild {
                preset: BvhPreset::Fast,
                max_leaf,
            }));
        let mut cpu = RayTracer::new();
        cpu.set_geometry(PackedScene::new(scene, BvhPreset::Fast));
        let array = cpu.render(&s, cam, None).unwrap();
        for build in builds {
            let geom = PackedScene::new(scene, build);
            gpu.set_scene(&geom).unwrap();
            let r = gpu.render(&s.with_accel(Accel::Bvh), cam).unwrap();
            assert_eq!(r.hit_ids, brute.hit_ids, "{name} {build:?}: hit triangles");
            assert!(r.image == brute.image, "{name} {build:?}: images differ");
            let ids = eyerays::cpu::hit_ids(&geom, &cam.frame(w, h), Accel::Bvh, 1);
            cpu.set_geometry(geom);
            let c = cpu.render(&s.with_accel(Accel::Bvh), cam, None).unwrap();
            assert!(c == array, "{name} {build:?}: CPU BVH vs array");
            assert_eq!(ids, brute.hit_ids, "{name} {build:?}: CPU hit triangles");
        }
    }
}

#[test]
fn pipelines_compile_once_and_only_when_needed() {
    let scene = Scene::cornell_box();
    let geom = PackedScene::new(&scene, BvhPreset::Fast);
    let cam = scene.camera(None).unwrap();
    let mut g = common::gpu();
    assert!(g.prepare(Accel::Bvh).is_err(), "no scene uploaded yet");
    g.set_scene(&geom).unwrap();
    assert!(
        g.prepare(Accel::Bvh).unwrap() > 0.0,
        "the upload compiled nothing"
    );
    assert_eq!(g.prepare(Accel::Bvh).unwrap(), 0.0, "compiled once");
    assert!(
        g.prepare(Accel::Array).unwrap() > 0.0,
        "the BVH one did not bring the array one"
    );
    // A render compiles what it needs by itself.
    let mut g = common::gpu();
    g.set_scene(&geom).unwrap();
    g.render(&RenderSettings::new(8, 8, 1, Accel::Array), &cam)
        .unwrap();
    assert_eq!(
        g.prepare(Accel::Array).unwrap(),
        0.0,
        "the render compiled it"
    );
}

/// The upload with its pipeline compiled beside it renders what the two steps one after the
/// other render, leaves that pipeline compiled, and a refused upload keeps no scene.
#[test]
fn upload_with_its_pipeline_compiled_beside_it_matches_the_two_steps() {
    let scene = Scene::cornell_box();
    let geom = PackedScene::new(&scene, BvhPreset::Fast);
    let cam = scene.camera(None).unwrap();
    let settings = RenderSettings::new(32, 24, 1, Accel::Bvh);
    let mut apart = common::gpu();
    apart.set_scene(&geom).unwrap();
    let expected = apart.render(&settings, &cam).unwrap();
    let mut g = common::gpu();
    let (up, compile) = g.set_scene_prepared(&geom, Accel::Bvh).unwrap();
    assert!(compile > 0.0, "nothing was compiled");
    assert!(up.bytes > 0 && up.upload_seconds > 0.0, "{up:?}");
    assert_eq!(
        g.prepare(Accel::Bvh).unwrap(),
        0.0,
        "compiled with the upload"
    );
    let r = g.render(&settings, &cam).unwrap();
    assert!(r.image == expected.image, "images differ");
    assert_eq!(r.hit_ids, expected.hit_ids);
    let (_, again) = g.set_scene_prepared(&geom, Accel::Bvh).unwrap();
    assert_eq!(again, 0.0, "the kernel keeps its pipelines across scenes");
    // A scene that fails its checks replaces the uploaded one by none.
    let mut bad = geom.clone();
    bad.normal_vectors.pop();
    let err = g
        .set_scene_prepared(&bad, Accel::Bvh)
        .unwrap_err()
        .to_string();
    assert!(err.contains("failed validation"), "{err}");
    let err = g.render(&settings, &cam).unwrap_err().to_string();
    assert!(err.contains("no scene uploaded"), "{err}");
}

#[test]
fn gpu_analytic_triangle() {
    let s = 10.0;
    let mut scene = common::scene_from(&[
        [
            Vec3::new(-s, -s, 0.0),
            Vec3::new(s, -s, 0.0),
            Vec3::new(s, s, 0.0),
        ],
        [
            Vec3::new(-s, -s, 0.0),
            Vec3::new(s, s, 0.0),
            Vec3::new(-s, s, 0.0),
        ],
    ]);
    let (d, power, k) = (2.0f32, 100.0f32, 0.5f32);
    scene.materials[0].base_color = [k, k, k, 1.0];
    scene.lights = vec![Light::point(Vec3::new(0.0, 0.0, d), Vec3::splat(power))];
    let cam = Camera::new(Vec3::new(0.0, 0.0, 6.0), Vec3::ZERO, Vec3::Y, 40.0);
    let mut gpu = common::gpu();
    gpu.set_scene(&PackedScene::new(&scene, BvhPreset::Fast))
        .unwrap();
    let expected = power as f64 / (4.0 * std::f64::consts::PI * (d as f64).powi(2)) * k as f64
        / std::f64::consts::PI;
    for accel in [Accel::Array, Accel::Bvh] {
        let r = gpu
            .render(&RenderSettings::new(3, 3, 1, accel), &cam)
            .unwrap();
        for c in r.image.get(1, 1).to_array() {
            let rel = ((c as f64 - expected) / expected).abs();
            assert!(rel < 1e-5, "{accel:?}: {c} vs {expected}");
        }
        // The quad fills the view: every pixel reports one of its two triangles.
        assert!(
            r.hit_ids.len() == 9 && r.hit_ids.iter().all(|&p| p < 2),
            "{:?}",
            r.hit_ids
        );
    }
}

#[test]
fn array_loop_past_llvmpipes_loop_limit_is_refused_and_the_bvh_renders() {
    // 8 × 65 535 + 1 tiny triangles in a row along x, one per unit: one more than the array
    // loop (eight triangles an iteration) can cover within llvmpipe's loop budget.
    let n = 8 * 65_535 + 1;
    let tris: Vec<[Vec3; 3]> = (0..n)
        .map(|i| {
            let x = i as f32;
            [
                Vec3::new(x, 0.0, 0.0),
                Vec3::new(x + 0.5, 0.0, 0.0),
                Vec3::new(x, 0.5, 0.0),
            ]
        })
        .collect();
    let scene = common::scene_from(&tris);
    let geom = PackedScene::new(&scene, BvhPreset::Fastest);
    let mut gpu = common::gpu();
    gpu.set_scene(&geom).unwrap();
    let cam = Camera::new(
        Vec3::new(0.2, 0.2, 3.0),
        Vec3::new(0.2, 0.2, 0.0),
        Vec3::Y,
        10.0,
    );
    let s = RenderSettings::new(4, 4, 1, Accel::Array);
    let llvmpipe = gpu.device_info().is_llvmpipe();
    match gpu.render(&s, &cam) {
        Err(e) => {
            let e = e.to_string();
            assert!(llvmpipe, "{e}");
            assert!(e.contains("524280") && e.contains("--accel bvh"), "{e}");
        }
        Ok(_) => assert!(!llvmpipe, "llvmpipe ran the array loop over {n} triangles"),
    }
    let r = gpu.render(&s.with_accel(Accel::Bvh), &cam).unwrap();
    let ids = eyerays::cpu::hit_ids(&geom, &cam.frame(4, 4), Accel::Bvh, 1);
    assert_eq!(r.hit_ids, ids);
    assert!(ids.contains(&0), "the view sees triangle 0");
}

#[test]
fn scene_over_the_image_dimension_limit_is_refused_with_the_limit_named() {
    let geom = PackedScene::new(&Scene::cornell_box(), BvhPreset::Fast);
    // The node and triangle images are 4096 texels wide: a 2048 limit cannot hold them.
    let mut gpu = GpuEngine::new(&GpuOptions {
        image_dimension_limit: Some(2048),
        ..common::gpu_options()
    })
    .unwrap();
    let err = gpu.set_scene(&geom).unwrap_err().to_string();
    assert!(
        err.contains("maxImageDimension2D is 2048") && err.contains("node_rows"),
        "{err}"
    );
}

#[test]
fn output_over_the_storage_buffer_limit_is_refused_with_the_limit_named() {
    // The scene's arrays are row images, so a 1 KiB storage-buffer limit still takes the
    // Cornell box; the outputs (16 bytes of radiance a pixel) are storage buffers.
    let geom = PackedScene::new(&Scene::cornell_box(), BvhPreset::Fast);
    let mut gpu = GpuEngine::new(&GpuOptions {
        storage_buffer_limit: Some(1024),
        ..common::gpu_options()
    })
    .unwrap();
    gpu.set_scene(&geom).unwrap();
    let cam = Camera::new(
        Vec3::new(0.0, 1.0, 3.0),
        Vec3::new(0.0, 1.0, 0.0),
        Vec3::Y,
        40.0,
    );
    let err = gpu
        .render(&RenderSettings::new(16, 16, 1, Accel::Bvh), &cam)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("radiance") && err.contains("maxStorageBufferRange") && err.contains("1024"),
        "a 16x16 image needs 4 KiB of output: {err}"
    );
    // The engine is still usable after the refusal, with an image that fits.
    assert!(gpu
        .render(&RenderSettings::new(8, 8, 1, Accel::Bvh), &cam)
        .is_ok());
}

#[test]
fn bad_device_index_or_name_is_a_clear_error() {
    for sel in [
        DeviceSelector::Index(99),
        DeviceSelector::Name("no-such-gpu".into()),
    ] {
        let err = GpuEngine::new(&GpuOptions {
            device: Some(sel),
            ..Default::default()
        })
        .err()
        .expect("must fail")
        .to_string();
        assert!(
            err.contains("device") && err.contains("llvmpipe"),
            "lists the devices: {err}"
        );
    }
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_eyerays"))
        .args([
            "render",
            "--engine",
            "vulkan",
            "--device",
            "7",
            "-o",
            "/nonexistent-dir/x.png",
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(!err.contains("panicked"));
}

/// `eyerays render --engine ENGINE --size 8x8 -o DIR/o.png` with `env` set.
fn render_8x8(tmp: &common::TempDir, engine: &str, env: &[(&str, PathBuf)]) -> Output {
    let out = tmp.path("o.png");
    let args = ["render", "--engine", engine, "--size", "8x8", "-o"];
    Command::new(env!("CARGO_BIN_EXE_eyerays"))
        .args(args)
        .arg(out)
        .envs(env.iter().map(|(k, v)| (k, v)))
        .output()
        .unwrap()
}

#[test]
fn no_vulkan_device_falls_back_only_in_auto() {
    // An ICD list naming no driver leaves the loader with no device.
    let tmp = common::TempDir::new("noicd");
    let none = tmp.path("none.json");
    let env = [
        ("VK_ICD_FILENAMES", none.clone()),
        ("VK_DRIVER_FILES", none),
    ];
    let run = |engine: &str| render_8x8(&tmp, engine, &env);
    let o = run("vulkan");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("vulkan") && !err.contains("panicked"), "{err}");
    let o = run("auto");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stderr).contains("rendering on the CPU"));
}

#[test]
fn validation_layer_reports_nothing() {
    // CI installs vulkan-validationlayers; this test then runs the whole path under validation.
    let mut gpu = GpuEngine::new(&GpuOptions {
        validation: true,
        ..common::gpu_options()
    })
    .unwrap_or_else(|e| panic!("validation layer needed (ci/install-deps.sh): {e}"));
    let scene = Scene::cornell_box();
    gpu.set_scene(&PackedScene::new(&scene, BvhPreset::Fast))
        .unwrap();
    for accel in [Accel::Array, Accel::Bvh] {
        gpu.render(
            &RenderSettings::new(40, 24, 1, accel),
            &scene.camera(None).unwrap(),
        )
        .unwrap();
    }
    assert!(gpu.validation_enabled());
    assert_eq!(gpu.validation_messages(), Vec::<String>::new());
}

#[test]
fn no_vulkan_library_is_a_clear_error_and_auto_falls_back() {
    let tmp = common::TempDir::new("nolib");
    let env = [("EYERAYS_VULKAN_LIBRARY", tmp.path("libvulkan-missing.so"))];
    let run = |engine: &str| render_8x8(&tmp, engine, &env);
    let o = run("vulkan");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("no Vulkan library") && err.trim().lines().count() == 1,
        "{err}"
    );
    assert!(!tmp.path("o.png").exists());
    let o = run("auto");
    assert!(o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("rendering on the CPU"));
    let o = Command::new(env!("CARGO_BIN_EXE_eyerays"))
        .args(["devices"])
        .envs(env.iter().map(|(k, v)| (k, v)))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
}

#[test]
fn workgroup_size_changes_nothing_but_speed_and_is_checked_against_the_limit() {
    let scene = Scene::cornell_box();
    let geom = PackedScene::new(&scene, BvhPreset::Fast);
    let cam = scene.camera(None).unwrap();
    let s = RenderSettings::new(50, 30, 1, Accel::Bvh);
    let mut images = vec![];
    for wg in [4u32, 8, 16] {
        let mut g = GpuEngine::new(&GpuOptions {
            workgroup: Some(wg),
            ..common::gpu_options()
        })
        .unwrap();
        g.set_scene(&geom).unwrap();
        images.push(g.render(&s, &cam).unwrap().image);
    }
    assert!(images[0] == images[1] && images[1] == images[2]);
    let err = GpuEngine::new(&GpuOptions {
        workgroup: Some(64),
        ..common::gpu_options()
    })
    .err()
    .unwrap()
    .to_string();
    assert!(err.contains("maxComputeWorkGroupInvocations"), "{err}");
}

/// `relight` swaps lights and background without a new upload or BVH, on both engines: the
/// image equals that of a scene loaded with those lights; a set cancel flag stops a render.
#[test]
fn relight_equals_a_fresh_scene_and_cancel_stops_both_engines() {
    let mut scene = Scene::cornell_box();
    let settings = RenderSettings::new(64, 40, 2, Accel::Bvh);
    let camera = scene.camera(None).unwrap();
    let lights = vec![Light::point(camera.eye, Vec3::splat(40.0))];
    let background = Vec3::new(0.1, 0.2, 0.3);

    let mut rt = RayTracer::new();
    rt.set_scene(&scene);
    let mut gpu = common::gpu();
    gpu.set_scene(rt.geometry().unwrap()).unwrap();
    rt.relight(&lights, background).unwrap();
    gpu.relight(&lights, background).unwrap();
    let cpu_relit = rt.render(&settings, &camera, None).unwrap();
    let gpu_relit = gpu.render(&settings, &camera).unwrap().image;

    scene.lights = lights;
    scene.background = background;
    let mut fresh = RayTracer::new();
    fresh.set_scene(&scene);
    let expected = fresh.render(&settings, &camera, None).unwrap();
    assert_eq!(cpu_relit.pixels, expected.pixels);
    assert!(rel_rmse(&gpu_relit, &expected) < 1e-5);
    assert!(expected.pixels.contains(&background), "some pixels miss");

    let stop = std::sync::atomic::AtomicBool::new(true);
    assert!(matches!(
        rt.render_cancellable(&settings, &camera, &|_| {}, &stop),
        Err(eyerays::Error::Cancelled)
    ));
    assert!(matches!(
        gpu.render_cancellable(&settings, &camera, &stop),
        Err(eyerays::Error::Cancelled)
    ));
}
