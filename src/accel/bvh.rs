//! BVH construction (obvhs PLOC BVH2, Meister & Bittner 2018) and flattening into [`BvhNode`]s.

use std::time::Instant;

use glam::Vec3A;
use obvhs::bvh2::{leaf_collapser::collapse, reinsertion::ReinsertionOptimizer, Bvh2};
use obvhs::{aabb::Aabb, ploc::PlocBuilder, splits::split_aabbs_preset, BvhBuildParams};

use crate::layout::{BvhNode, INVALID_INDEX};

/// Deepest tree either engine can walk: the fixed traversal stack of the CPU and GPU engines.
pub const MAX_DEPTH: usize = 64;

/// Most triangles in a leaf by default (obvhs's presets allow 8): the same speed on the CPU
/// engine and about 5 % faster on lavapipe, whose lanes each run a leaf loop as long as the
/// longest lane's (Crytek Sponza, docs/design.md). [`BvhBuild::max_leaf`] chooses another.
pub const MAX_LEAF: u32 = 4;

/// How to build a BVH: an obvhs preset and the most triangles a leaf may hold.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct BvhBuild {
    pub preset: BvhPreset,
    /// 1 to 255 (obvhs's limit); default [`MAX_LEAF`].
    pub max_leaf: u32,
}

impl From<BvhPreset> for BvhBuild {
    fn from(preset: BvhPreset) -> BvhBuild {
        BvhBuild {
            preset,
            max_leaf: MAX_LEAF,
        }
    }
}

/// obvhs build presets, fastest build first.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum BvhPreset {
    Fastest,
    VeryFast,
    Fast,
    Medium,
    Slow,
}

impl BvhPreset {
    pub const ALL: [BvhPreset; 5] = [
        BvhPreset::Fastest,
        BvhPreset::VeryFast,
        BvhPreset::Fast,
        BvhPreset::Medium,
        BvhPreset::Slow,
    ];

    pub fn name(self) -> &'static str {
        match self {
            BvhPreset::Fastest => "fastest",
            BvhPreset::VeryFast => "very-fast",
            BvhPreset::Fast => "fast",
            BvhPreset::Medium => "medium",
            BvhPreset::Slow => "slow",
        }
    }

    /// obvhs's parameters of the preset, with leaves of at most `max_leaf` triangles.
    fn params(self, max_leaf: u32) -> BvhBuildParams {
        let mut p = match self {
            BvhPreset::Fastest => BvhBuildParams::fastest_build(),
            BvhPreset::VeryFast => BvhBuildParams::very_fast_build(),
            BvhPreset::Fast => BvhBuildParams::fast_build(),
            BvhPreset::Medium => BvhBuildParams::medium_build(),
            BvhPreset::Slow => BvhBuildParams::slow_build(),
        };
        p.max_prims_per_leaf = p.max_prims_per_leaf.min(max_leaf.clamp(1, 255));
        p
    }
}

impl std::str::FromStr for BvhPreset {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        BvhPreset::ALL
            .into_iter()
            .find(|p| p.name() == s)
            .ok_or_else(|| {
                format!("unknown BVH preset '{s}' (fastest, very-fast, fast, medium, slow)")
            })
    }
}

/// A flattened BVH: nodes (root at 0) and, for each slot of the leaf-ordered triangle array,
/// the index of the scene triangle it holds (a triangle may appear more than once when the
/// preset splits large triangles).
#[derive(Clone, Debug)]
pub struct FlatBvh {
    pub nodes: Vec<BvhNode>,
    pub leaf_order: Vec<u32>,
    pub depth: usize,
    /// The preset's tree was deeper than [`MAX_DEPTH`] and was replaced by a median tree.
    pub median_fallback: bool,
    pub build_seconds: f64,
}

const EMPTY_MIN: [f32; 3] = [f32::INFINITY; 3];
const EMPTY_MAX: [f32; 3] = [f32::NEG_INFINITY; 3];

/// obvhs's `build_bvh2_from_tris`, step for step, except that each box is first grown by a tiny
/// amount of its own ([`break_ties`]).
/// The triangles are freed once their boxes (and splits) are made: PLOC needs only the boxes.
fn build_bvh2(tris: Vec<obvhs::triangle::Triangle>, config: BvhBuildParams) -> Bvh2 {
    let mut aabbs: Vec<Aabb> = tris.iter().map(|t| t.aabb()).collect();
    let mut indices: Vec<u32> = (0..tris.len() as u32).collect();
    if config.pre_split {
        let areas = aabbs.iter().map(|b| b.half_area());
        let largest = areas.clone().fold(0.0f32, f32::max);
        let average = areas.sum::<f32>() / tris.len() as f32;
        split_aabbs_preset(&mut aabbs, &mut indices, &tris, average, largest);
    }
    drop(tris);
    break_ties(&mut aabbs);
    let mut bvh2 = PlocBuilder::with_capacity(aabbs.len()).build(
        config.ploc_search_distance,
        &aabbs,
        indices,
        config.sort_precision,
        config.search_depth_threshold,
    );
    bvh2.uses_spatial_splits = config.pre_split;
    let mut reinsertion = ReinsertionOptimizer::default();
    reinsertion.run(&mut bvh2, config.reinsertion_batch_ratio, None);
    collapse(
        &mut bvh2,
        config.max_prims_per_leaf.clamp(1, 255),
        config.collapse_traversal_cost,
    );
    reinsertion.run(
        &mut bvh2,
        config.reinsertion_batch_ratio * config.post_collapse_reinsertion_batch_ratio_multiplier,
        None,
    );
    bvh2
}

/// Grows every box by a tiny amount that differs from box to box (a few millionths of its
/// coordinates' magnitude, from a hash of its position in the list).
///
/// PLOC (Meister and Bittner 2018) merges two neighbours in the Morton order only when each is
/// the other's cheapest partner, and with a search distance of 1 a node picks its right
/// neighbour on a tie. In a row of equal, equally spaced triangles every pair costs the same, so
/// each pass merged one pair and the build was quadratic: the 524 289 triangles in a row of
/// `tests/gpu_engine.rs` took five minutes. Distinct growths make the
/// costs distinct. Growing keeps each box around its triangle, so traversal stays exact, and the
/// looser fit is far below anything a ray can tell apart.
fn break_ties(aabbs: &mut [Aabb]) {
    for (i, b) in aabbs.iter_mut().enumerate() {
        let magnitude = b.min.abs().max(b.max.abs()).max_element() + (b.max - b.min).max_element();
        // splitmix64's finaliser: a well-spread fraction in [0, 1) for each index.
        let mut h = (i as u64).wrapping_add(0x9e37_79b9_7f4a_7c15);
        h = (h ^ (h >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        h = (h ^ (h >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        h ^= h >> 31;
        let fraction = (h >> 40) as f32 / (1u64 << 24) as f32;
        let grow = (magnitude * (1.0 + fraction) * (1.0 / (1 << 18) as f32)).max(f32::MIN_POSITIVE);
        b.min -= Vec3A::splat(grow);
        b.max += Vec3A::splat(grow);
    }
}

/// A BVH2 of object-median splits along the longest centroid axis: depth at most
/// ⌈log₂(n / `max_leaf`)⌉ + 1, whatever the triangles. The fallback when a preset's tree would
/// be deeper than [`MAX_DEPTH`] (PLOC on exponentially spaced triangles builds a chain).
fn build_median_bvh2(tris: Vec<obvhs::triangle::Triangle>, max_leaf: u32) -> Bvh2 {
    let aabbs: Vec<Aabb> = tris.iter().map(|t| t.aabb()).collect();
    let count = tris.len();
    drop(tris);
    let mut bvh = Bvh2 {
        primitive_indices: (0..count as u32).collect(),
        ..Default::default()
    };
    bvh.nodes
        .push(obvhs::bvh2::node::Bvh2Node::new(Aabb::INVALID, 0, 0));
    // (node, first primitive, primitive count)
    let mut todo = vec![(0usize, 0usize, count)];
    while let Some((node, first, count)) = todo.pop() {
        let prims = &mut bvh.primitive_indices[first..first + count];
        let mut bounds = Aabb::INVALID;
        let mut centroids = Aabb::INVALID;
        for &p in prims.iter() {
            bounds = bounds.union(&aabbs[p as usize]);
            centroids.extend(aabbs[p as usize].center());
        }
        if count <= max_leaf.max(1) as usize {
            bvh.nodes[node] = obvhs::bvh2::node::Bvh2Node::new(bounds, count as u32, first as u32);
            continue;
        }
        let axis = centroids.largest_axis();
        let half = count / 2;
        prims.select_nth_unstable_by(half, |&a, &b| {
            let (ca, cb) = (aabbs[a as usize].center(), aabbs[b as usize].center());
            ca[axis].total_cmp(&cb[axis])
        });
        let child = bvh.nodes.len();
        bvh.nodes
            .push(obvhs::bvh2::node::Bvh2Node::new(Aabb::INVALID, 0, 0));
        bvh.nodes
            .push(obvhs::bvh2::node::Bvh2Node::new(Aabb::INVALID, 0, 0));
        bvh.nodes[node] = obvhs::bvh2::node::Bvh2Node::new(bounds, 0, child as u32);
        todo.push((child, first, half));
        todo.push((child + 1, first + half, count - half));
    }
    bvh
}

/// Builds a BVH over triangles given by their vertices. Its depth is at most [`MAX_DEPTH`]:
/// a preset's tree that is deeper is replaced by an object-median tree.
pub fn build(tris: &[[glam::Vec3; 3]], how: impl Into<BvhBuild>) -> FlatBvh {
    build_from(tris.len(), |i| tris[i], how)
}

/// As [`build`], over `count` triangles read through `tri` (no copy of the caller's positions
/// needs to outlive the call: the build keeps one only until the boxes are made).
pub fn build_from(
    count: usize,
    tri: impl Fn(usize) -> [glam::Vec3; 3] + Sync,
    how: impl Into<BvhBuild>,
) -> FlatBvh {
    let how = how.into();
    let start = Instant::now();
    let mut flat = build_with(count, &tri, |t| {
        build_bvh2(t, how.preset.params(how.max_leaf))
    });
    if flat.depth > MAX_DEPTH {
        flat = build_with(count, &tri, |t| build_median_bvh2(t, how.max_leaf));
        flat.median_fallback = true;
    }
    assert!(
        flat.depth <= MAX_DEPTH,
        "median BVH of depth {}",
        flat.depth
    );
    flat.build_seconds = start.elapsed().as_secs_f64();
    flat
}

/// Flattens the BVH2 that `bvh2_of` builds over the `count` triangles of `tri`.
fn build_with(
    count: usize,
    tri: &(impl Fn(usize) -> [glam::Vec3; 3] + Sync),
    bvh2_of: impl FnOnce(Vec<obvhs::triangle::Triangle>) -> Bvh2,
) -> FlatBvh {
    use rayon::prelude::*;
    if count == 0 {
        return FlatBvh {
            nodes: vec![BvhNode {
                left_min: EMPTY_MIN,
                left_child: INVALID_INDEX,
                left_max: EMPTY_MAX,
                left_count: 0,
                right_min: EMPTY_MIN,
                right_child: INVALID_INDEX,
                right_max: EMPTY_MAX,
                right_count: 0,
            }],
            leaf_order: vec![],
            depth: 1,
            median_fallback: false,
            build_seconds: 0.0,
        };
    }
    let ob_tris: Vec<obvhs::triangle::Triangle> = (0..count)
        .into_par_iter()
        .map(|i| {
            let t = tri(i);
            obvhs::triangle::Triangle {
                v0: t[0].into(),
                v1: t[1].into(),
                v2: t[2].into(),
            }
        })
        .collect();
    let bvh2 = bvh2_of(ob_tris);

    let mut nodes: Vec<BvhNode> = Vec::with_capacity(bvh2.nodes.len() / 2 + 1);
    let mut leaf_order: Vec<u32> = Vec::with_capacity(count);
    let src = &bvh2.nodes;
    let mut depth = 1;
    // (obvhs inner node, our node index, depth); children are written when the node is visited.
    let root = &src[0];
    if root.is_leaf() {
        let first = leaf_order.len() as u32;
        let r = root.first_index as usize..(root.first_index + root.prim_count) as usize;
        leaf_order.extend_from_slice(&bvh2.primitive_indices[r]);
        nodes.push(BvhNode {
            left_min: root.aabb().min.into(),
            left_child: first,
            left_max: root.aabb().max.into(),
            left_count: root.prim_count,
            right_min: EMPTY_MIN,
            right_child: INVALID_INDEX,
            right_max: EMPTY_MAX,
            right_count: 0,
        });
    } else {
        nodes.push(bytemuck::Zeroable::zeroed());
        let mut todo = vec![(0usize, 0usize, 1usize)];
        while let Some((s, d, level)) = todo.pop() {
            depth = depth.max(level);
            let first_child = src[s].first_index as usize;
            let mut slots = [(0u32, 0u32, Aabb::INVALID); 2];
            for (c, slot) in slots.iter_mut().enumerate() {
                let child = &src[first_child + c];
                if child.is_leaf() {
                    let first = leaf_order.len() as u32;
                    let r =
                        child.first_index as usize..(child.first_index + child.prim_count) as usize;
                    leaf_order.extend_from_slice(&bvh2.primitive_indices[r]);
                    *slot = (first, child.prim_count, *child.aabb());
                } else {
                    let idx = nodes.len();
                    nodes.push(bytemuck::Zeroable::zeroed());
                    todo.push((first_child + c, idx, level + 1));
                    *slot = (idx as u32, 0, *child.aabb());
                }
            }
            nodes[d] = BvhNode {
                left_min: slots[0].2.min.into(),
                left_child: slots[0].0,
                left_max: slots[0].2.max.into(),
                left_count: slots[0].1,
                right_min: slots[1].2.min.into(),
                right_child: slots[1].0,
                right_max: slots[1].2.max.into(),
                right_count: slots[1].1,
            };
        }
    }
    FlatBvh {
        nodes,
        leaf_order,
        depth,
        median_fallback: false,
        build_seconds: 0.0,
    }
}

impl FlatBvh {
    /// Checks the invariants both traversals rely on; returns a description of the first
    /// violation. `tris` are the scene triangles the BVH was built from.
    pub fn validate(&self, tris: &[[glam::Vec3; 3]]) -> Result<(), String> {
        if self.depth > MAX_DEPTH {
            return Err(format!("depth {} exceeds {MAX_DEPTH}", self.depth));
        }
        let mut seen = vec![false; tris.len()];
        for &p in &self.leaf_order {
            let p = p as usize;
            if p >= tris.len() {
                return Err(format!("leaf references triangle {p} of {}", tris.len()));
            }
            seen[p] = true;
        }
        if let Some(missing) = seen.iter().position(|s| !s) {
            return Err(format!("triangle {missing} is in no leaf"));
        }
        let mut visited = vec![false; self.nodes.len()];
        let mut stack = vec![(0usize, None::<Aabb>)];
        while let Some((n, parent_box)) = stack.pop() {
            if std::mem::replace(&mut visited[n], true) {
                return Err(format!("node {n} is reached twice"));
            }
            let node = &self.nodes[n];
            let slots = [
                (
                    node.left_min,
                    node.left_max,
                    node.left_child,
                    node.left_count,
                ),
                (
                    node.right_min,
                    node.right_max,
                    node.right_child,
                    node.right_count,
                ),
            ];
            for (min, max, child, count) in slots {
                let b = Aabb::new(Vec3A::from(min), Vec3A::from(max));
                if child == INVALID_INDEX {
                    if count != 0 {
                        return Err(format!("node {n}: empty slot with count {count}"));
                    }
                    continue;
                }
                if let Some(pb) = parent_box {
                    // Children are nested in the parent's slot box.
                    if (b.min.cmplt(pb.min) | b.max.cmpgt(pb.max)).any() {
                        return Err(format!("node {n}: child box leaves its parent's box"));
                    }
                }
                if count == 0 {
                    if child as usize >= self.nodes.len() {
                        return Err(format!("node {n}: child {child} out of range"));
                    }
                    stack.push((child as usize, Some(b)));
                } else {
                    let end = child as usize + count as usize;
                    if end > self.leaf_order.len() {
                        return Err(format!("node {n}: leaf range ends at {end}"));
                    }
                    // Without splits every triangle lies inside its leaf's box.
                    if self.leaf_order.len() == tris.len() {
                        for &p in &self.leaf_order[child as usize..end] {
                            for v in tris[p as usize] {
                                let v = Vec3A::from(v);
                                if (v.cmplt(b.min) | v.cmpgt(b.max)).any() {
                                    return Err(format!(
                                        "node {n}: triangle {p} outside its leaf box"
                                    ));
                                }
                            }
                        }
                    }
                }
            }
        }
        if let Some(unreached) = visited.iter().position(|v| !v) {
            return Err(format!("node {unreached} is unreachable"));
        }
        Ok(())
    }
}
