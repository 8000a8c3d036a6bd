//! Scene loading: the shared models' triangle counts, node transforms, instancing, manifests.

use crate::common;

use eyerays::scene::{LightKind, Scene};
use glam::Vec3;
use serde_json::json;

#[test]
fn shared_models_have_the_published_triangle_counts() {
    let d = common::shared_scenes();
    for (file, tris) in [
        ("BoxTextured/glTF/BoxTextured.gltf", 12),
        ("BoxTextured/glTF-Binary/BoxTextured.glb", 12),
        ("BoxTextured/glTF-Embedded/BoxTextured.gltf", 12),
        ("Duck/glTF/Duck.gltf", 4212),
        ("Duck/glTF-Binary/Duck.glb", 4212),
        ("DamagedHelmet/glTF/DamagedHelmet.gltf", 15452),
        ("sponza-dabrovic/sponza.gltf", 66450),
        ("sponza-crytek-capsaicin/Sponza.gltf", 262087),
    ] {
        let s = Scene::load(&d.join(file)).unwrap_or_else(|e| panic!("{file}: {e}"));
        assert_eq!(s.triangles.len(), tris, "{file}");
        assert!(s
            .triangles
            .iter()
            .all(|t| t.positions.iter().all(|p| p.is_finite())));
    }
}

#[test]
fn sponza_bounds_match_the_shared_readme() {
    let d = common::shared_scenes();
    let s = Scene::load(&d.join("sponza-crytek-capsaicin/Sponza.gltf")).unwrap();
    let b = s.bounds();
    let (min, max) = (
        Vec3::new(-26.8448, 2.2819, -16.4778),
        Vec3::new(24.1774, 23.6169, 14.8997),
    );
    assert!(
        (b.min - min).abs().max_element() < 1e-3 && (b.max - max).abs().max_element() < 1e-3,
        "{b:?}"
    );
    assert_eq!(s.cameras.len(), 4);
    let s = Scene::load(&d.join("sponza-dabrovic/sponza.gltf")).unwrap();
    let b = s.bounds();
    let (min, max) = (
        Vec3::new(-17.4028, -0.9067, -7.7985),
        Vec3::new(17.4172, 15.6533, 7.8015),
    );
    assert!(
        (b.min - min).abs().max_element() < 1e-3 && (b.max - max).abs().max_element() < 1e-3,
        "{b:?}"
    );
}

const TRI: [[f32; 3]; 3] = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];

#[test]
fn node_transforms_and_instancing_are_applied() {
    // Node 0: translate (10, 0, 0), scale 2, child node 1 rotated 90° about z holding the mesh;
    // node 2 instances the same mesh with a matrix translating by (0, 0, 5).
    let s = std::f32::consts::FRAC_1_SQRT_2;
    let nodes = json!([
        {"translation": [10.0, 0.0, 0.0], "scale": [2.0, 2.0, 2.0], "children": [1]},
        {"rotation": [0.0, 0.0, s, s], "mesh": 0},
        {"matrix": [1,0,0,0, 0,1,0,0, 0,0,1,0, 0,0,5,1], "mesh": 0}
    ]);
    let text = common::gltf_json(&TRI, None, nodes, &[0, 2], json!({}));
    let tmp = common::TempDir::new("xform");
    let path = tmp.path("t.gltf");
    std::fs::write(&path, text).unwrap();
    let scene = Scene::load(&path).unwrap();
    assert_eq!(scene.triangles.len(), 2, "the mesh is instanced twice");
    let a = scene.triangles[0].positions;
    // (1,0,0) rotated to (0,1,0), scaled by 2, translated by 10 in x.
    let close = |p: Vec3, q: Vec3| (p - q).length() < 1e-5;
    assert!(close(a[0], Vec3::new(10.0, 0.0, 0.0)));
    assert!(close(a[1], Vec3::new(10.0, 2.0, 0.0)), "{:?}", a[1]);
    assert!(close(a[2], Vec3::new(8.0, 0.0, 0.0)), "{:?}", a[2]);
    // Geometric normal (no NORMAL attribute) stays +z under the rotation.
    assert!(close(scene.triangles[0].normals[0], Vec3::Z));
    let b = scene.triangles[1].positions;
    assert!(close(b[1], Vec3::new(1.0, 0.0, 5.0)));
}

#[test]
fn strips_fans_and_lines() {
    let quad = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [1.0, 1.0, 0.0],
    ];
    let tmp = common::TempDir::new("modes");
    for (mode, expect) in [(5, 2), (6, 2)] {
        let mut text: serde_json::Value = serde_json::from_str(&common::gltf_json(
            &quad,
            None,
            json!([{"mesh": 0}]),
            &[0],
            json!({}),
        ))
        .unwrap();
        text["meshes"][0]["primitives"][0]["mode"] = mode.into();
        let p = tmp.path(&format!("m{mode}.gltf"));
        std::fs::write(&p, text.to_string()).unwrap();
        let s = Scene::load(&p).unwrap();
        assert_eq!(s.triangles.len(), expect, "mode {mode}");
    }
    // Lines only: skipped, and a scene with nothing to render is an error naming the scene.
    let mut v: serde_json::Value = serde_json::from_str(&common::gltf_json(
        &quad,
        None,
        json!([{"mesh": 0}]),
        &[0],
        json!({}),
    ))
    .unwrap();
    v["meshes"][0]["primitives"][0]["mode"] = 1.into();
    let p = tmp.path("lines.gltf");
    std::fs::write(&p, v.to_string()).unwrap();
    let e = Scene::load(&p).unwrap_err().to_string();
    assert!(
        e.contains("scenes[0]") && e.contains("no triangles") && e.contains("1 primitive"),
        "{e}"
    );
}

#[test]
fn lights_and_cameras_from_gltf() {
    let nodes = json!([
        {"mesh": 0},
        {"translation": [0.0, 3.0, 0.0], "extensions": {"KHR_lights_punctual": {"light": 0}}},
        {"translation": [1.0, 2.0, 3.0], "camera": 0}
    ]);
    let extra = json!({
        "extensionsUsed": ["KHR_lights_punctual"],
        "extensions": {"KHR_lights_punctual": {"lights": [
            {"type": "spot", "color": [1.0, 0.5, 0.25], "intensity": 2.0, "spot": {"innerConeAngle": 0.2, "outerConeAngle": 0.5}}
        ]}},
        "cameras": [{"type": "perspective", "perspective": {"yfov": 0.8, "znear": 0.1}}]
    });
    let text = common::gltf_json(&TRI, None, nodes, &[0, 1, 2], extra);
    let tmp = common::TempDir::new("lights");
    let p = tmp.path("l.gltf");
    std::fs::write(&p, text).unwrap();
    let s = Scene::load(&p).unwrap();
    assert_eq!(s.lights.len(), 1);
    let l = s.lights[0];
    let four_pi = 4.0 * std::f32::consts::PI;
    assert!(
        (l.power - Vec3::new(2.0, 1.0, 0.5) * four_pi).length() < 1e-5,
        "Φ = 4π·I·colour"
    );
    assert_eq!(l.position, Vec3::new(0.0, 3.0, 0.0));
    match l.kind {
        LightKind::SmoothSpot {
            direction,
            inner,
            outer,
        } => {
            assert!((direction - Vec3::NEG_Z).length() < 1e-6);
            assert_eq!((inner, outer), (0.2, 0.5));
        }
        k => panic!("{k:?}"),
    }
    let c = s.camera(None).unwrap();
    assert_eq!(c.eye, Vec3::new(1.0, 2.0, 3.0));
    assert!((c.target - Vec3::new(1.0, 2.0, 2.0)).length() < 1e-6);
    assert_eq!(c.vfov, 0.8);
    assert!(s.camera(Some(1)).is_err());
}

#[test]
fn manifests_set_camera_lights_and_background() {
    let s = common::load_repo_scene("scenes/crytek-sponza.toml");
    assert_eq!(s.triangles.len(), 262087);
    let c = s.camera(None).unwrap();
    assert_eq!(c.eye, Vec3::new(15.0, 5.0, -0.8));
    assert_eq!(c.target, Vec3::new(-20.0, 7.0, -0.8));
    assert!((c.vfov - 60f32.to_radians()).abs() < 1e-7);
    assert_eq!(s.lights.len(), 1);
    assert_eq!(s.lights[0].position, Vec3::new(15.0, 30.0, -5.5));
    assert_eq!(s.lights[0].power, Vec3::splat(10000.0));
    match s.lights[0].kind {
        LightKind::HardSpot {
            direction,
            half_angle,
        } => {
            assert_eq!(half_angle, 0.6);
            assert!(
                (direction - (Vec3::new(-7.0, 0.0, 0.0) - Vec3::new(15.0, 30.0, -5.5)).normalize())
                    .length()
                    < 1e-6
            );
        }
        k => panic!("{k:?}"),
    }
}

#[test]
fn default_scene_is_the_cornell_box() {
    let s = Scene::cornell_box();
    assert_eq!(s.triangles.len(), 30);
    assert_eq!(s.lights.len(), 1);
    assert_eq!(s.cameras.len(), 1);
    let c = s.cameras[0];
    assert!((c.eye - Vec3::new(0.278, 0.273, -0.8)).length() < 1e-6);
    assert!(
        (c.target - c.eye - Vec3::Z).length() < 1e-6,
        "looks along +z"
    );
}

#[test]
fn a_singular_transform_gives_finite_normals() {
    // Scale z to 0: the inverse transpose of the node matrix does not exist; the loader falls
    // back to the geometric normal instead of writing NaN.
    let mut v: serde_json::Value = serde_json::from_str(&common::gltf_json(
        &TRI,
        None,
        json!([{"mesh": 0, "scale": [1.0, 1.0, 0.0]}]),
        &[0],
        json!({}),
    ))
    .unwrap();
    // NORMAL (0, 0, 1) for every vertex: reuse a view of three +z unit vectors.
    use base64::Engine as _;
    let normals: Vec<u8> = [[0f32, 0.0, 1.0]; 3]
        .iter()
        .flatten()
        .flat_map(|f| f.to_le_bytes())
        .collect();
    v["buffers"].as_array_mut().unwrap().push(json!({"byteLength": normals.len(),
        "uri": format!("data:application/octet-stream;base64,{}", base64::engine::general_purpose::STANDARD.encode(&normals))}));
    v["bufferViews"]
        .as_array_mut()
        .unwrap()
        .push(json!({"buffer": 1, "byteLength": normals.len()}));
    let view = v["bufferViews"].as_array().unwrap().len() - 1;
    v["accessors"]
        .as_array_mut()
        .unwrap()
        .push(json!({"bufferView": view, "componentType": 5126, "count": 3, "type": "VEC3"}));
    let acc = v["accessors"].as_array().unwrap().len() - 1;
    v["meshes"][0]["primitives"][0]["attributes"]["NORMAL"] = acc.into();
    let tmp = common::TempDir::new("singular");
    let p = tmp.path("s.gltf");
    std::fs::write(&p, v.to_string()).unwrap();
    let s = Scene::load(&p).unwrap();
    for n in s.triangles[0].normals {
        assert!(n.is_finite() && (n.length() - 1.0).abs() < 1e-6, "{n}");
        assert!(
            (n.z.abs() - 1.0).abs() < 1e-6,
            "the geometric normal of the flattened triangle: {n}"
        );
    }
}
