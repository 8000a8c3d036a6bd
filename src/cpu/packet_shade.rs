//! Shading of a whole packet: [`crate::shading::surface_point`] step for step across the lanes
//! (structure of arrays), then each light's [`LightModel::term`] lane by lane, so LLVM
//! vectorises the arithmetic.
//!
//! Exactness: every lane performs the scalar code's f32 operations in the same order (Rust
//! never contracts to fma, and vector division and square root round like scalar ones), so a
//! pixel gets the same bits as [`crate::cpu::trace_pixel`]. Branches become selects; the rare
//! lane whose interpolated normal is degenerate is shaded by the scalar code.

use glam::Vec3;

use super::packet::N;
use super::simd::simd_variants;
use crate::accel::Hit;
use crate::camera::Ray;
use crate::lights::LightModel;
use crate::packed::PackedScene;
use crate::shading;
use crate::texture::{self, RayCone};

/// The lane arrays of [`shade`], kept from packet to packet: zeroing them for every packet
/// (19 KiB) was a few per cent of an untextured frame. A lane's stale values are those of an
/// earlier hit (or the defaults), always valid inputs; every lane that is shaded is written
/// afresh, and `shade` resets what it accumulates.
#[cfg_attr(test, derive(Debug))]
pub struct ShadeLanes {
    v: [Lanes3; 3],
    nv: [Lanes3; 3],
    b: Lanes3,
    dir: Lanes3,
    colors: texture::BaseColorLanes<N>,
    acc: Lanes3,
    t: [f32; N],
    bias: [f32; N],
    has_uv: [bool; N],
    lod: [f32; N],
    albedo: Lanes3,
    pos: Lanes3,
    nrm: Lanes3,
    degenerate: [bool; N],
}

impl Default for ShadeLanes {
    fn default() -> Self {
        ShadeLanes {
            v: [[[0.0; N]; 3]; 3],
            nv: [[[0.0; N]; 3]; 3],
            b: [[0.0; N]; 3],
            dir: [[0.0; N]; 3],
            colors: texture::BaseColorLanes::default(),
            acc: [[0.0; N]; 3],
            t: [0.0; N],
            bias: [0.0; N],
            has_uv: [false; N],
            lod: [texture::NO_LOD; N],
            albedo: [[0.0; N]; 3],
            pos: [[0.0; N]; 3],
            nrm: [[0.0; N]; 3],
            degenerate: [false; N],
        }
    }
}

simd_variants! {
    /// Radiance of each ray of a packet: direct light at its hit, or the background for a miss
    /// ([`shade_lanes`], compiled for the widest vectors the CPU has).
    pub fn shade(
        geom: &PackedScene,
        rays: &[Ray],
        hits: &[Option<Hit>],
        cone: RayCone,
        lanes: &mut ShadeLanes,
        out: &mut [Vec3],
    ) {
        assert!(rays.len() <= N && hits.len() == rays.len() && out.len() == rays.len());
        shade_lanes(geom, rays, hits, cone, lanes, out)
    }
}

type Lanes3 = [[f32; N]; 3];

#[inline(always)]
fn shade_lanes(
    geom: &PackedScene,
    rays: &[Ray],
    hits: &[Option<Hit>],
    cone: RayCone,
    lanes: &mut ShadeLanes,
    out: &mut [Vec3],
) {
    // Gather: vertices, normals, barycentrics, directions and albedo per lane (misses and
    // unused lanes keep an earlier packet's values, overwritten at the end). Each lane's sum
    // starts from its emission below (L = L_e + Σ lights, as shading::shade).
    lanes.acc = [[0.0; N]; 3];
    lanes.colors.clear();
    match one_triangle(hits) {
        Some(slot) => gather_one(geom, rays, hits, slot, lanes),
        None => gather_each(geom, rays, hits, lanes),
    }
    let ShadeLanes {
        v,
        nv,
        b,
        dir,
        colors,
        acc,
        t,
        bias,
        has_uv,
        lod,
        albedo,
        pos,
        nrm,
        degenerate,
    } = lanes;
    // Every lane's level of detail at once ([`PackedScene::surface_lod`] lane by lane); none
    // when no lane's triangle has texture coordinates (an untextured scene).
    if !has_uv.iter().any(|&u| u) {
        *lod = [texture::NO_LOD; N];
    } else {
        for i in 0..N {
            let at = |x: &Lanes3| [x[0][i], x[1][i], x[2][i]];
            let l = texture::cone_lod(
                cone,
                t[i],
                [at(&v[0]), at(&v[1]), at(&v[2])],
                bias[i],
                at(dir),
            );
            lod[i] = if has_uv[i] { l } else { texture::NO_LOD };
        }
    }
    if geom.emits() {
        for (i, hit) in hits.iter().enumerate() {
            let Some(h) = hit else { continue };
            let e = geom.emission(&geom.triangles[h.slot as usize], h.bary, lod[i]);
            for c in 0..3 {
                acc[c][i] = e[c];
            }
        }
    }
    colors.resolve(&geom.textures, lod, albedo);
    // Position and normal: b0·x0 + b1·x1 + b2·x2, then normalise and face the ray.
    for i in 0..N {
        let mut n = [0.0f32; 3];
        for c in 0..3 {
            pos[c][i] = b[0][i] * v[0][c][i] + b[1][i] * v[1][c][i] + b[2][i] * v[2][c][i];
            n[c] = b[0][i] * nv[0][c][i] + b[1][i] * nv[1][c][i] + b[2][i] * nv[2][c][i];
        }
        let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        degenerate[i] = !(len > 0.0 && len.is_finite());
        let n = [n[0] / len, n[1] / len, n[2] / len];
        let away = n[0] * dir[0][i] + n[1] * dir[1][i] + n[2] * dir[2][i] > 0.0;
        for c in 0..3 {
            nrm[c][i] = if away { -n[c] } else { n[c] };
        }
    }
    for light in &geom.lights {
        let model = LightModel::<f32>::new(light);
        for i in 0..N {
            let at = |v: &Lanes3| [v[0][i], v[1][i], v[2][i]];
            let term = model.term(at(pos), at(nrm), at(albedo));
            for c in 0..3 {
                acc[c][i] += term[c];
            }
        }
    }
    // Every lane's sum first, then the misses and degenerate lanes over it: a `match` that
    // built each lane's Vec3 on the stack and copied it out read 8 bytes back from two 4-byte
    // stores, a store-forwarding stall on every lane (a tenth of textured shading's samples
    // under `ci/perf-cpu.sh` at e96e2d6).
    for (i, o) in out.iter_mut().enumerate() {
        *o = Vec3::new(acc[0][i], acc[1][i], acc[2][i]);
    }
    for (i, (ray, hit)) in rays.iter().zip(hits).enumerate() {
        match hit {
            None => out[i] = geom.background,
            Some(h) if degenerate[i] => {
                out[i] = shading::shade(geom, &shading::surface_point(geom, h, ray, cone))
            }
            Some(_) => {}
        }
    }
}

/// The slot of the triangle every lane of a full packet hit, if they all hit one.
#[inline(always)]
fn one_triangle(hits: &[Option<Hit>]) -> Option<u32> {
    let slot = hits.first()?.as_ref()?.slot;
    let same = hits
        .iter()
        .fold(true, |same, h| same & h.is_some_and(|h| h.slot == slot));
    (hits.len() == N && same).then_some(slot)
}

/// [`shade_lanes`]' gather, lane by lane: Δ is a marker for a triangle without texture
/// coordinates (level 0), and the corner normals come decoded (`PackedScene::shading_normals`).
#[inline(always)]
fn gather_each(geom: &PackedScene, rays: &[Ray], hits: &[Option<Hit>], lanes: &mut ShadeLanes) {
    let ShadeLanes {
        v,
        nv,
        b,
        dir,
        colors,
        t,
        bias,
        has_uv,
        ..
    } = lanes;
    for (i, (ray, hit)) in rays.iter().zip(hits).enumerate() {
        let Some(h) = hit else { continue };
        let tri = &geom.triangles[h.slot as usize];
        let normals = geom.shading_normals(tri);
        for (k, p) in [tri.v0, tri.v1, tri.v2].into_iter().enumerate() {
            for c in 0..3 {
                v[k][c][i] = p[c];
                nv[k][c][i] = normals[k][c];
            }
        }
        for c in 0..3 {
            b[c][i] = h.bary[c];
            dir[c][i] = ray.dir[c];
        }
        t[i] = h.t;
        let uv = geom.uv(tri);
        has_uv[i] = uv.is_some();
        if uv.is_some() {
            bias[i] = tri.lod_bias;
        }
        colors.set(
            i,
            &geom.textures,
            &geom.materials[tri.material as usize],
            uv.as_ref(),
            h.bary,
        );
    }
}

/// [`gather_each`] for a packet all of whose lanes hit triangle `slot` ([`one_triangle`]): the
/// triangle's data read once and copied to every lane, the texture coordinates interpolated
/// across the lanes ([`texture::BaseColorLanes::set_all`]); the same lane values.
#[inline(always)]
fn gather_one(
    geom: &PackedScene,
    rays: &[Ray],
    hits: &[Option<Hit>],
    slot: u32,
    lanes: &mut ShadeLanes,
) {
    let tri = &geom.triangles[slot as usize];
    let normals = geom.shading_normals(tri);
    for (k, p) in [tri.v0, tri.v1, tri.v2].into_iter().enumerate() {
        for c in 0..3 {
            lanes.v[k][c] = [p[c]; N];
            lanes.nv[k][c] = [normals[k][c]; N];
        }
    }
    for (i, (ray, hit)) in rays.iter().zip(hits).enumerate() {
        // Every lane hit (`one_triangle`); the default only spares an unwrap.
        let (bary, ht) = hit.map_or(([0.0; 3], 0.0), |h| (h.bary, h.t));
        for (c, &x) in bary.iter().enumerate() {
            lanes.b[c][i] = x;
            lanes.dir[c][i] = ray.dir[c];
        }
        lanes.t[i] = ht;
    }
    let uv = geom.uv(tri);
    lanes.has_uv = [uv.is_some(); N];
    if uv.is_some() {
        lanes.bias = [tri.lod_bias; N];
    }
    let m = &geom.materials[tri.material as usize];
    lanes
        .colors
        .set_all(&geom.textures, m, uv.as_ref(), &lanes.b);
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use glam::Vec3;

    use super::{gather_each, gather_one, one_triangle, ShadeLanes, N};
    use crate::accel::bvh::BvhPreset;
    use crate::accel::Hit;
    use crate::camera::Ray;
    use crate::packed::PackedScene;
    use crate::scene::{LoadOptions, Scene};

    /// A full packet on one triangle is gathered once for all lanes (`gather_one`): every lane
    /// array it fills equals the lane-by-lane gather's, on every triangle of the texture
    /// showcase (textured with a texture transform, untextured, nearest and wrapped samplers)
    /// and of the Cornell box (no texture coordinates).
    #[test]
    fn a_packet_on_one_triangle_gathers_what_each_lane_would() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        let load = |name: &str| {
            Scene::load_with(&root.join(name), &LoadOptions::default()).expect("a repo scene")
        };
        let mut showcase = load("scenes/texture-showcase.gltf");
        let t = showcase.materials[0].base_color_texture.as_mut().unwrap();
        t.transform = [[2.0, 0.5, 0.1], [-0.3, 1.5, 0.2]];
        let mut textured = 0;
        for scene in [showcase, load("scenes/cornell-box.gltf")] {
            let geom = PackedScene::new(&scene, BvhPreset::Fast);
            for slot in 0..geom.triangles.len() as u32 {
                // Lanes spread over the triangle, each ray from its own origin.
                let hits: Vec<Option<Hit>> = (0..N)
                    .map(|i| {
                        let (u, v) = ((i % 8) as f32 / 9.0, (i / 8) as f32 / 9.0);
                        let bary = [1.0 - u * 0.9 - v * 0.1, u * 0.9, v * 0.1];
                        let (t, prim) = (1.0 + i as f32, geom.triangles[slot as usize].prim);
                        Some(Hit {
                            t,
                            prim,
                            slot,
                            bary,
                        })
                    })
                    .collect();
                let rays: Vec<Ray> = (0..N)
                    .map(|i| Ray {
                        origin: Vec3::ZERO,
                        dir: Vec3::new(i as f32, 1.0, -2.0).normalize(),
                    })
                    .collect();
                assert_eq!(one_triangle(&hits), Some(slot));
                // Both over the stale lanes of an earlier packet on another triangle, as in a
                // render; compared by their printed values, which tell -0 from +0.
                let earlier = || {
                    let mut lanes = ShadeLanes::default();
                    let other = (slot + 1) % geom.triangles.len() as u32;
                    let stale: Vec<Option<Hit>> = hits
                        .iter()
                        .map(|h| {
                            h.map(|h| Hit {
                                t: h.t + 0.5,
                                slot: other,
                                bary: [h.bary[2], h.bary[0], h.bary[1]],
                                ..h
                            })
                        })
                        .collect();
                    let back: Vec<Ray> = rays.iter().rev().copied().collect();
                    gather_each(&geom, &back, &stale, &mut lanes);
                    lanes
                };
                let (mut one, mut each) = (earlier(), earlier());
                gather_one(&geom, &rays, &hits, slot, &mut one);
                gather_each(&geom, &rays, &hits, &mut each);
                assert_eq!(
                    format!("{one:?}"),
                    format!("{each:?}"),
                    "{}: triangle slot {slot}",
                    scene.source.display()
                );
                textured += one.colors.textured_lanes();
            }
        }
        assert!(textured > 0, "some lanes were textured");
    }

    /// Only a full packet whose lanes all hit one triangle takes the one-triangle gather.
    #[test]
    fn one_triangle_needs_every_lane_on_it() {
        let hit = |slot| {
            Some(Hit {
                t: 1.0,
                prim: slot,
                slot,
                bary: [1.0, 0.0, 0.0],
            })
        };
        let mut hits = vec![hit(3); N];
        assert_eq!(one_triangle(&hits), Some(3));
        assert_eq!(one_triangle(&hits[..N - 1]), None, "a partial packet");
        hits[N - 1] = hit(4);
        assert_eq!(one_triangle(&hits), None, "two triangles");
        hits[N - 1] = None;
        assert_eq!(one_triangle(&hits), None, "a miss");
        assert_eq!(one_triangle(&[]), None);
    }
}
