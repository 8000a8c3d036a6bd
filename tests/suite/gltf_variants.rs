//! glTF files as real tools write them (tests/data, made by `make_test_files.sh` with
//! @gltf-transform/cli): sparse accessors load to exactly the dense data, quantized
//! (KHR_mesh_quantization) and meshopt-compressed (EXT_meshopt_compression) files render like
//! their originals within the quantisation step; and the new paths refuse bad input by name.

use crate::common;

use eyerays::accel::bvh::BvhPreset;
use eyerays::cpu::RayTracer;
use eyerays::packed::PackedScene;
use eyerays::scene::Scene;
use eyerays::settings::{Accel, RenderSettings};
use serde_json::json;

fn data(name: &str) -> std::path::PathBuf {
    common::repo().join("tests/data").join(name)
}

#[test]
fn a_sparse_file_loads_exactly_as_its_dense_original() {
    let dense = Scene::load(&data("fan.gltf")).unwrap();
    let sparse = Scene::load(&data("fan-sparse.gltf")).unwrap();
    let text = std::fs::read_to_string(data("fan-sparse.gltf")).unwrap();
    assert!(
        text.contains("\"sparse\""),
        "the test file has a sparse accessor"
    );
    assert_eq!(dense.triangles.len(), 48);
    assert_eq!(dense.triangles, sparse.triangles);
}

#[test]
fn sparse_values_replace_their_base_view_and_bad_sparse_data_is_refused() {
    // A triangle whose POSITION has a base bufferView (the mesh's three vertices) and a sparse
    // part moving vertex 1 to (2, 0, 0).
    let make = |indices: &[u8], count: usize| {
        let mut v = common::triangle_gltf();
        // A second buffer: the sparse indices (u8), then the values (f32 VEC3).
        use base64::Engine as _;
        let mut blob = indices.to_vec();
        blob.resize(4, 0);
        for _ in indices {
            blob.extend([2.0f32, 0.0, 0.0].iter().flat_map(|f| f.to_le_bytes()));
        }
        let uri = format!(
            "data:application/octet-stream;base64,{}",
            base64::engine::general_purpose::STANDARD.encode(&blob)
        );
        v["buffers"]
            .as_array_mut()
            .unwrap()
            .push(json!({"byteLength": blob.len(), "uri": uri}));
        let views = v["bufferViews"].as_array_mut().unwrap();
        views.push(json!({"buffer": 1, "byteOffset": 0, "byteLength": 4}));
        views.push(json!({"buffer": 1, "byteOffset": 4, "byteLength": blob.len() - 4}));
        let (iv, vv) = (views.len() - 2, views.len() - 1);
        v["accessors"][0]["sparse"] = json!({
            "count": count,
            "indices": {"bufferView": iv, "componentType": 5121},
            "values": {"bufferView": vv},
        });
        v["accessors"][0]["max"] = json!([2.0, 1.0, 0.0]);
        v.to_string()
    };
    let tmp = common::TempDir::new("sparse");
    let p = tmp.path("s.gltf");
    std::fs::write(&p, make(&[1], 1)).unwrap();
    let s = Scene::load(&p).unwrap();
    assert_eq!(
        s.triangles[0].positions.map(|v| v.to_array()),
        [[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 1.0, 0.0]]
    );
    for (indices, count, needle) in [
        (
            &[5u8][..],
            1,
            "index 5 at position 0 is out of range (3 elements)",
        ),
        (&[2, 1][..], 2, "index 1 at position 1 is not greater"),
        (
            &[0, 1, 2, 2][..],
            4,
            "count 4 is larger than the accessor's 3",
        ),
    ] {
        std::fs::write(&p, make(indices, count)).unwrap();
        let e = Scene::load(&p).unwrap_err().to_string();
        assert!(
            e.contains("s.gltf") && e.contains("accessors[0].sparse") && e.contains(needle),
            "{indices:?}: {e}"
        );
    }
}

/// Renders `scene` at 64 × 40 (CPU BVH): the image and each pixel's triangle.
fn render(scene: &Scene) -> (eyerays::image::RadianceImage, Vec<u32>) {
    let cam = scene.camera(None).unwrap();
    let geom = PackedScene::new(scene, BvhPreset::Fast);
    let ids = eyerays::cpu::hit_ids(&geom, &cam.frame(64, 40), Accel::Bvh, 1);
    let mut rt = RayTracer::new();
    rt.set_geometry(geom);
    let img = rt
        .render(&RenderSettings::new(64, 40, 2, Accel::Bvh), &cam, None)
        .unwrap();
    (img, ids)
}

#[test]
fn quantized_files_render_like_their_originals_within_the_step() {
    // (original, transformed file, the bits its normals keep: gltf-transform quantize's 10,
    // meshopt's 8 in an octahedral encoding)
    for (original, quantized, normal_bits) in [
        ("scenes/cornell-box.gltf", "cornell-quantized.gltf", 10),
        (
            "scenes/texture-showcase.gltf",
            "showcase-quantized.gltf",
            10,
        ),
        ("scenes/cornell-box.gltf", "cornell-meshopt.gltf", 8),
    ] {
        let text = std::fs::read_to_string(data(quantized)).unwrap();
        assert!(text.contains("KHR_mesh_quantization") && text.contains("\"normalized\": true"));
        let a = Scene::load(&common::repo().join(original)).unwrap();
        let b = Scene::load(&data(quantized)).unwrap();
        assert_eq!(a.triangles.len(), b.triangles.len(), "{quantized}");
        // gltf-transform's defaults: positions on a grid of 2¹⁴ − 1 steps over the mesh's
        // bounds (undone by the node's scale), normals on one of 2⁹ − 1 steps per unit (10
        // signed bits): every vertex within a step of the original, every normal (renormalised
        // here) within two.
        let extent = a.bounds().diagonal().max_element();
        let normal_step = 1.0 / ((1 << (normal_bits - 1)) - 1) as f32;
        let pos_step = extent / 16383.0;
        let (mut worst_p, mut worst_n) = (0.0f32, 0.0f32);
        for (ta, tb) in a.triangles.iter().zip(&b.triangles) {
            for k in 0..3 {
                worst_p = worst_p.max((ta.positions[k] - tb.positions[k]).abs().max_element());
                worst_n = worst_n.max((ta.normals[k] - tb.normals[k]).abs().max_element());
            }
        }
        assert!(
            worst_p <= pos_step,
            "{quantized}: position off by {worst_p} (step {pos_step})"
        );
        assert!(
            worst_n <= 2.0 * normal_step,
            "{quantized}: normal off by {worst_n}"
        );
        // Images: the same triangle almost everywhere; radiance ∝ cos θ / d², and a normal two
        // steps off moves cos θ by up to two steps, relatively more where cos θ is small (the
        // Cornell box's walls beside its light): four normal steps bound the relative RMS.
        let ((ia, ida), (ib, idb)) = (render(&a), render(&b));
        let same = ida.iter().zip(&idb).filter(|(x, y)| x == y).count();
        assert!(
            same as f64 >= 0.999 * ida.len() as f64,
            "{quantized}: {same} of {}",
            ida.len()
        );
        let e = eyerays::metrics::compare(&ib, Some((&idb, &ida)), &ia);
        assert!(
            e.rel_rmse < 4.0 * normal_step as f64,
            "{quantized}: relative RMSE {}",
            e.rel_rmse
        );
        eprintln!(
            "{quantized}: position off by {worst_p:.2e} (step {pos_step:.2e}), normal {worst_n:.2e}, relative RMSE {:.2e}, same triangle {same}/{}",
            e.rel_rmse,
            ida.len()
        );
    }
}

#[test]
fn integer_attributes_outside_the_quantization_extension_are_refused_by_name() {
    let mut v = common::triangle_gltf();
    // POSITION as u32 (5125): not a type KHR_mesh_quantization allows.
    v["accessors"][0]["componentType"] = 5125.into();
    let tmp = common::TempDir::new("quant");
    let p = tmp.path("q.gltf");
    std::fs::write(&p, v.to_string()).unwrap();
    let e = Scene::load(&p).unwrap_err().to_string();
    assert!(
        e.contains("q.gltf") && e.contains("accessors[0]") && e.contains("POSITION"),
        "{e}"
    );
    // Draco compression (no maintained Rust decoder) is refused by its name when required.
    v["accessors"][0]["componentType"] = 5126.into();
    v["extensionsUsed"] = json!(["KHR_draco_mesh_compression"]);
    v["extensionsRequired"] = json!(["KHR_draco_mesh_compression"]);
    std::fs::write(&p, v.to_string()).unwrap();
    let e = Scene::load(&p).unwrap_err().to_string();
    assert!(e.contains("KHR_draco_mesh_compression"), "{e}");
}

/// The texture showcase with its PNG images re-encoded as lossless WebP and referenced through
/// `EXT_texture_webp` only (no core `source`, the extension required) renders exactly as the
/// original.
#[test]
fn webp_textures_through_ext_texture_webp_render_exactly_as_png() {
    use base64::Engine as _;
    let b64 = base64::engine::general_purpose::STANDARD;
    let original = common::repo().join("scenes/texture-showcase.gltf");
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&original).unwrap()).unwrap();
    for img in v["images"].as_array_mut().unwrap() {
        let uri = img["uri"].as_str().unwrap();
        let png = b64.decode(uri.split_once(',').unwrap().1).unwrap();
        let rgba = image::load_from_memory(&png).unwrap().to_rgba8();
        let mut webp = Vec::new();
        image::codecs::webp::WebPEncoder::new_lossless(&mut webp)
            .encode(
                rgba.as_raw(),
                rgba.width(),
                rgba.height(),
                image::ExtendedColorType::Rgba8,
            )
            .unwrap();
        img["uri"] = format!("data:image/webp;base64,{}", b64.encode(&webp)).into();
    }
    for tex in v["textures"].as_array_mut().unwrap() {
        let source = tex.as_object_mut().unwrap().remove("source").unwrap();
        tex["extensions"] = json!({"EXT_texture_webp": {"source": source}});
    }
    v["extensionsUsed"] = json!(["KHR_lights_punctual", "EXT_texture_webp"]);
    v["extensionsRequired"] = json!(["EXT_texture_webp"]);
    let tmp = common::TempDir::new("webp");
    let p = tmp.path("showcase-webp.gltf");
    std::fs::write(&p, v.to_string()).unwrap();
    let (a, b) = (Scene::load(&original).unwrap(), Scene::load(&p).unwrap());
    assert_eq!(a.images.len(), b.images.len());
    for (x, y) in a.images.iter().zip(&b.images) {
        assert!(x.texels == y.texels, "{}: texels differ", x.name);
    }
    assert!(render(&a).0 == render(&b).0);
    // A WebP source that is not an image of the file is an error naming the material.
    v["textures"][0]["extensions"]["EXT_texture_webp"]["source"] = 99.into();
    std::fs::write(&p, v.to_string()).unwrap();
    let e = Scene::load(&p).unwrap_err().to_string();
    assert!(e.contains("materials[") && e.contains("image 99"), "{e}");
}

#[test]
fn emissive_factor_strength_and_texture_load_from_gltf() {
    let mut v = common::triangle_gltf();
    v["meshes"][0]["primitives"][0]["material"] = 0.into();
    v["extensionsUsed"] = json!(["KHR_materials_emissive_strength"]);
    v["materials"] = json!([{
        "emissiveFactor": [1.0, 0.5, 0.0],
        "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": 3.0}}
    }]);
    let tmp = common::TempDir::new("emissive");
    let p = tmp.path("e.gltf");
    std::fs::write(&p, v.to_string()).unwrap();
    let s = Scene::load(&p).unwrap();
    assert_eq!(s.materials[0].emissive, [3.0, 1.5, 0.0]);
    // An emissive texture on a primitive without texture coordinates is left out there, with
    // a warning; the factor stays (and an image no triangle can sample is still decoded only
    // if present: here it is missing, so the texture must not be read).
    v["textures"] = json!([{"source": 0}]);
    v["images"] = json!([{"uri": "missing.png"}]);
    v["materials"][0]["emissiveTexture"] = json!({"index": 0});
    std::fs::write(&p, v.to_string()).unwrap();
    let e = Scene::load(&p).unwrap_err().to_string();
    assert!(
        e.contains("missing.png") && e.contains("emission of material"),
        "{e}"
    );
    std::fs::write(tmp.path("missing.png"), tiny_png()).unwrap();
    let s = Scene::load(&p).unwrap();
    assert!(s.triangles.iter().all(|t| t.uvs.is_none()));
    assert_eq!(s.images.len(), 1);
    assert!(
        s.warnings
            .iter()
            .any(|w| w.contains("emissive texture left out")),
        "{:?}",
        s.warnings
    );
    // With a zero factor the texture is never read (the image file does not exist).
    v["materials"][0]["emissiveFactor"] = json!([0.0, 0.0, 0.0]);
    std::fs::write(&p, v.to_string()).unwrap();
    assert!(Scene::load(&p).unwrap().images.is_empty());
}

/// The same transforms written as GLB (the fuzzer's seeds) load to the same triangles.
#[test]
fn glb_variants_load_like_their_gltf_twins() {
    for (glb, gltf) in [
        ("cornell-meshopt.glb", "cornell-meshopt.gltf"),
        ("fan-sparse.glb", "fan-sparse.gltf"),
    ] {
        let (a, b) = (
            Scene::load(&data(glb)).unwrap(),
            Scene::load(&data(gltf)).unwrap(),
        );
        assert_eq!(a.triangles, b.triangles, "{glb}");
    }
}

#[test]
fn corrupt_meshopt_data_is_an_error_naming_the_view() {
    let tmp = common::TempDir::new("meshopt");
    for f in ["cornell-meshopt.gltf", "cornell-meshopt.bin"] {
        std::fs::copy(data(f), tmp.path(f)).unwrap();
    }
    // Scramble the compressed bytes of the index view (bufferViews[0]: bytes 0..46).
    let bin = tmp.path("cornell-meshopt.bin");
    let mut bytes = std::fs::read(&bin).unwrap();
    for b in &mut bytes[..46] {
        *b = 0xff;
    }
    std::fs::write(&bin, &bytes).unwrap();
    let e = Scene::load(&tmp.path("cornell-meshopt.gltf"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("bufferViews[0].extensions.EXT_meshopt_compression") && e.contains("decode"),
        "{e}"
    );
    // A source range past the end of its buffer.
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(data("cornell-meshopt.gltf")).unwrap())
            .unwrap();
    v["bufferViews"][1]["extensions"]["EXT_meshopt_compression"]["byteLength"] = 100000.into();
    std::fs::write(tmp.path("cornell-meshopt.gltf"), v.to_string()).unwrap();
    std::fs::copy(data("cornell-meshopt.bin"), &bin).unwrap();
    let e = Scene::load(&tmp.path("cornell-meshopt.gltf"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("bufferViews[1]") && e.contains("outside buffers[0]"),
        "{e}"
    );
}

/// A 1 × 1 white PNG.
fn tiny_png() -> Vec<u8> {
    let mut out = std::io::Cursor::new(Vec::new());
    image::RgbaImage::from_pixel(1, 1, image::Rgba([255; 4]))
        .write_to(&mut out, image::ImageFormat::Png)
        .unwrap();
    out.into_inner()
}
