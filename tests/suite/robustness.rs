//! Numerical stability on hard cases, on both engines: closed meshes that no ray may leave,
//! rays aimed exactly at shared vertices and edges, axis-parallel and −0.0 directions, rays on
//! box faces and triangle planes, grazing rays, degenerate triangles, far and tiny scenes.

use crate::common;

use eyerays::accel::bvh::BvhPreset;
use eyerays::accel::triangle::{intersect, ShearedRay};
use eyerays::camera::{Camera, Ray};
use eyerays::cpu::RayTracer;
use eyerays::hardcases::{self, LeakRow};
use eyerays::packed::PackedScene;
use eyerays::scene::Scene;
use eyerays::settings::{Accel, RenderSettings};
use glam::Vec3;

fn geometry(tris: &[[Vec3; 3]]) -> PackedScene {
    PackedScene::new(&common::scene_from(tris), BvhPreset::Fast)
}

fn assert_no_leaks(rows: &[LeakRow], what: &str, min_rays: usize) {
    let total: usize = rows.iter().map(|r| r.rays).sum();
    assert!(total >= min_rays, "{what}: only {total} rays");
    for r in rows {
        assert_eq!(
            (r.leaks, r.bad_t),
            (0, 0),
            "{what}: {} {} {}: {r:?}",
            r.mesh,
            r.placement,
            r.kind.name()
        );
    }
}

#[test]
fn closed_meshes_do_not_leak_on_the_cpu() {
    let meshes = hardcases::closed_meshes();
    for accel in [Accel::Bvh, Accel::Array] {
        // The exhaustive loop is O(n) per ray: fewer rays for it.
        let per_case = if accel == Accel::Bvh { 2500 } else { 250 };
        let rows = hardcases::leak_suite(per_case, &meshes, |tris, rays| {
            let g = geometry(tris);
            rays.iter()
                .map(|r| g.closest_hit(r, accel).map(|h| h.t))
                .collect()
        });
        assert_no_leaks(
            &rows,
            &format!("cpu {accel:?}"),
            if accel == Accel::Bvh { 100_000 } else { 10_000 },
        );
    }
    // The packet path, fed the same rays in packets of 64.
    let rows = hardcases::leak_suite(1000, &meshes, |tris, rays| {
        let g = geometry(tris);
        let mut out = vec![None; rays.len()];
        for (r, o) in rays
            .chunks(eyerays::cpu::packet::N)
            .zip(out.chunks_mut(eyerays::cpu::packet::N))
        {
            eyerays::cpu::packet::closest_hits(&g, r, o);
        }
        out.into_iter().map(|h| h.map(|h| h.t)).collect()
    });
    assert_no_leaks(&rows, "cpu packets", 40_000);
}

#[test]
fn closed_meshes_do_not_leak_on_the_gpu() {
    for (edges, mut g) in common::gpus_f64_and_f32() {
        for accel in [Accel::Bvh, Accel::Array] {
            let per_case = if accel == Accel::Bvh { 2500 } else { 250 };
            let rows =
                hardcases::leak_suite(per_case, &hardcases::closed_meshes(), |tris, rays| {
                    g.set_scene(&geometry(tris)).unwrap();
                    g.trace_rays(rays, accel)
                        .unwrap()
                        .into_iter()
                        .map(|h| h.map(|(_, t)| t))
                        .collect()
                });
            assert_no_leaks(
                &rows,
                &format!("gpu {accel:?} {edges}"),
                if accel == Accel::Bvh { 100_000 } else { 10_000 },
            );
        }
    }
}

/// A flat n×n grid of quads in a tilted plane; rays from above aimed at every vertex and every
/// edge midpoint all hit, and every triangle that reports the hit gives the same distance.
#[test]
fn shared_vertices_and_edges_of_a_flat_grid_always_hit() {
    let n = 12;
    let frame = |u: f32, v: f32| Vec3::new(u, 0.3 * u + 0.2 * v, v);
    let mut tris = Vec::new();
    for i in 0..n {
        for j in 0..n {
            let p = |a: i32, b: i32| frame(a as f32 / n as f32, b as f32 / n as f32);
            let (a, b, c, d) = (p(i, j), p(i + 1, j), p(i + 1, j + 1), p(i, j + 1));
            tris.push([a, b, c]);
            tris.push([a, c, d]);
        }
    }
    let g = geometry(&tris);
    let mut gpu = common::gpu();
    gpu.set_scene(&g).unwrap();
    // Interior vertices, the midpoints of interior edges (grid lines and diagonals): a point
    // next to any of them lies in some triangle. (On the grid's boundary a miss is legitimate.)
    let mut targets = vec![];
    let h = 0.5 / n as f32;
    for i in 0..n {
        for j in 0..n {
            let (u, v) = (i as f32 / n as f32, j as f32 / n as f32);
            if i > 0 && j > 0 {
                targets.push(frame(u, v));
            }
            if j > 0 {
                targets.push(frame(u + h, v));
            }
            if i > 0 {
                targets.push(frame(u, v + h));
            }
            targets.push(frame(u + h, v + h));
        }
    }
    let eye = Vec3::new(0.37, 2.0, 0.41);
    let rays: Vec<Ray> = targets
        .iter()
        .map(|&t| Ray {
            origin: eye,
            dir: t - eye,
        })
        .collect();
    let gpu_hits = gpu.trace_rays(&rays, Accel::Bvh).unwrap();
    let mut max_spread = 0f32;
    for (k, r) in rays.iter().enumerate() {
        for accel in [Accel::Array, Accel::Bvh] {
            assert!(
                g.closest_hit(r, accel).is_some(),
                "ray {k} to {} missed ({accel:?})",
                targets[k]
            );
        }
        assert!(gpu_hits[k].is_some(), "GPU ray {k} missed");
        let sr = ShearedRay::new(r);
        let ts: Vec<f32> = tris
            .iter()
            .filter_map(|t| intersect(&sr, t[0], t[1], t[2], f32::MAX))
            .map(|h| h.t)
            .collect();
        assert!(!ts.is_empty());
        let (lo, hi) = ts
            .iter()
            .fold((f32::MAX, 0f32), |(a, b), &t| (a.min(t), b.max(t)));
        max_spread = max_spread.max((hi - lo) / lo);
    }
    // Different triangles round differently; the spread stays within a few ulps.
    assert!(
        max_spread <= 4.0 * f32::EPSILON,
        "relative spread of t {max_spread:e}"
    );
}

#[test]
fn axis_parallel_negative_zero_on_face_grazing_and_degenerate_rays() {
    let cube = hardcases::placed_triangles(&hardcases::split_cube(4), &hardcases::PLACEMENTS[0]);
    let g = geometry(&cube);
    let mut gpu = common::gpu();
    gpu.set_scene(&g).unwrap();
    let mut rays = vec![];
    // From the centre along each axis, with +0.0 and −0.0 in the other components.
    for axis in 0..3 {
        for sign in [1.0f32, -1.0] {
            for zero in [0.0f32, -0.0] {
                let mut d = Vec3::splat(zero);
                d[axis] = sign;
                rays.push(Ray {
                    origin: Vec3::ZERO,
                    dir: d,
                });
            }
        }
    }
    // Starting exactly on a face (the BVH root box face), pointing inwards and along the face.
    rays.push(Ray {
        origin: Vec3::new(0.3, 0.2, 1.0),
        dir: Vec3::new(0.0, 0.0, -1.0),
    });
    rays.push(Ray {
        origin: Vec3::new(0.3, 0.2, -1.0),
        dir: Vec3::new(0.0, -0.0, 1.0),
    });
    // Along an axis through a shared vertex of the grid, from inside.
    rays.push(Ray {
        origin: Vec3::new(0.5, 0.5, 0.0),
        dir: Vec3::new(0.0, 0.0, 1.0),
    });
    for r in &rays {
        for accel in [Accel::Array, Accel::Bvh] {
            let h = g
                .closest_hit(r, accel)
                .unwrap_or_else(|| panic!("{r:?} missed ({accel:?})"));
            assert!(h.t.is_finite() && h.t > 0.0 && h.bary.iter().all(|b| b.is_finite()));
        }
    }
    assert!(gpu
        .trace_rays(&rays, Accel::Bvh)
        .unwrap()
        .iter()
        .all(|h| h.is_some()));
    assert!(gpu
        .trace_rays(&rays, Accel::Array)
        .unwrap()
        .iter()
        .all(|h| h.is_some()));

    // A grazing ray in the plane of a triangle, and rays at degenerate triangles: no hit, no NaN.
    let flat = [
        [Vec3::ZERO, Vec3::X, Vec3::Y], // z = 0 plane
        [
            Vec3::new(0.0, 0.0, 5.0),
            Vec3::new(1.0, 0.0, 5.0),
            Vec3::new(2.0, 0.0, 5.0),
        ], // collinear
        [
            Vec3::new(0.0, 0.0, 6.0),
            Vec3::new(0.0, 0.0, 6.0),
            Vec3::new(1.0, 1.0, 6.0),
        ], // repeated vertex
        [Vec3::new(0.5, 0.5, 7.0); 3],  // a point
    ];
    let g = geometry(&flat);
    let grazing = [
        Ray {
            origin: Vec3::new(-1.0, 0.25, 0.0),
            dir: Vec3::X,
        },
        Ray {
            origin: Vec3::new(0.2, 0.2, 0.0),
            dir: Vec3::new(1.0, -0.0, 0.0),
        },
        Ray {
            origin: Vec3::new(1.0, 0.0, 10.0),
            dir: Vec3::new(0.0, 0.0, -1.0),
        },
        Ray {
            origin: Vec3::new(0.5, 0.5, 10.0),
            dir: Vec3::new(-0.0, 0.0, -1.0),
        },
    ];
    for r in &grazing[..2] {
        for accel in [Accel::Array, Accel::Bvh] {
            assert_eq!(g.closest_hit(r, accel), None, "grazing {r:?}");
        }
    }
    // Down the z axis at x=1 / x=0.5: only the z = 0 triangle's edge or corner can be hit; the
    // degenerate ones never are.
    for r in &grazing[2..] {
        for accel in [Accel::Array, Accel::Bvh] {
            if let Some(h) = g.closest_hit(r, accel) {
                assert_eq!(h.prim, 0, "a degenerate triangle was hit: {h:?}");
                assert!(h.t.is_finite() && h.bary.iter().all(|b| b.is_finite()));
            }
        }
    }
    let mut gpu2 = gpu;
    gpu2.set_scene(&g).unwrap();
    let gh = gpu2.trace_rays(&grazing, Accel::Array).unwrap();
    assert_eq!(&gh[..2], &[None, None]);
    assert!(gh[2..]
        .iter()
        .all(|h| h.is_none_or(|(p, t)| p == 0 && t.is_finite())));
}

/// A direction component so small that its reciprocal overflows, from an origin on the planes of
/// the triangle's box: with 1/d = ∞ a slab test computes 0·∞ = NaN on that axis, and the GPU's
/// slab test (plain compares for min and max) would then cull the box of the triangle the ray
/// hits. `safe_inverse` keeps every inverse finite; the array loop, the scalar walk, the
/// packets and the GPU's two paths agree.
#[test]
fn subnormal_direction_from_a_box_plane_still_enters_the_box() {
    use eyerays::accel::safe_inverse;
    let tiny = f32::from_bits(1 << 20); // 1.5e-39, subnormal: 1/tiny overflows
    assert!((1.0 / tiny).is_infinite());
    assert_eq!(
        safe_inverse(Vec3::new(tiny, -tiny, -0.0)),
        Vec3::new(f32::MAX, -f32::MAX, -f32::MAX)
    );
    // The left edge lies in the eye's plane x = 0, the ray passes just right of it; a second
    // triangle far off makes the first one's box a child box that the walk tests.
    let tri = [
        Vec3::new(0.0, -1.0, 5.0),
        Vec3::new(0.0, 1.0, 5.0),
        Vec3::new(1.0, 0.0, 5.0),
    ];
    let far = tri.map(|v| v + Vec3::new(20.0, 0.0, 0.0));
    let rays = [
        Ray {
            origin: Vec3::ZERO,
            dir: Vec3::new(tiny, 0.0, 1.0),
        },
        Ray {
            origin: Vec3::new(0.0, 0.0, 10.0),
            dir: Vec3::new(tiny, tiny, -1.0),
        },
    ];
    let mut gpu = common::gpu();
    for preset in BvhPreset::ALL {
        let g = PackedScene::new(&common::scene_from(&[tri, far]), preset);
        let mut packet = [None; 2];
        eyerays::cpu::packet::closest_hits(&g, &rays, &mut packet);
        for (r, p) in rays.iter().zip(packet) {
            let array = g.closest_hit(r, Accel::Array);
            assert_eq!(array.map(|h| (h.prim, h.t)), Some((0, 5.0)), "{r:?}");
            assert_eq!(g.closest_hit(r, Accel::Bvh), array, "{preset:?} {r:?}");
            assert_eq!(p, array, "packet, {preset:?} {r:?}");
        }
        gpu.set_scene(&g).unwrap();
        let gpu_array = gpu.trace_rays(&rays, Accel::Array).unwrap();
        // A device may flush the subnormal to zero; the ray then runs along the edge, a hit too.
        assert!(
            gpu_array.iter().all(|h| h.is_some_and(|(p, _)| p == 0)),
            "{gpu_array:?}"
        );
        assert_eq!(
            gpu.trace_rays(&rays, Accel::Bvh).unwrap(),
            gpu_array,
            "{preset:?}"
        );
    }
}

/// The Cornell box moved far from the origin and shrunk to micrometres renders like the
/// original: the precision eyerays reaches is that of the f32 vertex positions.
#[test]
fn far_and_tiny_scenes_match_the_scene_at_the_origin() {
    // The light moves to the box centre: 1 cm under the ceiling, its hotspot turns millimetre
    // position errors into large radiance errors, which would hide everything else.
    let mut base = Scene::cornell_box();
    base.lights[0].position = Vec3::new(0.278, 0.3, 0.28);
    let cam = base.camera(None).unwrap();
    let (w, h) = (96u32, 64u32);
    let render = |scene: &Scene, cam: &Camera| {
        let mut rt = RayTracer::new();
        rt.set_scene(scene);
        let img = rt
            .render(&RenderSettings::new(w, h, 2, Accel::Bvh), cam, None)
            .unwrap();
        let g = rt.geometry().unwrap();
        let ids = eyerays::cpu::hit_ids(g, &cam.frame(w, h), Accel::Bvh, 1);
        (img, ids)
    };
    let (ref_img, ref_ids) = render(&base, &cam);
    // Scale s about the origin and offset o; lights keep the image's radiance (Φ ∝ s²).
    // Bounds set from measurement (docs/robustness.md): f32 positions at 10⁶ are 0.0625 apart,
    // 0.1 % of a 55 m box, which moves silhouettes by about a pixel here.
    for (s, o, min_same, max_rmse) in [
        (1.0f32, 1e3f32, 0.999, 2e-2),
        (100.0, 1e6, 0.998, 0.2),
        (1e-6, 0.0, 0.999, 2e-2),
    ] {
        let mut scene = base.clone();
        let map = |p: Vec3| p * s + Vec3::splat(o);
        for t in &mut scene.triangles {
            t.positions = t.positions.map(map);
        }
        for l in &mut scene.lights {
            l.position = map(l.position);
            l.power *= s * s;
        }
        let c = Camera {
            eye: map(cam.eye),
            target: map(cam.target),
            ..cam
        };
        let (img, ids) = render(&scene, &c);
        assert_eq!(img.non_finite_count(), 0);
        let e = eyerays::metrics::compare(&img, Some((&ids, &ref_ids)), &ref_img);
        let (same, rmse) = (1.0 - e.hit_mismatch, e.rel_rmse);
        eprintln!(
            "scale {s:e} offset {o:e}: same triangle {:.3} %, relative RMSE {rmse:.2e}",
            same * 100.0
        );
        assert!(
            same >= min_same && rmse <= max_rmse,
            "scale {s} offset {o}: same {same}, rmse {rmse}"
        );
    }
}

/// Triangles at exponentially growing distances make PLOC build a chain deeper than the
/// engines' traversal stacks; the build falls back to a median tree, and every engine's walk
/// finds every triangle.
#[test]
fn a_scene_that_makes_a_deep_tree_is_walked_right_on_both_engines() {
    use eyerays::accel::bvh::{build, MAX_DEPTH};
    // PLOC's tree is about half as deep as the triangles are many. The edge functions'
    // products, ~size², stay normal f32 numbers from size 1e-18 (the first triangle) to 1.3e17
    // (the last, at 1.3e18).
    let tris: Vec<[Vec3; 3]> = (0..200)
        .map(|i| {
            let x = 1e-17 * 1.5f32.powi(i);
            let s = x * 0.1;
            [
                Vec3::new(x, 0.0, 0.0),
                Vec3::new(x + s, 0.0, 0.0),
                Vec3::new(x, s, 0.0),
            ]
        })
        .collect();
    let rays: Vec<Ray> = tris
        .iter()
        .map(|t| {
            let c = (t[0] + t[1] + t[2]) / 3.0;
            Ray {
                origin: Vec3::new(c.x, c.y, 1.0),
                dir: Vec3::new(0.0, 0.0, -1.0),
            }
        })
        .collect();
    let mut gpu = common::gpu();
    for preset in BvhPreset::ALL {
        let flat = build(&tris, preset);
        assert!(flat.depth <= MAX_DEPTH, "{preset:?}: depth {}", flat.depth);
        assert!(
            flat.median_fallback,
            "{preset:?}: the scene no longer makes a deep tree"
        );
        assert_eq!(flat.validate(&tris), Ok(()));
        let g = PackedScene::new(&common::scene_from(&tris), preset);
        assert_eq!(g.validate(), Ok(()));
        let expect: Vec<Option<u32>> = (0..tris.len() as u32).map(Some).collect();
        let array: Vec<Option<u32>> = rays
            .iter()
            .map(|r| g.closest_hit(r, Accel::Array).map(|h| h.prim))
            .collect();
        assert_eq!(array, expect, "the exhaustive loop");
        let bvh: Vec<Option<u32>> = rays
            .iter()
            .map(|r| g.closest_hit(r, Accel::Bvh).map(|h| h.prim))
            .collect();
        assert_eq!(bvh, expect, "{preset:?}");
        // A coherent packet (one origin) per triangle takes the packet walk.
        for (i, r) in rays.iter().enumerate() {
            let packet = [*r; eyerays::cpu::packet::N];
            let mut hits = [None; eyerays::cpu::packet::N];
            eyerays::cpu::packet::closest_hits(&g, &packet, &mut hits);
            assert!(
                hits.iter().all(|h| h.map(|h| h.prim) == Some(i as u32)),
                "packet, {preset:?}, triangle {i}"
            );
        }
        gpu.set_scene(&g).unwrap();
        let on_gpu: Vec<Option<u32>> = gpu
            .trace_rays(&rays, Accel::Bvh)
            .unwrap()
            .iter()
            .map(|h| h.map(|(p, _)| p))
            .collect();
        assert_eq!(on_gpu, expect, "vulkan, {preset:?}");
    }
}
