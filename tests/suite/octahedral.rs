//! Shading normals in 32 bits (`eyerays::octahedral`) and the shading vertices that share them.

use eyerays::accel::bvh::BvhPreset;
use eyerays::octahedral::{decode, decode_as, encode, NO_NORMAL};
use eyerays::packed::PackedScene;
use glam::{DVec3, Vec2, Vec3};

/// Unit vectors spread over the whole sphere (a Fibonacci lattice), and the axes, the
/// octahedron's edges and the fold's seams, where the mapping is most sensitive.
fn directions() -> Vec<Vec3> {
    let n = 200_000;
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    let mut v: Vec<Vec3> = (0..n)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
            let r = (1.0 - z * z).sqrt();
            let phi = golden * i as f64;
            DVec3::new(r * phi.cos(), r * phi.sin(), z).as_vec3()
        })
        .collect();
    for x in [-1.0f32, -0.0, 0.0, 1.0] {
        for y in [-1.0f32, -0.0, 0.0, 1.0] {
            for z in [-1.0f32, -0.0, 0.0, 1.0] {
                let d = Vec3::new(x, y, z);
                if d.length() > 0.0 {
                    v.push(d.normalize());
                }
            }
        }
    }
    // Just above and below the equator, where the lower half folds over.
    for k in 0..1000 {
        let a = k as f32 * 0.00628;
        v.push(Vec3::new(a.cos(), a.sin(), 1e-7).normalize());
        v.push(Vec3::new(a.cos(), a.sin(), -1e-7).normalize());
    }
    v
}

fn angle_degrees(a: Vec3, b: [f32; 3]) -> f64 {
    let (a, b) = (a.as_dvec3().normalize(), Vec3::from(b).as_dvec3());
    a.cross(b).length().atan2(a.dot(b)).to_degrees()
}

#[test]
fn every_direction_comes_back_within_a_quarter_of_a_hundredth_of_a_degree() {
    let mut worst = 0.0f64;
    for n in directions() {
        let bits = encode(n);
        assert_ne!(bits, NO_NORMAL, "{n:?}");
        let d = decode(bits);
        let len = Vec3::from(d).length();
        assert!((len - 1.0).abs() < 1e-6, "{n:?}: decoded length {len}");
        worst = worst.max(angle_degrees(n, d));
        // The f64 decode is the f32 one before rounding.
        let d64 = DVec3::from(decode_as::<f64>(bits));
        assert!((d64 - Vec3::from(d).as_dvec3()).length() < 3e-7, "{n:?}");
    }
    assert!(worst < 0.0025, "worst angle {worst}°");
    // The grid is not finer than that: the bound is tight.
    assert!(worst > 0.001, "worst angle {worst}°");
}

#[test]
fn axes_are_exact_and_a_missing_normal_stays_missing() {
    for axis in [Vec3::X, Vec3::Y, Vec3::Z, -Vec3::X, -Vec3::Y, -Vec3::Z] {
        assert_eq!(decode(encode(axis)), axis.to_array(), "{axis:?}");
        assert_eq!(decode_as::<f64>(encode(axis)), axis.as_dvec3().to_array());
    }
    assert_eq!(encode(Vec3::Z), 0, "the square's centre");
    assert_eq!(encode(-Vec3::Z), 0x7fff_7fff, "a corner of the square");
    for none in [Vec3::ZERO, Vec3::NAN, Vec3::INFINITY] {
        assert_eq!(encode(none), NO_NORMAL);
    }
    assert_eq!(decode(NO_NORMAL), [0.0; 3]);
    assert_eq!(decode_as::<f64>(NO_NORMAL), [0.0; 3]);
    // Length does not matter.
    assert_eq!(
        encode(Vec3::new(0.0, 3.0, 4.0)),
        encode(Vec3::new(0.0, 0.6, 0.8))
    );
}

/// Corners with the same normal and coordinate share a vertex wherever they are; the packed
/// scene gives each triangle back its normals and coordinates.
#[test]
fn equal_corners_share_one_shading_vertex() {
    let quad = [
        [Vec3::ZERO, Vec3::X, Vec3::Y],
        [Vec3::Y, Vec3::X, Vec3::new(1.0, 1.0, 0.0)],
        // Far away, but with the same normal and no coordinates: the same vertices again.
        [
            Vec3::splat(10.0),
            Vec3::new(11.0, 10.0, 10.0),
            Vec3::new(10.0, 11.0, 10.0),
        ],
    ];
    let scene = crate::common::scene_from(&quad);
    let g = PackedScene::new(&scene, BvhPreset::Fast);
    g.validate().unwrap();
    assert_eq!(
        g.normals.len(),
        1,
        "one normal, (0, 0, 1), for all nine corners"
    );
    assert!(g.uvs.is_empty(), "no material samples a texture");
    for t in &g.triangles {
        let n = scene.triangles[t.prim as usize].normals;
        assert_eq!(g.shading_normals(t), n.map(|v| v.to_array()));
        assert_eq!(g.uv(t), None);
    }

    // Textured: the coordinates split the vertices.
    let path = crate::common::repo().join("scenes/texture-showcase.gltf");
    let s = eyerays::scene::Scene::load(&path).unwrap();
    let g = PackedScene::new(&s, BvhPreset::Fast);
    g.validate().unwrap();
    assert_eq!(g.uvs.len(), g.normals.len());
    let mut textured = 0;
    for t in &g.triangles {
        let src = &s.triangles[t.prim as usize];
        for (n, d) in src.normals.iter().zip(g.shading_normals(t)) {
            assert!(angle_degrees(*n, d) < 0.0025, "{n:?} {d:?}");
        }
        if let Some(uv) = g.uv(t) {
            textured += 1;
            assert_eq!(
                uv.0.map(Vec2::from),
                src.uvs.unwrap(),
                "triangle {}",
                t.prim
            );
        }
    }
    assert!(textured > 0);
}

/// `validate` (which the Vulkan upload runs) refuses corners that point past the shading
/// vertices, triangles without corners, coordinates that do not match the vertices, and
/// decoded normals (the CPU's) that are not their bits' decode (the GPU's).
#[test]
fn validate_refuses_broken_corners() {
    let scene = crate::common::scene_from(&[[Vec3::ZERO, Vec3::X, Vec3::Y]]);
    let good = PackedScene::new(&scene, BvhPreset::Fast);
    good.validate().unwrap();
    let mut g = good.clone();
    g.corners[0].vertex[2] = g.normals.len() as u32;
    assert!(g.validate().unwrap_err().contains("shading vertices"));
    let mut g = good.clone();
    g.corners.clear();
    assert!(g.validate().unwrap_err().contains("has no corners"));
    let mut g = good.clone();
    g.normal_vectors[0][1] = f32::from_bits(g.normal_vectors[0][1].to_bits() ^ 1);
    assert!(g.validate().unwrap_err().contains("decoded normal"));
    let mut g = good.clone();
    g.normal_vectors.pop();
    assert!(g.validate().unwrap_err().contains("decoded normals"));
    let mut g = good;
    g.uvs = vec![[0.0; 2]; g.normals.len() + 1];
    assert!(g.validate().unwrap_err().contains("differ in length"));
}
