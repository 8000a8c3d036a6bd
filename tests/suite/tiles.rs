//! Regions, tiles and merging: region pixels equal the full render's on both engines, merged
//! tiles equal the full render bit for bit, and merge refuses what is not one whole render.

use crate::common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use eyerays::cpu::RayTracer;
use eyerays::image::RadianceImage;
use eyerays::packed::PackedScene;
use eyerays::scene::Scene;
use eyerays::settings::{Accel, Region, RenderSettings};

fn crop(img: &RadianceImage, r: Region) -> RadianceImage {
    let mut out = RadianceImage::new(r.width(), r.height());
    for y in r.y0..r.y1 {
        for x in r.x0..r.x1 {
            out.pixels[((y - r.y0) * r.width() + x - r.x0) as usize] = img.get(x, y);
        }
    }
    out
}

#[test]
fn region_pixels_equal_the_full_render_on_both_engines() {
    let scene = Scene::cornell_box();
    let cam = scene.camera(None).unwrap();
    let geom = PackedScene::new(&scene, eyerays::accel::bvh::BvhPreset::Fast);
    let mut cpu = RayTracer::new();
    cpu.set_geometry(geom.clone());
    let mut gpu = common::gpu();
    gpu.set_scene(&geom).unwrap();
    // Odd sizes and offsets: regions that cut packets (8×8 on the CPU, 4×2 on the GPU for this untextured scene).
    let (w, h) = (37, 23);
    for accel in [Accel::Bvh, Accel::Array] {
        let s = RenderSettings::new(w, h, 2, accel).with_spp(4);
        let full_cpu = cpu.render(&s, &cam, None).unwrap();
        let full_gpu = gpu.render(&s, &cam).unwrap().image;
        for r in [
            Region {
                x0: 5,
                y0: 3,
                x1: 30,
                y1: 17,
            },
            Region {
                x0: 0,
                y0: 22,
                x1: 37,
                y1: 23,
            },
            Region {
                x0: 36,
                y0: 0,
                x1: 37,
                y1: 23,
            },
            Region::band(2, 3, w, h).unwrap(),
        ] {
            let rs = s.with_region(r);
            assert!(
                cpu.render(&rs, &cam, None).unwrap() == crop(&full_cpu, r),
                "cpu {accel:?} {r}"
            );
            let g = gpu.render(&rs, &cam).unwrap();
            assert!(g.image == crop(&full_gpu, r), "vulkan {accel:?} {r}");
            assert_eq!(g.hit_ids.len() as u64, r.pixel_count());
        }
    }
    // A region outside the frame is a clear error, not a panic.
    let bad = RenderSettings::new(w, h, 1, Accel::Bvh).with_region(Region {
        x0: 30,
        y0: 0,
        x1: 40,
        y1: 5,
    });
    let e = cpu.render(&bad, &cam, None).unwrap_err().to_string();
    assert!(e.contains("region 30,0,40,5") && e.contains("37x23"), "{e}");
    assert!(gpu.render(&bad, &cam).is_err());
}

#[test]
fn bands_cover_the_frame_once() {
    for (n, h) in [(1, 1), (4, 23), (16, 2160), (7, 7)] {
        let mut next = 0;
        for i in 0..n {
            let r = Region::band(i, n, 10, h).unwrap();
            assert_eq!((r.x0, r.x1, r.y0), (0, 10, next), "{i}/{n} of {h}");
            assert!(r.y1 > r.y0);
            next = r.y1;
        }
        assert_eq!(next, h);
    }
    assert!(Region::band(4, 4, 10, 10).is_err());
    assert!(Region::band(0, 11, 10, 10).is_err(), "more bands than rows");
}

fn eyerays(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_eyerays"))
        .args(args)
        .output()
        .unwrap()
}

fn ok(args: &[&str]) -> String {
    String::from_utf8_lossy(&crate::common::eyerays_ok(args).stderr).into_owned()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn merged_tiles_equal_the_full_render_and_bad_sets_are_refused() {
    let tmp = common::TempDir::new("merge");
    let base = ["render", "--size", "48x30", "--spp", "4"];
    let full = tmp.path("full.exr");
    ok(&[&base[..], &["-o", s(&full)]].concat());
    let tile = |i: u32, extra: &[&str]| -> PathBuf {
        let p = tmp.path(&format!("t{i}{}.exr", extra.len()));
        let t = format!("{i}/4");
        ok(&[&base[..], &["--tile", &t, "-o", s(&p)], extra].concat());
        p
    };
    let tiles: Vec<PathBuf> = (0..4).map(|i| tile(i, &[])).collect();
    let merged = tmp.path("merged.exr");
    let names: Vec<&str> = tiles.iter().map(|p| s(p)).collect();
    ok(&[&["merge"], &names[..], &["-o", s(&merged)]].concat());
    let (a, b) = (
        RadianceImage::read(&full).unwrap(),
        RadianceImage::read(&merged).unwrap(),
    );
    assert!(a == b, "merged EXR equals the full render");
    // The tile files are EXR tiles of the frame: data window the band, display window the frame.
    let t = eyerays::tiles::read_exr(&tiles[1]).unwrap();
    assert_eq!(
        (t.frame, t.region),
        ((48, 30), Region::band(1, 4, 48, 30).unwrap())
    );
    assert_eq!(t.identity.0["size"], "48x30");
    // The same frame as PNG, byte for byte.
    let (full_png, merged_png) = (tmp.path("full.png"), tmp.path("merged.png"));
    ok(&[&base[..], &["-o", s(&full_png)]].concat());
    ok(&[&["merge"], &names[..], &["-o", s(&merged_png)]].concat());
    assert_eq!(
        std::fs::read(&full_png).unwrap(),
        std::fs::read(&merged_png).unwrap()
    );

    // Refusals: each names the tile and the problem, exits 1 and writes nothing.
    let other_camera = tile(2, &["--eye", "0.3,0.27,-0.8"]);
    let other_scene = {
        let p = tmp.path("showcase.exr");
        let scene = common::repo().join("scenes/texture-showcase.gltf");
        ok(&[&base[..], &[s(&scene), "--tile", "3/4", "-o", s(&p)]].concat());
        p
    };
    let truncated = tmp.path("truncated.exr");
    let bytes = std::fs::read(&tiles[3]).unwrap();
    std::fs::write(&truncated, &bytes[..bytes.len() / 2]).unwrap();
    let region_overlap = {
        let p = tmp.path("overlap.exr");
        ok(&[&base[..], &["--region", "0,5,48,10", "-o", s(&p)]].concat());
        p
    };
    let cases: Vec<(Vec<&str>, &str, &str)> = vec![
        (vec![names[0], names[1], names[2]], "", "uncovered"),
        (
            vec![names[0], names[1], names[2], names[3], s(&region_overlap)],
            "overlap.exr",
            "overlaps",
        ),
        (
            vec![names[0], names[1], s(&other_camera), names[3]],
            "t22.exr",
            "camera",
        ),
        (
            vec![names[0], names[1], names[2], s(&other_scene)],
            "showcase.exr",
            "scene",
        ),
        (
            vec![names[0], names[1], names[2], s(&truncated)],
            "truncated.exr",
            "EXR",
        ),
    ];
    for (set, who, what) in cases {
        let out = tmp.path("refused.exr");
        let o = eyerays(&[&["merge"], &set[..], &["-o", s(&out)]].concat());
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{set:?}: {err}");
        assert!(err.contains(who) && err.contains(what), "{set:?}: {err}");
        assert!(!err.contains("panicked") && !out.exists(), "{set:?}: {err}");
    }
    // A PNG tile is refused before anything is rendered.
    let o = eyerays(&[&base[..], &["--tile", "0/4", "-o", s(&tmp.path("t.png"))]].concat());
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("EXR tile"));
}

#[test]
fn skip_existing_keeps_finished_tiles_and_renders_the_rest() {
    let tmp = common::TempDir::new("skip");
    let p = tmp.path("t0.exr");
    let args = [
        "render",
        "--size",
        "32x20",
        "--tile",
        "0/2",
        "--skip-existing",
        "-o",
        s(&p),
    ];
    assert!(!ok(&args).contains("skipped"));
    let first = std::fs::read(&p).unwrap();
    assert!(
        ok(&args).contains("skipped"),
        "a complete tile of this render is kept"
    );
    // A tile of another render (other spp) at that path is rendered again.
    ok(&[
        "render",
        "--size",
        "32x20",
        "--tile",
        "0/2",
        "--spp",
        "4",
        "-o",
        s(&p),
    ]);
    assert!(!ok(&args).contains("skipped"));
    assert_eq!(std::fs::read(&p).unwrap(), first);
    // So is a truncated one (a task killed while writing cannot leave one: writes are atomic).
    std::fs::write(&p, &first[..first.len() / 3]).unwrap();
    assert!(!ok(&args).contains("skipped"));
    assert_eq!(std::fs::read(&p).unwrap(), first);
}

#[test]
fn turntable_frames_orbit_the_target() {
    let tmp = common::TempDir::new("turntable");
    let render = |extra: &[&str]| {
        let p = tmp.path("f.exr");
        ok(&[&["render", "--size", "24x16", "-o", s(&p)], extra].concat());
        RadianceImage::read(&p).unwrap()
    };
    let plain = render(&[]);
    assert!(
        render(&["--turntable", "8", "--frame", "0"]) == plain,
        "frame 0 is the camera"
    );
    assert!(render(&["--turntable", "8", "--frame", "3"]) != plain);
    // Frame 2 of 4 is half a turn about the up axis through the target: the Cornell camera's
    // eye (0.278, 0.273, -0.8) looking at z = 0 moves to z = +0.8.
    let o = eyerays(&[
        "render",
        "--size",
        "4x4",
        "--pixel",
        "1,1",
        "--turntable",
        "4",
        "--frame",
        "2",
    ]);
    let out = String::from_utf8_lossy(&o.stdout);
    let line = out.lines().find(|l| l.contains("ray origin")).unwrap();
    let nums: Vec<f32> = line
        .split(|c: char| !(c.is_ascii_digit() || c == '.' || c == '-' || c == 'e'))
        .filter_map(|t| t.parse().ok())
        .collect();
    let eye = glam::Vec3::new(nums[0], nums[1], nums[2]);
    let cam = Scene::cornell_box().camera(None).unwrap();
    let expect = cam.target
        + glam::Vec3::new(
            -(cam.eye.x - cam.target.x),
            cam.eye.y - cam.target.y,
            -(cam.eye.z - cam.target.z),
        );
    assert!((eye - expect).length() < 1e-5, "{eye:?} vs {expect:?}");
    let o = eyerays(&[
        "render",
        "--size",
        "4x4",
        "--turntable",
        "8",
        "--frame",
        "8",
        "-o",
        s(&tmp.path("x.exr")),
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("0 ≤ K < N"));
}
