//! CPU engine: analytic radiance, spot cones, camera convention, determinism, array vs BVH.

use crate::common;

use std::f64::consts::PI;

use eyerays::accel::bvh::BvhPreset;
use eyerays::camera::Camera;
use eyerays::cpu::RayTracer;
use eyerays::scene::{Light, LightKind, Scene};
use eyerays::settings::{Accel, RenderSettings};
use glam::Vec3;

fn big_quad_z0() -> Vec<[Vec3; 3]> {
    let s = 10.0;
    vec![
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
    ]
}

/// 3×3 image: pixel (1, 1) looks straight along the view axis.
fn centre_radiance(scene: &Scene, camera: &Camera, accel: Accel) -> Vec3 {
    let mut rt = RayTracer::new();
    rt.set_scene(scene);
    let img = rt
        .render(&RenderSettings::new(3, 3, 1, accel), camera, None)
        .unwrap();
    img.get(1, 1)
}

#[test]
fn lit_triangle_matches_the_formula() {
    for (d, power, k) in [
        (2.0f32, 100.0f32, 0.5f32),
        (0.25, 3.0, 0.9),
        (40.0, 1e5, 0.2),
    ] {
        let mut scene = common::scene_from(&big_quad_z0());
        scene.materials[0].base_color = [k, k, k, 1.0];
        scene.lights = vec![Light::point(Vec3::new(0.0, 0.0, d), Vec3::splat(power))];
        let cam = Camera::new(Vec3::new(0.0, 0.0, 3.0 * d), Vec3::ZERO, Vec3::Y, 40.0);
        // L = Φ/(4π d²) · cos · k/π with cos = 1, evaluated in f64.
        let expected = power as f64 / (4.0 * PI * (d as f64).powi(2)) * k as f64 / PI;
        for accel in [Accel::Array, Accel::Bvh] {
            let l = centre_radiance(&scene, &cam, accel);
            for c in l.to_array() {
                let rel = ((c as f64 - expected) / expected).abs();
                assert!(rel < 1e-5, "d={d}: {c} vs {expected} (rel {rel:e})");
            }
        }
    }
}

#[test]
fn oblique_light_uses_the_cosine() {
    let mut scene = common::scene_from(&big_quad_z0());
    // Light at 60° from the normal, distance 2 from the origin.
    let (d, theta) = (2.0f64, PI / 3.0);
    let pos = Vec3::new((d * theta.sin()) as f32, 0.0, (d * theta.cos()) as f32);
    scene.lights = vec![Light::point(pos, Vec3::splat(50.0))];
    let cam = Camera::new(Vec3::new(0.0, 0.0, 5.0), Vec3::ZERO, Vec3::Y, 30.0);
    let l = centre_radiance(&scene, &cam, Accel::Bvh);
    let expected = 50.0 / (4.0 * PI * d * d) * theta.cos() / PI;
    assert!(
        ((l.x as f64 - expected) / expected).abs() < 1e-5,
        "{} vs {expected}",
        l.x
    );
}

#[test]
fn back_face_is_lit_through_the_flipped_normal_and_light_behind_gives_zero() {
    let mut scene = common::scene_from(&big_quad_z0());
    // Camera and light both below the plane (the quad's normal is +z): the normal flips.
    scene.lights = vec![Light::point(Vec3::new(0.0, 0.0, -1.0), Vec3::splat(10.0))];
    let cam = Camera::new(Vec3::new(0.0, 0.0, -3.0), Vec3::ZERO, Vec3::Y, 30.0);
    let expected = 10.0 / (4.0 * PI) / PI;
    let l = centre_radiance(&scene, &cam, Accel::Array);
    assert!(((l.x as f64 - expected) / expected).abs() < 1e-5);
    // Light on the other side from the camera: max(0, ω·n) = 0.
    scene.lights = vec![Light::point(Vec3::new(0.0, 0.0, 1.0), Vec3::splat(10.0))];
    assert_eq!(centre_radiance(&scene, &cam, Accel::Array), Vec3::ZERO);
}

#[test]
fn hard_spot_cone_in_and_out() {
    let mut scene = common::scene_from(&big_quad_z0());
    let cam = Camera::new(Vec3::new(0.0, 0.0, 5.0), Vec3::ZERO, Vec3::Y, 30.0);
    let light_pos = Vec3::new(0.0, 0.0, 2.0);
    // Aimed 0.5 rad away from the origin: the origin is inside a 0.6 cone, outside a 0.4 one.
    let aim = Vec3::new(2.0 * 0.5f32.tan(), 0.0, -2.0).normalize();
    for (half, inside) in [(0.6f32, true), (0.4f32, false)] {
        scene.lights = vec![Light {
            position: light_pos,
            power: Vec3::splat(100.0),
            kind: LightKind::HardSpot {
                direction: aim,
                half_angle: half,
            },
        }];
        let l = centre_radiance(&scene, &cam, Accel::Bvh);
        if inside {
            let expected = 100.0 / (4.0 * PI * 4.0) / PI;
            assert!(((l.x as f64 - expected) / expected).abs() < 1e-5, "{l}");
        } else {
            assert_eq!(l, Vec3::ZERO);
        }
    }
}

#[test]
fn smooth_spot_follows_the_gltf_falloff() {
    let mut scene = common::scene_from(&big_quad_z0());
    let cam = Camera::new(Vec3::new(0.0, 0.0, 5.0), Vec3::ZERO, Vec3::Y, 30.0);
    // The origin is 0.5 rad off the axis; inner 0.3, outer 0.7.
    let aim = Vec3::new(2.0 * 0.5f32.tan(), 0.0, -2.0).normalize();
    scene.lights = vec![Light {
        position: Vec3::new(0.0, 0.0, 2.0),
        power: Vec3::splat(100.0),
        kind: LightKind::SmoothSpot {
            direction: aim,
            inner: 0.3,
            outer: 0.7,
        },
    }];
    let l = centre_radiance(&scene, &cam, Accel::Bvh);
    let (ci, co, cd) = (0.3f64.cos(), 0.7f64.cos(), 0.5f64.cos());
    let a = ((cd - co) / (ci - co)).clamp(0.0, 1.0);
    let expected = 100.0 / (4.0 * PI * 4.0) / PI * a * a;
    assert!(
        ((l.x as f64 - expected) / expected).abs() < 1e-4,
        "{} vs {expected}",
        l.x
    );
}

#[test]
fn miss_returns_the_background() {
    let mut scene = common::scene_from(&big_quad_z0());
    scene.background = Vec3::new(0.1, 0.2, 0.3);
    let cam = Camera::new(
        Vec3::new(0.0, 0.0, 5.0),
        Vec3::new(0.0, 0.0, 10.0),
        Vec3::Y,
        30.0,
    );
    for accel in [Accel::Array, Accel::Bvh] {
        assert_eq!(
            centre_radiance(&scene, &cam, accel),
            Vec3::new(0.1, 0.2, 0.3)
        );
    }
    let empty = common::scene_from(&[]);
    assert_eq!(centre_radiance(&empty, &cam, Accel::Bvh), Vec3::ZERO);
}

#[test]
fn camera_convention_centre_and_corner_rays() {
    let cam = Camera::new(
        Vec3::new(1.0, 2.0, 3.0),
        Vec3::new(1.0, 2.0, -7.0),
        Vec3::Y,
        90.0,
    );
    // Odd size: the centre pixel's ray is exactly forward.
    let f = cam.frame(5, 3);
    let r = f.ray(2, 1);
    assert_eq!(r.origin, Vec3::new(1.0, 2.0, 3.0));
    assert!((r.dir - Vec3::new(0.0, 0.0, -1.0)).length() < 1e-7);
    // Corner pixel (0, 0) is top-left: x < 0 (right = forward × up = +x), y > 0.
    let (w, h) = (640u32, 400u32);
    let f = cam.frame(w, h);
    let tan = (45f64).to_radians().tan();
    for (x, y) in [(0u32, 0u32), (w - 1, 0), (0, h - 1), (w - 1, h - 1)] {
        let u = (2.0 * (x as f64 + 0.5) / w as f64 - 1.0) * tan * (w as f64 / h as f64);
        let v = (1.0 - 2.0 * (y as f64 + 0.5) / h as f64) * tan;
        let d = [u, v, -1.0];
        let n = (d[0] * d[0] + d[1] * d[1] + 1.0).sqrt();
        let r = f.ray(x, y);
        for (i, di) in d.iter().enumerate() {
            assert!((r.dir[i] as f64 - di / n).abs() < 1e-6, "pixel ({x},{y})");
        }
    }
    let tl = f.ray(0, 0).dir;
    assert!(
        tl.x < 0.0 && tl.y > 0.0,
        "top-left ray points up-left: {tl}"
    );
}

#[test]
fn block_rays_are_ray_at_bit_for_bit() {
    let (eye, target) = (Vec3::new(0.3, -2.0, 7.0), Vec3::new(-1.0, 0.5, -3.0));
    let cams = [
        Camera::new(eye, target, Vec3::Y, 61.0),
        Camera::new(eye, target, Vec3::new(0.2, 0.9, 0.1), 150.0),
        Camera::orthographic(eye, target, Vec3::Y, 3.5),
    ];
    for cam in cams {
        let f = cam.frame(1283, 721);
        // Whole packets, an edge packet and a lone pixel, at a pixel centre and a stratum.
        for (block, offset) in [
            ((0, 0, 8, 8), (0.5, 0.5)),
            ((1272, 712, 1283, 721), (0.125, 0.875)),
            ((1280, 720, 1283, 721), (0.5, 0.5)),
            ((77, 5, 78, 6), (0.0, 0.999)),
        ] {
            let mut rays = Vec::new();
            f.rays_into::<128>(block, offset, &mut rays);
            let (x0, y0, x1, y1) = block;
            let want: Vec<_> = (y0..y1)
                .flat_map(|y| (x0..x1).map(move |x| (x, y)))
                .map(|(x, y)| f.ray_at(x, y, offset.0, offset.1))
                .collect();
            assert_eq!(rays.len(), want.len());
            for (r, w) in rays.iter().zip(&want) {
                assert_eq!(
                    r.origin.to_array().map(f32::to_bits),
                    w.origin.to_array().map(f32::to_bits)
                );
                assert_eq!(
                    r.dir.to_array().map(f32::to_bits),
                    w.dir.to_array().map(f32::to_bits)
                );
            }
        }
    }
}

#[test]
fn images_are_bit_identical_for_1_2_and_7_threads() {
    let scene = Scene::cornell_box();
    let cam = scene.camera(None).unwrap();
    let mut rt = RayTracer::new();
    rt.set_scene(&scene);
    for accel in [Accel::Array, Accel::Bvh] {
        let one = rt
            .render(&RenderSettings::new(97, 61, 1, accel), &cam, None)
            .unwrap();
        for t in [2, 7] {
            let many = rt
                .render(&RenderSettings::new(97, 61, t, accel), &cam, None)
                .unwrap();
            assert!(one == many, "{t} threads differ ({accel:?})");
        }
    }
}

fn array_equals_bvh(scene: &Scene, w: u32, h: u32) {
    let cam = scene.camera(None).unwrap();
    // Both accelerations render 8×8 packets, shaded by `cpu::packet_shade`; the scalar
    // reference (the exhaustive loop one ray at a time, `shading`) must give the same bits.
    let mut rt = RayTracer::new();
    rt.set_scene(scene);
    let packets = rt
        .render(&RenderSettings::new(w, h, 2, Accel::Array), &cam, None)
        .unwrap();
    let frame = cam.frame(w, h);
    let geom = rt.geometry().unwrap();
    for y in 0..h {
        for x in 0..w {
            let scalar = eyerays::cpu::trace_pixel(geom, &frame, Accel::Array, 1, x, y);
            assert_eq!(
                packets.get(x, y),
                scalar,
                "{}: pixel ({x}, {y}): packet ≠ scalar",
                scene.source.display()
            );
        }
    }
    for preset in BvhPreset::ALL {
        let mut rt = RayTracer::with_preset(preset);
        rt.set_scene(scene);
        let verts: Vec<[Vec3; 3]> = scene.triangles.iter().map(|t| t.positions).collect();
        let bvh = eyerays::accel::bvh::build(&verts, preset);
        assert_eq!(bvh.validate(&verts), Ok(()), "{preset:?}");
        let a = rt
            .render(&RenderSettings::new(w, h, 2, Accel::Array), &cam, None)
            .unwrap();
        let b = rt
            .render(&RenderSettings::new(w, h, 2, Accel::Bvh), &cam, None)
            .unwrap();
        let differ = a
            .pixels
            .iter()
            .zip(&b.pixels)
            .filter(|(x, y)| x != y)
            .count();
        assert_eq!(
            differ,
            0,
            "{}: {preset:?}: {differ} pixels differ",
            scene.source.display()
        );
        assert_eq!(a.non_finite_count(), 0);
    }
}

#[test]
fn array_and_bvh_identical_on_the_cornell_box() {
    array_equals_bvh(&Scene::cornell_box(), 160, 100);
}

#[test]
fn array_and_bvh_identical_on_a_long_row_of_equal_triangles() {
    // Every PLOC pair cost ties in such a row; before the builder broke ties (accel::bvh), each
    // pass merged one pair, so the build was quadratic in the row's length.
    let tris: Vec<[Vec3; 3]> = (0..65_536)
        .map(|i| {
            let x = i as f32 * 0.01;
            [
                Vec3::new(x, -0.2, 0.0),
                Vec3::new(x + 0.005, -0.2, 0.0),
                Vec3::new(x, 0.2, 0.0),
            ]
        })
        .collect();
    let mut scene = Scene::from_triangles(&tris);
    scene.lights = vec![Light::point(Vec3::new(1.0, 1.0, 2.0), Vec3::splat(50.0))];
    scene.cameras = vec![Camera::new(
        Vec3::new(0.5, 0.0, 1.0),
        Vec3::new(0.5, 0.0, 0.0),
        Vec3::Y,
        40.0,
    )];
    array_equals_bvh(&scene, 48, 16);
    let mut rt = RayTracer::new();
    rt.set_scene(&scene);
    let img = rt
        .render(
            &RenderSettings::new(48, 16, 2, Accel::Bvh),
            &scene.cameras[0],
            None,
        )
        .unwrap();
    let lit = img.pixels.iter().filter(|p| **p != Vec3::ZERO).count();
    assert!(lit > 48, "the row is in view: {lit} lit pixels");
}

/// Renders shade whole packets at once (`cpu::packet_shade`), the scalar reference one ray at a
/// time (`shading`): every light kind, emission, and triangles whose normals cancel (the scalar
/// fallback inside the packet), must give the same bits.
#[test]
fn packet_shading_equals_scalar_shading_for_every_light_kind() {
    use eyerays::scene::{Light, LightKind};
    let mut scene = Scene::cornell_box();
    let c = Vec3::new(0.278, 0.5488, 0.2796);
    scene.lights = vec![
        Light::point(c - Vec3::new(0.0, 0.01, 0.0), Vec3::splat(12.0)),
        Light {
            position: c + Vec3::new(-0.1, -0.05, 0.0),
            power: Vec3::new(8.0, 4.0, 2.0),
            kind: LightKind::HardSpot {
                direction: Vec3::new(0.2, -1.0, 0.1).normalize(),
                half_angle: 0.5,
            },
        },
        Light {
            position: c + Vec3::new(0.1, -0.05, -0.1),
            power: Vec3::new(2.0, 4.0, 8.0),
            kind: LightKind::SmoothSpot {
                direction: Vec3::new(-0.3, -1.0, 0.2).normalize(),
                inner: 0.3,
                outer: 0.7,
            },
        },
        Light::directional(Vec3::new(0.3, -1.0, 0.4), Vec3::new(0.5, 0.4, 0.3)),
    ];
    for t in scene.triangles.iter_mut().take(6) {
        t.normals = [Vec3::ZERO; 3];
    }
    // An emissive material too (the sum starts from L_e on both paths).
    scene.materials[0].emissive = [0.3, 0.1, 0.05];
    array_equals_bvh(&scene, 96, 64);
}

/// Axis-aligned views with odd sizes: the centre column and row have direction components
/// that are exactly zero (inverse ±f32::MAX), which the packet's box bounds must survive.
#[test]
fn array_and_bvh_identical_for_axis_aligned_views() {
    let scene = Scene::cornell_box();
    let mut rt = RayTracer::new();
    rt.set_scene(&scene);
    let centre = Vec3::new(0.278, 0.274, 0.28);
    for (eye, up) in [
        (centre + Vec3::new(0.0, 0.0, -1.0), Vec3::Y),
        (centre + Vec3::new(0.0, 0.2, 0.0), Vec3::Z),
        (centre + Vec3::new(-0.2, 0.0, 0.0), Vec3::Y),
    ] {
        let cam = Camera::new(eye, centre, up, 70.0);
        let a = rt
            .render(&RenderSettings::new(33, 17, 1, Accel::Array), &cam, None)
            .unwrap();
        let b = rt
            .render(&RenderSettings::new(33, 17, 1, Accel::Bvh), &cam, None)
            .unwrap();
        assert!(a == b, "eye {eye}: array and BVH differ");
        assert!(a.pixels.iter().any(|p| *p != scene.background));
    }
}

#[test]
fn array_and_bvh_identical_on_dabrovic_sponza() {
    let scene = common::load_repo_scene("scenes/sponza.toml");
    assert_eq!(scene.triangles.len(), 66450);
    array_equals_bvh(&scene, 64, 32);
}

#[test]
fn pixel_render_and_debug_trace_agree_with_the_full_image() {
    let scene = Scene::cornell_box();
    let cam = scene.camera(None).unwrap();
    let mut rt = RayTracer::new();
    rt.set_scene(&scene);
    let s = RenderSettings::new(64, 40, 2, Accel::Bvh);
    let full = rt.render(&s, &cam, None).unwrap();
    let one = rt.render(&s, &cam, Some((30, 30))).unwrap();
    assert_eq!(one.get(30, 30), full.get(30, 30));
    assert_eq!(one.get(0, 0), Vec3::ZERO);
    let tr = rt.debug_pixel(&s, &cam, 30, 30).unwrap();
    assert_eq!(tr.radiance, full.get(30, 30));
    assert!(tr.hit.is_some());
    let sum = tr.light_terms.iter().fold(Vec3::ZERO, |a, &b| a + b);
    assert_eq!(sum, tr.radiance);
    assert!(rt.render(&s, &cam, Some((64, 0))).is_err());
}

#[test]
fn packets_equal_the_exhaustive_loop_for_incoherent_one_octant_and_partial_packets() {
    use eyerays::camera::Ray;
    use eyerays::packed::PackedScene;
    let scene = common::load_repo_scene("scenes/sponza.toml");
    let geom = PackedScene::new(&scene, BvhPreset::Fast);
    let mut state = 12345u64;
    let mut rnd = || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((state >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
    };
    for n in [1usize, 7, eyerays::cpu::packet::N] {
        // Shared origin, random directions (mixed shear axes), and random origins.
        for shared in [true, false] {
            let rays: Vec<Ray> = (0..n)
                .map(|_| Ray {
                    origin: if shared {
                        Vec3::new(0.0, 5.0, 0.0)
                    } else {
                        Vec3::new(rnd() * 10.0, 5.0 + rnd() * 3.0, rnd() * 5.0)
                    },
                    dir: Vec3::new(rnd(), rnd(), rnd()).normalize(),
                })
                .collect();
            check(&geom, &rays);
        }
        // Each octant's packet (the walk that knows every lane's entry planes), a lane with a
        // signed zero of the octant's sign on one axis among them.
        for octant in 0..8 {
            let sign = [0, 1, 2].map(|a| if octant >> a & 1 == 1 { -1.0f32 } else { 1.0 });
            let mut rays: Vec<Ray> = (0..n)
                .map(|_| Ray {
                    origin: Vec3::new(0.0, 5.0, 0.0),
                    dir: Vec3::from(sign.map(|s| s * (0.05 + rnd().abs()))).normalize(),
                })
                .collect();
            rays[n / 2].dir = Vec3::new(sign[0] * 0.0, sign[1] * 0.6, sign[2] * 0.8);
            check(&geom, &rays);
        }
    }
    fn check(geom: &PackedScene, rays: &[Ray]) {
        let mut out = vec![None; rays.len()];
        let mut all = vec![None; rays.len()];
        eyerays::cpu::packet::closest_hits(geom, rays, &mut out);
        eyerays::cpu::packet::closest_hits_array(geom, rays, &mut all);
        for ((r, h), a) in rays.iter().zip(&out).zip(&all) {
            let scalar = geom.closest_hit(r, Accel::Array);
            assert_eq!(*h, scalar);
            assert_eq!(*a, scalar);
        }
    }
}

#[test]
fn light_at_the_hit_point_and_zero_normals_give_finite_radiance() {
    use eyerays::scene::Triangle;
    // A light exactly on the surface the centre ray hits, plus one normal light.
    let mut scene = common::scene_from(&big_quad_z0());
    scene.lights = vec![
        Light::point(Vec3::ZERO, Vec3::splat(100.0)),
        Light::point(Vec3::new(0.0, 0.0, 2.0), Vec3::splat(100.0)),
    ];
    // Zero shading normals on one triangle: shading falls back to the geometric normal.
    scene.triangles[1] = Triangle {
        normals: [Vec3::ZERO; 3],
        ..scene.triangles[1]
    };
    let cam = Camera::new(Vec3::new(0.0, 0.0, 3.0), Vec3::ZERO, Vec3::Y, 60.0);
    let mut rt = RayTracer::new();
    rt.set_scene(&scene);
    for accel in [Accel::Array, Accel::Bvh] {
        let img = rt
            .render(&RenderSettings::new(33, 33, 2, accel), &cam, None)
            .unwrap();
        assert_eq!(img.non_finite_count(), 0, "{accel:?}");
        // The second light alone lights the centre: the first contributes zero, not NaN.
        let expected = 100.0 / (4.0 * PI * 4.0) / PI * 1.0;
        let c = img.get(16, 16).x as f64;
        assert!(
            ((c - expected) / expected).abs() < 1e-5,
            "{c} vs {expected}"
        );
        // Pixels on the zero-normal triangle are lit like the other one (same plane, same normal).
        assert!(img.pixels.iter().all(|p| p.x > 0.0));
    }
}

/// The packet paths and the mip chains' downsampling give the same bits whatever vector
/// extension they run on: the textured showcase (mip levels, alpha cut-outs, every wrap mode),
/// loaded again under each cap, against the scalar loop of a load under the widest one. (The cap is process-wide; tests running beside this one get the
/// same images either way.)
#[test]
fn every_vector_extension_gives_the_scalar_image() {
    use eyerays::cpu::packet::{set_simd_cap, Simd};
    let scene = common::load_repo_scene("scenes/texture-showcase.gltf");
    let cam = scene.camera(None).unwrap();
    let (w, h) = (83, 45);
    let mut rt = RayTracer::new();
    rt.set_scene(&scene);
    let frame = cam.frame(w, h);
    let geom = rt.geometry().unwrap();
    let scalar: Vec<Vec3> = (0..h)
        .flat_map(|y| (0..w).map(move |x| (x, y)))
        .map(|(x, y)| eyerays::cpu::trace_pixel(geom, &frame, Accel::Array, 1, x, y))
        .collect();
    assert!(scalar.iter().any(|&p| p != scalar[0]), "a flat image");
    for cap in [Simd::Sse2, Simd::Avx2, Simd::Avx512] {
        set_simd_cap(cap);
        // Its mip chains built under this cap too.
        let mut rt = RayTracer::new();
        rt.set_scene(&scene);
        for accel in [Accel::Array, Accel::Bvh] {
            let img = rt
                .render(&RenderSettings::new(w, h, 2, accel), &cam, None)
                .unwrap();
            let differ = img
                .pixels
                .iter()
                .zip(&scalar)
                .filter(|(a, b)| a != b)
                .count();
            assert_eq!(differ, 0, "{cap:?} {accel:?}: {differ} pixels differ");
        }
    }
    set_simd_cap(Simd::Avx512);
}
