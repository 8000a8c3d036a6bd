//! Bad input through the CLI: a one-line error naming the file and element, exit code 1
//! (2 for usage), no panic, no output file.

use crate::common;

use std::path::Path;
use std::process::Command;

use serde_json::json;

fn eyerays(args: &[&str]) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_eyerays"))
        .args(args)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    (out.status.code().unwrap_or(-1), stderr)
}

/// Renders `scene` and expects a clean failure mentioning every `needle`.
fn expect_failure(scene: &Path, needles: &[&str], tmp: &common::TempDir) {
    let out = tmp.path("out.png");
    let (code, err) = eyerays(&[
        "render",
        scene.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--size",
        "8x8",
    ]);
    assert_eq!(code, 1, "{}: {err}", scene.display());
    assert!(
        !err.contains("panicked") && !err.contains("internal error"),
        "{err}"
    );
    assert_eq!(err.trim().lines().count(), 1, "one line: {err}");
    assert!(
        err.contains(&*scene.file_name().unwrap().to_string_lossy()),
        "names the file: {err}"
    );
    for n in needles {
        assert!(err.contains(n), "'{n}' missing from: {err}");
    }
    assert!(!out.exists(), "no output file on failure");
    let leftovers: Vec<_> = std::fs::read_dir(tmp.dir())
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().contains(".tmp-"))
        .collect();
    assert!(leftovers.is_empty(), "no temporary files left");
}

const TRI: [[f32; 3]; 3] = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];

#[test]
fn missing_file() {
    let tmp = common::TempDir::new("missing");
    expect_failure(&tmp.path("nope.gltf"), &["No such file"], &tmp);
}

#[test]
fn not_gltf() {
    let tmp = common::TempDir::new("notgltf");
    let p = tmp.path("junk.gltf");
    std::fs::write(&p, "this is not json").unwrap();
    expect_failure(&p, &["not a readable glTF"], &tmp);
    let p = tmp.path("junk.glb");
    std::fs::write(&p, b"glTX\x02\0\0\0").unwrap();
    expect_failure(&p, &["not a readable glTF"], &tmp);
}

#[test]
fn truncated_glb() {
    let tmp = common::TempDir::new("trunc");
    let src = std::fs::read(common::shared_scenes().join("Duck/glTF-Binary/Duck.glb")).unwrap();
    for keep in [10, src.len() / 2, src.len() - 1] {
        let p = tmp.path("duck.glb");
        std::fs::write(&p, &src[..keep]).unwrap();
        expect_failure(&p, &[], &tmp);
    }
}

#[test]
fn index_out_of_range() {
    let tmp = common::TempDir::new("index");
    let p = tmp.path("idx.gltf");
    let text = common::gltf_json(
        &TRI,
        Some(&[0, 1, 7]),
        json!([{"mesh": 0}]),
        &[0],
        json!({}),
    );
    std::fs::write(&p, text).unwrap();
    expect_failure(&p, &["meshes[0].primitives[0].indices", "index 7"], &tmp);
}

#[test]
fn unsupported_required_extension() {
    let tmp = common::TempDir::new("ext");
    let p = tmp.path("draco.gltf");
    let extra = json!({"extensionsUsed": ["KHR_draco_mesh_compression"], "extensionsRequired": ["KHR_draco_mesh_compression"]});
    std::fs::write(
        &p,
        common::gltf_json(&TRI, None, json!([{"mesh": 0}]), &[0], extra),
    )
    .unwrap();
    expect_failure(
        &p,
        &["extensionsRequired[0]", "KHR_draco_mesh_compression"],
        &tmp,
    );
}

#[test]
fn buffer_shorter_than_declared_and_missing_bin() {
    let tmp = common::TempDir::new("short");
    let mut v: serde_json::Value = serde_json::from_str(&common::gltf_json(
        &TRI,
        None,
        json!([{"mesh": 0}]),
        &[0],
        json!({}),
    ))
    .unwrap();
    v["buffers"][0]["byteLength"] = 1000.into();
    let p = tmp.path("short.gltf");
    std::fs::write(&p, v.to_string()).unwrap();
    expect_failure(&p, &["buffers[0]"], &tmp);
    v["buffers"][0]["uri"] = "missing.bin".into();
    std::fs::write(&p, v.to_string()).unwrap();
    expect_failure(&p, &["buffers[0]", "missing.bin"], &tmp);
}

#[test]
fn cyclic_node_graph() {
    let tmp = common::TempDir::new("cycle");
    let p = tmp.path("cycle.gltf");
    let nodes = json!([{"mesh": 0, "children": [1]}, {"children": [0]}]);
    std::fs::write(&p, common::gltf_json(&TRI, None, nodes, &[0], json!({}))).unwrap();
    expect_failure(&p, &["nodes["], &tmp);
}

#[test]
fn broken_manifests() {
    let tmp = common::TempDir::new("manifest");
    let p = tmp.path("bad.toml");
    std::fs::write(&p, "model = \"x.gltf\"\ncolour = 3\n").unwrap();
    expect_failure(&p, &["unknown field", "colour"], &tmp);
    std::fs::write(
        &p,
        "model = \"x.gltf\"\n[camera]\neye = [1, 2]\ntarget = [0,0,0]\nup=[0,1,0]\nvfov=40\n",
    )
    .unwrap();
    expect_failure(&p, &["line 3"], &tmp);
    std::fs::write(&p, "model = \"nowhere.gltf\"\n").unwrap();
    expect_failure(&p, &["model", "nowhere.gltf"], &tmp);
}

#[test]
fn usage_errors_exit_2() {
    for args in [
        &["render", "--size", "0x5"][..],
        &["render", "--accel", "kd"],
        &["render", "--light", "1,2,3"],
        &["frobnicate"],
    ] {
        let (code, err) = eyerays(args);
        assert_eq!(code, 2, "{args:?}: {err}");
    }
}

#[test]
fn an_existing_output_survives_a_failed_render() {
    let tmp = common::TempDir::new("keep");
    let out = tmp.path("keep.png");
    std::fs::write(&out, b"precious").unwrap();
    let (code, _) = eyerays(&[
        "render",
        tmp.path("nope.gltf").to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 1);
    assert_eq!(std::fs::read(&out).unwrap(), b"precious");
}

#[test]
fn render_and_info_succeed_with_json() {
    let tmp = common::TempDir::new("ok");
    let out = tmp.path("cb.png");
    let o = Command::new(env!("CARGO_BIN_EXE_eyerays"))
        .args([
            "render",
            "-o",
            out.to_str().unwrap(),
            "--size",
            "32x20",
            "--json",
        ])
        .output()
        .unwrap();
    assert!(o.status.success());
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for k in [
        "triangles",
        "width",
        "height",
        "engine",
        "accel",
        "threads",
        "load_seconds",
        "build_seconds",
        "render_seconds",
        "rays_per_second",
    ] {
        assert!(j.get(k).is_some(), "--json lacks {k}");
    }
    assert_eq!(j["triangles"], 30);
    let img = image::open(&out).unwrap();
    assert_eq!((img.width(), img.height()), (32, 20));
    let o = Command::new(env!("CARGO_BIN_EXE_eyerays"))
        .args([
            "info",
            common::repo()
                .join("scenes/cornell-box.gltf")
                .to_str()
                .unwrap(),
            "--json",
        ])
        .output()
        .unwrap();
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(j["triangles"], 30);
    assert_eq!(j["lights"], 1);
}

#[test]
fn accessor_past_its_view_nan_positions_and_zero_triangles() {
    let tmp = common::TempDir::new("more");
    // An accessor claiming more elements than its bufferView holds.
    let mut v: serde_json::Value = serde_json::from_str(&common::gltf_json(
        &TRI,
        None,
        json!([{"mesh": 0}]),
        &[0],
        json!({}),
    ))
    .unwrap();
    v["accessors"][0]["count"] = 4_000_000_000u64.into();
    let p = tmp.path("count.gltf");
    std::fs::write(&p, v.to_string()).unwrap();
    expect_failure(&p, &["accessors[0]"], &tmp);
    // A NaN and an infinite position.
    for bad in [f32::NAN, f32::INFINITY] {
        let tri = [[0.0, 0.0, 0.0], [bad, 0.0, 0.0], [0.0, 1.0, 0.0]];
        let p = tmp.path("nan.gltf");
        std::fs::write(
            &p,
            common::gltf_json(&tri, None, json!([{"mesh": 0}]), &[0], json!({})),
        )
        .unwrap();
        expect_failure(&p, &["accessors[0]", "POSITION 1 is not finite"], &tmp);
    }
    // No triangles at all: a scene whose node has no mesh.
    let p = tmp.path("empty.gltf");
    std::fs::write(
        &p,
        common::gltf_json(&TRI, None, json!([{"name": "nothing"}]), &[0], json!({})),
    )
    .unwrap();
    expect_failure(&p, &["scenes[0]", "no triangles"], &tmp);
}

/// `bench --against-untextured` renders the scene without textures after each textured render
/// and reports the paired ratio; with `--no-textures` it is a usage error.
#[test]
fn bench_against_untextured_pairs_every_render() {
    let scene = concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/texture-showcase.gltf");
    let bench =
        |extra: &[&str]| small_bench(&[&[scene, "--against-untextured", "--json"], extra].concat());
    let o = bench(&[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let records: Vec<serde_json::Value> = String::from_utf8_lossy(&o.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let r = records
        .iter()
        .find(|r| r["ratio"] == "textured_over_untextured_throughput")
        .unwrap_or_else(|| panic!("no textured / untextured ratio: {records:?}"));
    assert_eq!(
        (r["threads"].as_u64(), r["pairs"].as_u64()),
        (Some(1), Some(3)),
        "{r}"
    );
    let (lo, med, hi) = (
        r["min"].as_f64().unwrap(),
        r["median"].as_f64().unwrap(),
        r["max"].as_f64().unwrap(),
    );
    assert!(0.0 < lo && lo <= med && med <= hi && hi.is_finite(), "{r}");
    let o = bench(&["--no-textures"]);
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// `eyerays bench` at 16×10 on one thread, 3 repeats and no warm-up, with `extra` arguments.
fn small_bench(extra: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_eyerays"))
        .args([
            "bench",
            "--size",
            "16x10",
            "--repeats",
            "3",
            "--warmup",
            "0",
        ])
        .args(["--threads", "1"])
        .args(extra)
        .output()
        .unwrap()
}

/// `bench --build-repeats N` times N builds whatever `--repeats` is (default: as many), and
/// refuses 0 naming the flag.
#[test]
fn bench_build_repeats_sets_the_timed_builds() {
    for (extra, want) in [
        (&[][..], "median of 3)"),
        (&["--build-repeats", "1"][..], "median of 1)"),
    ] {
        let o = small_bench(extra);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let out = String::from_utf8_lossy(&o.stdout);
        assert!(out.contains(want), "{extra:?}: {out}");
    }
    let o = small_bench(&["--build-repeats", "0"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("--build-repeats"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// `bench --json` and `devices --json` follow the documented schema (README, "JSON output").
#[test]
fn bench_and_devices_json_follow_the_schema() {
    let o = Command::new(env!("CARGO_BIN_EXE_eyerays"))
        .args([
            "bench",
            "--size",
            "16x10",
            "--repeats",
            "2",
            "--warmup",
            "0",
        ])
        .args([
            "--threads",
            "1,2",
            "--engine",
            "cpu,vulkan",
            "--device",
            "llvmpipe",
            "--json",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let records: Vec<serde_json::Value> = String::from_utf8_lossy(&o.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let runs: Vec<_> = records.iter().filter(|r| r["record"] == "run").collect();
    let ratios: Vec<_> = records.iter().filter(|r| r["record"] == "ratio").collect();
    assert_eq!(runs.len(), 3, "cpu × 2 thread counts + vulkan: {records:?}");
    for r in &runs {
        for k in [
            "scene",
            "triangles",
            "width",
            "height",
            "spp",
            "engine",
            "accel",
            "threads",
            "device",
            "load_seconds",
            "decode_seconds",
            "mip_seconds",
            "build_seconds",
            "encode_seconds",
            "rays_per_second",
        ] {
            assert!(r.get(k).is_some(), "run lacks {k}: {r}");
        }
        assert!(r["encode_seconds"].as_f64().unwrap() > 0.0, "{r}");
        assert_eq!(r["check"]["ok"], true, "{r}");
        let t = &r["render_seconds"];
        assert!(
            t["min"].as_f64().unwrap() <= t["median"].as_f64().unwrap(),
            "{r}"
        );
    }
    let kinds: Vec<&str> = ratios
        .iter()
        .map(|r| r["ratio"].as_str().unwrap())
        .collect();
    assert!(
        kinds.contains(&"speedup_over_1_thread") && kinds.contains(&"vulkan_over_cpu_throughput"),
        "{kinds:?}"
    );
    let o = Command::new(env!("CARGO_BIN_EXE_eyerays"))
        .args(["devices", "--json"])
        .output()
        .unwrap();
    assert!(o.status.success());
    let devices: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let lvp = devices
        .as_array()
        .unwrap()
        .iter()
        .find(|d| d["name"].as_str().unwrap().contains("llvmpipe"))
        .expect("lavapipe is listed");
    assert_eq!(lvp["driver_id"], 13, "VK_DRIVER_ID_MESA_LLVMPIPE");
    assert!(lvp["max_image_dimension_2d"].as_u64().unwrap() >= 4096);
}
