//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

use eyerays::scene::Scene;
use glam::Vec3;

/// `../shared/scenes` (or `EYERAYS_SCENE_PATH`'s first entry). Fails loudly when absent: CI
/// must run these tests, never skip them.
pub fn shared_scenes() -> PathBuf {
    let dir = std::env::var_os("EYERAYS_SCENE_PATH")
        .and_then(|v| std::env::split_paths(&v).next())
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/scenes"));
    assert!(
        dir.join("README.md").is_file(),
        "shared scenes not found at {} (set EYERAYS_SCENE_PATH)",
        dir.display()
    );
    dir
}

/// Load options under which manifests find the shared models.
pub fn load_options() -> eyerays::scene::LoadOptions {
    eyerays::scene::LoadOptions {
        scene_path: Some(vec![shared_scenes()]),
        ..Default::default()
    }
}

/// Loads a scene file of the repository (e.g. `scenes/sponza.toml`) with [`load_options`].
pub fn load_repo_scene(relative: &str) -> Scene {
    let p = repo().join(relative);
    Scene::load_with(&p, &load_options()).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// Runs the eyerays binary with `args` and fails the test, printing its stderr, unless it
/// succeeds.
pub fn eyerays_ok<S: AsRef<std::ffi::OsStr>>(args: &[S]) -> std::process::Output {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_eyerays"))
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A scene from raw triangles with one white material and no lights.
pub fn scene_from(tris: &[[Vec3; 3]]) -> Scene {
    Scene::from_triangles(tris)
}

/// The Vulkan engine on the test device: lavapipe unless EYERAYS_TEST_DEVICE names another.
/// Panics (never skips) when there is none: CI installs lavapipe.
pub fn gpu_options() -> eyerays::gpu::GpuOptions {
    let name = std::env::var("EYERAYS_TEST_DEVICE").unwrap_or_else(|_| "llvmpipe".into());
    eyerays::gpu::GpuOptions {
        device: Some(eyerays::gpu::DeviceSelector::Name(name)),
        ..Default::default()
    }
}

pub fn gpu() -> eyerays::gpu::GpuEngine {
    gpu_with(&gpu_options())
}

pub fn gpu_with(options: &eyerays::gpu::GpuOptions) -> eyerays::gpu::GpuEngine {
    eyerays::gpu::GpuEngine::new(options)
        .unwrap_or_else(|e| panic!("the Vulkan tests need lavapipe (run ci/install-deps.sh): {e}"))
}

/// The test device with each kernel variant of the edge-function fallback: shaderFloat64 as the
/// device has it (lavapipe: yes), and the f32 path of devices without it.
pub fn gpus_f64_and_f32() -> [(&'static str, eyerays::gpu::GpuEngine); 2] {
    [
        ("f64 edges", gpu()),
        (
            "f32 edges",
            gpu_with(&eyerays::gpu::GpuOptions {
                no_float64: true,
                ..gpu_options()
            }),
        ),
    ]
}

/// A temporary directory removed on drop.
pub struct TempDir(tempfile::TempDir);

impl TempDir {
    pub fn new(name: &str) -> TempDir {
        TempDir(
            tempfile::Builder::new()
                .prefix(&format!("eyerays-test-{name}-"))
                .tempdir()
                .unwrap(),
        )
    }
    pub fn path(&self, f: &str) -> PathBuf {
        self.0.path().join(f)
    }
    pub fn dir(&self) -> &Path {
        self.0.path()
    }
}

/// A minimal glTF (JSON, `data:` buffer): one mesh of `positions` (and `indices`), with the
/// given `nodes` and root `scene_nodes`. Extra top-level JSON members come from `extra`.
pub fn gltf_json(
    positions: &[[f32; 3]],
    indices: Option<&[u32]>,
    nodes: serde_json::Value,
    scene_nodes: &[usize],
    extra: serde_json::Value,
) -> String {
    use base64::Engine as _;
    let mut blob: Vec<u8> = positions
        .iter()
        .flatten()
        .flat_map(|f| f.to_le_bytes())
        .collect();
    let pos_len = blob.len();
    let mut views = vec![serde_json::json!({"buffer": 0, "byteOffset": 0, "byteLength": pos_len})];
    let mut min = [f32::INFINITY; 3];
    let mut max = [f32::NEG_INFINITY; 3];
    for p in positions.iter().filter(|p| p.iter().all(|c| c.is_finite())) {
        for i in 0..3 {
            min[i] = min[i].min(p[i]);
            max[i] = max[i].max(p[i]);
        }
    }
    let mut accessors = vec![
        serde_json::json!({"bufferView": 0, "componentType": 5126, "count": positions.len(), "type": "VEC3", "min": min, "max": max}),
    ];
    let mut prim = serde_json::json!({"attributes": {"POSITION": 0}});
    if let Some(idx) = indices {
        let off = blob.len();
        blob.extend(idx.iter().flat_map(|i| i.to_le_bytes()));
        views
            .push(serde_json::json!({"buffer": 0, "byteOffset": off, "byteLength": idx.len() * 4}));
        accessors.push(serde_json::json!({"bufferView": 1, "componentType": 5125, "count": idx.len(), "type": "SCALAR"}));
        prim["indices"] = 1.into();
    }
    let uri = format!(
        "data:application/octet-stream;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(&blob)
    );
    let mut root = serde_json::json!({
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": scene_nodes}],
        "nodes": nodes,
        "meshes": [{"primitives": [prim]}],
        "buffers": [{"byteLength": blob.len(), "uri": uri}],
        "bufferViews": views,
        "accessors": accessors,
    });
    if let serde_json::Value::Object(m) = extra {
        for (k, v) in m {
            root[k] = v;
        }
    }
    serde_json::to_string_pretty(&root).unwrap()
}

/// One triangle (0,0,0) (1,0,0) (0,1,0) at node 0, as parsed JSON to edit.
pub fn triangle_gltf() -> serde_json::Value {
    let tri = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
    let text = gltf_json(
        &tri,
        None,
        serde_json::json!([{"mesh": 0}]),
        &[0],
        serde_json::json!({}),
    );
    serde_json::from_str(&text).unwrap()
}

/// The corners of the 2 × 2 quad around the origin in the plane z = 0, and its two triangles.
pub const QUAD: [[f32; 3]; 4] = [
    [-1.0, -1.0, 0.0],
    [1.0, -1.0, 0.0],
    [1.0, 1.0, 0.0],
    [-1.0, 1.0, 0.0],
];
pub const QUAD_INDICES: [u32; 6] = [0, 1, 2, 0, 2, 3];
