//! Numerically hard cases for the closest-hit query, shared by `tests/robustness.rs` and
//! `eyerays stress`: closed meshes that no ray from inside may leave, rays aimed exactly at
//! shared vertices and edges, at three placements (unit size at the origin, offset to 10⁴,
//! radius 10⁻³).

use std::collections::HashMap;

use glam::{DVec3, Vec3};

use crate::camera::Ray;

/// A small deterministic generator (PCG-style LCG), so every run traces the same rays.
#[derive(Clone, Debug)]
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Rng {
        Rng(seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1)
    }

    /// Uniform in [0, 1).
    pub fn next_f64(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }

    /// A uniform direction on the unit sphere.
    pub fn direction(&mut self) -> DVec3 {
        let z = 2.0 * self.next_f64() - 1.0;
        let phi = 2.0 * std::f64::consts::PI * self.next_f64();
        let r = (1.0 - z * z).max(0.0).sqrt();
        DVec3::new(r * phi.cos(), r * phi.sin(), z)
    }

    /// A uniform point in the ball of radius `r`.
    pub fn in_ball(&mut self, r: f64) -> DVec3 {
        self.direction() * r * self.next_f64().cbrt()
    }
}

/// An indexed, closed triangle mesh (shared vertices are one entry, so edges match bit for bit).
#[derive(Clone, Debug)]
pub struct Mesh {
    pub name: String,
    pub vertices: Vec<DVec3>,
    pub triangles: Vec<[u32; 3]>,
    /// Radius of a ball around the origin inside the mesh (unit placement).
    pub inner_radius: f64,
}

/// An icosphere of radius 1 with `subdivisions` levels (20·4ⁿ triangles).
pub fn icosphere(subdivisions: u32) -> Mesh {
    let t = (1.0 + 5f64.sqrt()) / 2.0;
    let mut v: Vec<DVec3> = [
        (-1.0, t, 0.0),
        (1.0, t, 0.0),
        (-1.0, -t, 0.0),
        (1.0, -t, 0.0),
        (0.0, -1.0, t),
        (0.0, 1.0, t),
        (0.0, -1.0, -t),
        (0.0, 1.0, -t),
        (t, 0.0, -1.0),
        (t, 0.0, 1.0),
        (-t, 0.0, -1.0),
        (-t, 0.0, 1.0),
    ]
    .iter()
    .map(|&(x, y, z)| DVec3::new(x, y, z).normalize())
    .collect();
    let mut f: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..subdivisions {
        let mut mid: HashMap<(u32, u32), u32> = HashMap::new();
        let mut midpoint = |a: u32, b: u32, v: &mut Vec<DVec3>| {
            *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
                v.push(((v[a as usize] + v[b as usize]) * 0.5).normalize());
                (v.len() - 1) as u32
            })
        };
        f = f
            .iter()
            .flat_map(|&[a, b, c]| {
                let ab = midpoint(a, b, &mut v);
                let bc = midpoint(b, c, &mut v);
                let ca = midpoint(c, a, &mut v);
                [[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]
            })
            .collect();
    }
    Mesh {
        name: format!("icosphere-{subdivisions}"),
        vertices: v,
        triangles: f,
        // Flat faces sit a little inside the unit sphere.
        inner_radius: 0.75,
    }
}

/// The cube [−1, 1]³ with each face split into an n×n grid of quads (12·n² triangles).
pub fn split_cube(n: u32) -> Mesh {
    let mut index: HashMap<[i64; 3], u32> = HashMap::new();
    let mut vertices = Vec::new();
    let mut vid = |p: [i64; 3], vertices: &mut Vec<DVec3>| {
        *index.entry(p).or_insert_with(|| {
            let s = |c: i64| c as f64 / n as f64 * 2.0 - 1.0;
            vertices.push(DVec3::new(s(p[0]), s(p[1]), s(p[2])));
            (vertices.len() - 1) as u32
        })
    };
    let n = n as i64;
    let mut triangles = Vec::new();
    for axis in 0..3 {
        for side in [0, n] {
            for i in 0..n {
                for j in 0..n {
                    let p = |a: i64, b: i64| {
                        let mut q = [0; 3];
                        q[axis] = side;
                        q[(axis + 1) % 3] = a;
                        q[(axis + 2) % 3] = b;
                        q
                    };
                    let c = [p(i, j), p(i + 1, j), p(i + 1, j + 1), p(i, j + 1)]
                        .map(|q| vid(q, &mut vertices));
                    triangles.push([c[0], c[1], c[2]]);
                    triangles.push([c[0], c[2], c[3]]);
                }
            }
        }
    }
    Mesh {
        name: format!("cube-{n}x{n}"),
        vertices,
        triangles,
        inner_radius: 0.9,
    }
}

/// Where a mesh is put: scaled by `scale` about the origin, then moved by `offset`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Placement {
    pub name: &'static str,
    pub scale: f64,
    pub offset: DVec3,
}

/// The three placements of the suite.
pub const PLACEMENTS: [Placement; 3] = [
    Placement {
        name: "unit at origin",
        scale: 1.0,
        offset: DVec3::ZERO,
    },
    Placement {
        name: "offset 1e4",
        scale: 1.0,
        offset: DVec3::splat(1e4),
    },
    Placement {
        name: "radius 1e-3",
        scale: 1e-3,
        offset: DVec3::ZERO,
    },
];

/// The mesh's vertices placed and rounded once to f32 (shared vertices stay identical).
pub fn placed_vertices(mesh: &Mesh, p: &Placement) -> Vec<Vec3> {
    mesh.vertices
        .iter()
        .map(|&v| (v * p.scale + p.offset).as_vec3())
        .collect()
}

/// The placed triangles as vertex triples.
pub fn placed_triangles(mesh: &Mesh, p: &Placement) -> Vec<[Vec3; 3]> {
    let v = placed_vertices(mesh, p);
    mesh.triangles
        .iter()
        .map(|t| t.map(|i| v[i as usize]))
        .collect()
}

/// Kinds of rays from inside a closed mesh.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RayKind {
    CentreRandom,
    InteriorRandom,
    CentreAtVertices,
    CentreAtEdgeMidpoints,
    InteriorAtVerticesAndEdges,
}

impl RayKind {
    pub const ALL: [RayKind; 5] = [
        RayKind::CentreRandom,
        RayKind::InteriorRandom,
        RayKind::CentreAtVertices,
        RayKind::CentreAtEdgeMidpoints,
        RayKind::InteriorAtVerticesAndEdges,
    ];

    pub fn name(self) -> &'static str {
        match self {
            RayKind::CentreRandom => "centre, random directions",
            RayKind::InteriorRandom => "interior points, random directions",
            RayKind::CentreAtVertices => "centre, aimed at every vertex",
            RayKind::CentreAtEdgeMidpoints => "centre, aimed at every edge midpoint",
            RayKind::InteriorAtVerticesAndEdges => {
                "interior points, aimed at vertices and edge midpoints"
            }
        }
    }
}

/// Up to `count` rays of `kind` from inside `mesh` at placement `p` (aimed rays cycle through
/// the targets; the aim is the f32 target minus the f32 origin).
pub fn rays(mesh: &Mesh, p: &Placement, kind: RayKind, count: usize, rng: &mut Rng) -> Vec<Ray> {
    let verts = placed_vertices(mesh, p);
    let centre = p.offset.as_vec3();
    let interior =
        |rng: &mut Rng| (rng.in_ball(mesh.inner_radius * p.scale * 0.95) + p.offset).as_vec3();
    let mut edges: Vec<(u32, u32)> = mesh
        .triangles
        .iter()
        .flat_map(|t| [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])])
        .map(|(a, b)| (a.min(b), a.max(b)))
        .collect();
    edges.sort_unstable();
    edges.dedup();
    let midpoint = |&(a, b): &(u32, u32)| {
        ((mesh.vertices[a as usize] + mesh.vertices[b as usize]) * 0.5 * p.scale + p.offset)
            .as_vec3()
    };
    let aim = |o: Vec3, t: Vec3| Ray {
        origin: o,
        dir: t - o,
    };
    match kind {
        RayKind::CentreRandom => (0..count)
            .map(|_| Ray {
                origin: centre,
                dir: rng.direction().as_vec3(),
            })
            .collect(),
        RayKind::InteriorRandom => (0..count)
            .map(|_| Ray {
                origin: interior(rng),
                dir: rng.direction().as_vec3(),
            })
            .collect(),
        RayKind::CentreAtVertices => verts.iter().take(count).map(|&v| aim(centre, v)).collect(),
        RayKind::CentreAtEdgeMidpoints => edges
            .iter()
            .take(count)
            .map(|e| aim(centre, midpoint(e)))
            .collect(),
        RayKind::InteriorAtVerticesAndEdges => {
            let targets: Vec<Vec3> = verts
                .iter()
                .copied()
                .chain(edges.iter().map(midpoint))
                .collect();
            (0..count)
                .map(|i| aim(interior(rng), targets[i % targets.len()]))
                .collect()
        }
    }
}

/// One row of the leak suite.
#[derive(Clone, Debug, PartialEq)]
pub struct LeakRow {
    pub mesh: String,
    pub placement: &'static str,
    pub kind: RayKind,
    pub rays: usize,
    /// Rays from inside that hit nothing.
    pub leaks: usize,
    /// Hits whose distance is NaN, infinite or not positive.
    pub bad_t: usize,
}

/// The closed meshes of the suite.
pub fn closed_meshes() -> Vec<Mesh> {
    vec![icosphere(3), icosphere(5), split_cube(16)]
}

/// Runs every mesh × placement × ray kind through `trace` (which gets the placed triangles,
/// once per mesh and placement, and the rays, and returns each ray's hit distance), with about
/// `rays_per_case` rays per row (aimed kinds are capped by their number of targets).
pub fn leak_suite(
    rays_per_case: usize,
    meshes: &[Mesh],
    mut trace: impl FnMut(&[[Vec3; 3]], &[Ray]) -> Vec<Option<f32>>,
) -> Vec<LeakRow> {
    let mut rows = Vec::new();
    let mut rng = Rng::new(2013);
    for mesh in meshes {
        for p in &PLACEMENTS {
            let tris = placed_triangles(mesh, p);
            let mut all = Vec::new();
            let mut spans = Vec::new();
            for kind in RayKind::ALL {
                let r = rays(mesh, p, kind, rays_per_case, &mut rng);
                spans.push((kind, all.len(), r.len()));
                all.extend(r);
            }
            let hits = trace(&tris, &all);
            assert_eq!(hits.len(), all.len());
            for (kind, start, n) in spans {
                let h = &hits[start..start + n];
                rows.push(LeakRow {
                    mesh: mesh.name.clone(),
                    placement: p.name,
                    kind,
                    rays: n,
                    leaks: h.iter().filter(|x| x.is_none()).count(),
                    bad_t: h
                        .iter()
                        .flatten()
                        .filter(|t| !(t.is_finite() && **t > 0.0))
                        .count(),
                });
            }
        }
    }
    rows
}
