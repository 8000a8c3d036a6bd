//! The f64 reference and stratified sampling: the BVH-culled reference equals the exhaustive
//! f64 loop, the f32 engines sit within f32 rounding of it, and error against a high-sample
//! reference falls as samples per pixel grow — on both engines.

use crate::common;

use eyerays::accel::bvh::BvhPreset;
use eyerays::cpu::RayTracer;
use eyerays::metrics::compare;
use eyerays::packed::PackedScene;
use eyerays::reference;
use eyerays::scene::Scene;
use eyerays::settings::{Accel, RenderSettings};
use eyerays::texture::TextureFilter;

#[test]
fn bvh_culled_reference_equals_the_exhaustive_f64_loop() {
    let scene = common::load_repo_scene("scenes/sponza.toml");
    let geom = PackedScene::new(&scene, BvhPreset::Fast);
    let cam = scene.camera(None).unwrap();
    let (w, h) = (24u32, 12u32);
    let f = cam.frame(w, h);
    for y in 0..h {
        for x in 0..w {
            let r = f.ray(x, y);
            let (o, d) = (r.origin.as_dvec3(), r.dir.as_dvec3());
            assert_eq!(
                reference::closest_hit(&geom, o, d),
                reference::closest_hit_exhaustive(&geom, o, d),
                "({x},{y})"
            );
        }
    }
}

#[test]
fn engines_are_within_f32_rounding_of_the_reference() {
    // Untextured: f32 rounding of rays and shading, ~3e-6. Textured: bilinear weights come from
    // u·width in f32, and repeated UVs reach u·width ≈ 4000 (ulp 2.4e-4), ~2e-5.
    let sponza = common::load_repo_scene("scenes/sponza.toml");
    for (name, scene, bound) in [
        ("cornell", Scene::cornell_box(), 1e-5),
        ("dabrovic", sponza, 1e-4),
    ] {
        // The reference reads textures at full resolution (level 0): so does the f32 engine here.
        let geom = PackedScene::new_filtered(&scene, BvhPreset::Fast, TextureFilter::Bilinear);
        let cam = scene.camera(None).unwrap();
        let (w, h) = (64u32, 40u32);
        let r = reference::render(&geom, &cam, w, h, 1, 2);
        let mut cpu = RayTracer::new();
        cpu.set_geometry(geom.clone());
        let img = cpu
            .render(&RenderSettings::new(w, h, 2, Accel::Bvh), &cam, None)
            .unwrap();
        let ids = eyerays::cpu::hit_ids(&geom, &cam.frame(w, h), Accel::Bvh, 1);
        let e = compare(&img, Some((&ids, &r.hit_ids)), &r.image);
        eprintln!("{name}: cpu vs f64 reference {e:?}");
        assert_eq!(e.non_finite, 0);
        assert!(
            e.rel_rmse < bound && e.hit_mismatch < 0.002,
            "{name}: {e:?}"
        );
    }
}

#[test]
fn stratified_samples_agree_across_engines_and_converge() {
    let scene = Scene::cornell_box();
    let geom = PackedScene::new(&scene, BvhPreset::Fast);
    let cam = scene.camera(None).unwrap();
    let (w, h) = (40u32, 25u32);
    let mut cpu = RayTracer::new();
    cpu.set_geometry(geom.clone());
    let mut g = common::gpu();
    g.set_scene(&geom).unwrap();
    // High-sample f64 reference: 16×16 strata.
    let truth = reference::render(&geom, &cam, w, h, 16, 2).image;
    let mut last = f64::INFINITY;
    for spp in [1u32, 4, 16, 64] {
        let s = RenderSettings::new(w, h, 2, Accel::Bvh).with_spp(spp);
        let a = cpu.render(&s, &cam, None).unwrap();
        // Array and BVH (packets) give identical images at every sample count.
        assert!(
            a == cpu.render(&s.with_accel(Accel::Array), &cam, None).unwrap(),
            "spp {spp}"
        );
        let gi = g.render(&s, &cam).unwrap().image;
        let eg = compare(&gi, None, &a);
        assert!(eg.rel_rmse < 1e-5, "spp {spp}: GPU vs CPU {eg:?}");
        let e = compare(&a, None, &truth);
        eprintln!(
            "spp {spp}: relative RMSE against the 256-spp reference {:.3e}",
            e.rel_rmse
        );
        assert!(
            e.rel_rmse < last,
            "error falls with samples: {spp} spp gives {e:?}"
        );
        last = e.rel_rmse;
    }
    assert!(
        RenderSettings::new(8, 8, 1, Accel::Bvh)
            .with_spp(3)
            .validate()
            .is_err(),
        "3 is not a square"
    );
}

#[test]
fn cli_reference_and_diff() {
    let tmp = common::TempDir::new("refcli");
    let run =
        |args: &[&str]| String::from_utf8_lossy(&common::eyerays_ok(args).stdout).into_owned();
    let (f32_exr, f64_exr) = (tmp.path("a.exr"), tmp.path("b.exr"));
    run(&["render", "--size", "40x25", "-o", f32_exr.to_str().unwrap()]);
    run(&[
        "render",
        "--size",
        "40x25",
        "--reference",
        "-o",
        f64_exr.to_str().unwrap(),
    ]);
    let out = run(&[
        "diff",
        f32_exr.to_str().unwrap(),
        f64_exr.to_str().unwrap(),
        "-o",
        tmp.path("d.png").to_str().unwrap(),
    ]);
    let rmse: f64 = out
        .split("relative RMSE ")
        .nth(1)
        .unwrap()
        .split(',')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!(rmse > 0.0 && rmse < 1e-5, "{out}");
    assert!(tmp.path("d.png").exists());
    let same = run(&[
        "diff",
        f32_exr.to_str().unwrap(),
        f32_exr.to_str().unwrap(),
        "--heatmap",
        tmp.path("same.png").to_str().unwrap(),
    ]);
    assert!(
        same.contains("relative RMSE 0.000e0") && same.contains(" 0 of 1000 pixels differ"),
        "{same}"
    );
    // The heatmap: the image's 40 × 25 pixels over a 48-pixel caption panel; equal pixels black,
    // differing ones coloured (viridis has no black).
    run(&[
        "diff",
        f32_exr.to_str().unwrap(),
        f64_exr.to_str().unwrap(),
        "--heatmap",
        tmp.path("map.png").to_str().unwrap(),
    ]);
    let differing: usize = out
        .split(" of 1000 pixels differ")
        .next()
        .unwrap()
        .rsplit(' ')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!(differing > 0, "{out}");
    for (name, coloured) in [("same.png", 0), ("map.png", differing)] {
        let map = image::open(tmp.path(name)).unwrap().to_rgb8();
        assert_eq!(map.dimensions(), (40, 25 + 48), "{name}");
        let n = (0..25)
            .flat_map(|y| (0..40).map(move |x| (x, y)))
            .filter(|&(x, y)| map.get_pixel(x, y).0 != [0, 0, 0])
            .count();
        assert_eq!(n, coloured, "{name}: coloured pixels = differing pixels");
    }
}
