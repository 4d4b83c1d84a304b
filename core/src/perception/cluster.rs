//! Euclidean clustering of Γ: keeps the object, drops stray specks.
//!
//! Segmentation leaves a few isolated points — table noise near the edge of
//! the workspace crop box, flying pixels — that belong to no object. A handful
//! of them is enough to blow up the bounding box of Γ (and with it Λ_object,
//! the voxels information gain is computed over) and to offer the grasp
//! planner surfaces that are not there. Points are linked when closer than
//! `radius`; the connected components (single-linkage clusters, as in PCL's
//! `EuclideanClusterExtraction`) with at least `min_fraction` of the largest
//! component's points are kept, so several real objects all survive.
//!
//! Caller-owned storage: one `u32` label and one `u32` queue slot per point.

use super::spatial::{IndexEntry, SpatialIndex};
use crate::math::Vec3;

/// Cluster-filter parameters.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ClusterConfig {
    /// Link distance, metres.
    pub radius: f32,
    /// A component is kept when it has at least this fraction of the largest
    /// component's points…
    pub min_fraction: f32,
    /// …and at least this many points.
    pub min_points: u32,
}

impl Default for ClusterConfig {
    fn default() -> Self {
        ClusterConfig {
            radius: 0.01,
            min_fraction: 0.05,
            min_points: 30,
        }
    }
}

/// What the filter found.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ClusterReport {
    /// Connected components.
    pub components: u32,
    /// Components kept.
    pub kept_components: u32,
    /// Points in kept components.
    pub kept_points: u32,
    /// Points of the largest component.
    pub largest: u32,
}

/// Errors of the filter.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ClusterError {
    /// `labels` or `queue` is shorter than the point set.
    Storage,
    /// The index does not cover the points (an index entry names a point
    /// outside the set).
    IndexMismatch,
}

impl core::fmt::Display for ClusterError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            ClusterError::Storage => "cluster storage shorter than the point set",
            ClusterError::IndexMismatch => "spatial index does not match the points",
        })
    }
}

impl core::error::Error for ClusterError {}

const UNSEEN: u32 = u32::MAX;

/// Flood-fills the component of `seed` with label `id`; returns its size.
#[allow(clippy::too_many_arguments)]
fn fill(
    n: usize,
    seed: usize,
    id: u32,
    index: &SpatialIndex<'_>,
    positions: &dyn Fn(usize) -> Vec3,
    radius: f32,
    labels: &mut [u32],
    queue: &mut [u32],
) -> Result<u32, ClusterError> {
    let mut head = 0usize;
    let mut tail = 0usize;
    labels[seed] = id;
    let Some(slot) = queue.get_mut(tail) else {
        return Err(ClusterError::Storage);
    };
    *slot = seed as u32;
    tail += 1;
    let mut bad = None;
    while head < tail {
        let i = queue[head] as usize;
        head += 1;
        let p = positions(i);
        index.for_each_within(&p, radius, |j, _, _| {
            let j = j as usize;
            if j >= n {
                bad = Some(ClusterError::IndexMismatch);
                return;
            }
            if labels[j] == UNSEEN {
                labels[j] = id;
                // Each point enters the queue once: the queue holds the
                // component (the caller leaves room for every unlabelled
                // point).
                match queue.get_mut(tail) {
                    Some(slot) => *slot = j as u32,
                    None => bad = Some(ClusterError::Storage),
                }
                tail += 1;
            }
        });
        if let Some(e) = bad {
            return Err(e);
        }
    }
    Ok(tail as u32)
}

/// Labels the `n` points (positions by index, indexed by `index`) by
/// component and marks those to keep: on return `labels[i]` is 1 for a kept
/// point and 0 otherwise.
pub fn filter_clusters(
    n: usize,
    positions: &dyn Fn(usize) -> Vec3,
    index: &SpatialIndex<'_>,
    cfg: &ClusterConfig,
    labels: &mut [u32],
    queue: &mut [u32],
) -> Result<ClusterReport, ClusterError> {
    if labels.len() < n || queue.len() < n {
        return Err(ClusterError::Storage);
    }
    let labels = &mut labels[..n];
    let queue = &mut queue[..n];
    // Cells no wider than radius/√3 (with a margin for rounding) link all of
    // their points: then union–find over cells gives the same components as
    // the flood fill, testing pairs only between neighbouring cells and only
    // until one pair links them. Cells far smaller than the radius would
    // make too many neighbours; those, and a radius that is not finite,
    // take the flood fill.
    let cell = index.cell_size();
    if cfg.radius.is_finite() && cell * 1.7330 < cfg.radius && cfg.radius < cell * 6.0 {
        return by_cells(n, index, cfg, labels, queue);
    }
    let mut rep = ClusterReport::default();
    // One pass labels every point with its component's number, found in
    // order. Component c's size goes to queue[n − 1 − c]: the fill of
    // component c needs at most as many queue slots as points are still
    // unlabelled, n − (points of the c components before it) ≤ n − c, so it
    // gets queue[..n − c] and the sizes stay clear of it.
    labels.fill(UNSEEN);
    let mut id = 0u32;
    for i in 0..n {
        if labels[i] == UNSEEN {
            let room = n - id as usize;
            let s = fill(
                n,
                i,
                id,
                index,
                positions,
                cfg.radius,
                labels,
                &mut queue[..room],
            )?;
            rep.largest = rep.largest.max(s);
            match room.checked_sub(1).and_then(|k| queue.get_mut(k)) {
                Some(slot) => *slot = s,
                None => return Err(ClusterError::Storage),
            }
            id += 1;
        }
    }
    rep.components = id;
    let keep_at = keep_at(rep.largest, cfg);
    let size = |c: u32| {
        queue
            .get(n.wrapping_sub(1 + c as usize))
            .copied()
            .unwrap_or(0)
    };
    for c in 0..id {
        let s = size(c);
        if s >= keep_at {
            rep.kept_components += 1;
            rep.kept_points += s;
        }
    }
    for l in labels.iter_mut() {
        *l = (size(*l) >= keep_at) as u32;
    }
    Ok(rep)
}

/// Smallest size of a kept component, given the largest's.
fn keep_at(largest: u32, cfg: &ClusterConfig) -> u32 {
    ((largest as f32 * cfg.min_fraction) as u32).max(cfg.min_points.min(largest))
}

/// The root of `i`'s set in the parent array `parent` (halving the path).
fn find(parent: &mut [u32], mut i: u32) -> u32 {
    loop {
        let p = parent[i as usize];
        if p == i {
            return i;
        }
        let g = parent[p as usize];
        parent[i as usize] = g;
        i = g;
    }
}

/// [`filter_clusters`] by union–find over the index's cells (cells at most
/// radius/√3 wide, so each cell's points are linked): the same components
/// (the link test is the flood fill's, `|p − q|² ≤ r²`, symmetric bit for
/// bit), so the same labels and report. `labels` holds the parents, `queue`
/// the sizes.
fn by_cells(
    n: usize,
    index: &SpatialIndex<'_>,
    cfg: &ClusterConfig,
    labels: &mut [u32],
    queue: &mut [u32],
) -> Result<ClusterReport, ClusterError> {
    for (i, l) in labels.iter_mut().enumerate() {
        *l = i as u32;
    }
    if index.entries().iter().any(|e| e.idx as usize >= n) {
        return Err(ClusterError::IndexMismatch);
    }
    let r2 = cfg.radius * cfg.radius;
    // Cell pairs are skipped by their gap with some slack: a point can round
    // into a neighbouring cell.
    let reach = r2 * 1.001 + 1e-12;
    let cell = index.cell_size();
    // Cells up to m apart can hold linked points.
    let m = (cfg.radius / cell) as i64 + 2;
    let [nx, ny, nz] = index.dims();
    // Squared gap between cells d apart along an axis.
    let gap = |d: i64| {
        let g = (d.abs() - 1).max(0) as f32 * cell;
        g * g
    };
    for z in 0..nz {
        for y in 0..ny {
            for x in 0..nx {
                let a = index.cell_entries(x, y, z);
                let Some(first) = a.first() else {
                    continue;
                };
                // A cell's points are linked to each other.
                let ra = find(labels, first.idx);
                for e in &a[1..] {
                    let re = find(labels, e.idx);
                    if re != ra {
                        labels[re as usize] = ra;
                    }
                }
                // Neighbouring cells after this one in storage order.
                for dz in 0..=m {
                    let gz = gap(dz);
                    if gz > reach {
                        break;
                    }
                    for dy in -m..=m {
                        if dz == 0 && dy < 0 {
                            continue;
                        }
                        let gy = gz + gap(dy);
                        if gy > reach {
                            continue;
                        }
                        for dx in -m..=m {
                            if dz == 0 && dy == 0 && dx <= 0 {
                                continue;
                            }
                            if gy + gap(dx) > reach {
                                continue;
                            }
                            let (bx, by, bz) = (x as i64 + dx, y as i64 + dy, z as i64 + dz);
                            if bx < 0 || by < 0 {
                                continue;
                            }
                            // Empty past the grid's far faces.
                            let b = index.cell_entries(bx as u32, by as u32, bz as u32);
                            let Some(bf) = b.first() else {
                                continue;
                            };
                            let ra = find(labels, first.idx);
                            let rb = find(labels, bf.idx);
                            if ra == rb || !linked(a, b, r2) {
                                continue;
                            }
                            labels[rb as usize] = ra;
                        }
                    }
                }
            }
        }
    }
    // Roots everywhere, then sizes by root.
    for i in 0..n as u32 {
        labels[i as usize] = find(labels, i);
    }
    queue.fill(0);
    for &l in labels.iter() {
        queue[l as usize] += 1;
    }
    let mut rep = ClusterReport::default();
    for (i, &l) in labels.iter().enumerate() {
        if l as usize == i {
            rep.components += 1;
            rep.largest = rep.largest.max(queue[i]);
        }
    }
    let keep = keep_at(rep.largest, cfg);
    for (i, &l) in labels.iter().enumerate() {
        if l as usize == i && queue[i] >= keep {
            rep.kept_components += 1;
            rep.kept_points += queue[i];
        }
    }
    for l in labels.iter_mut() {
        *l = (queue[*l as usize] >= keep) as u32;
    }
    Ok(rep)
}

/// Whether some point of `a` is within `√r2` of some point of `b` (the flood
/// fill's test).
fn linked(a: &[IndexEntry], b: &[IndexEntry], r2: f32) -> bool {
    a.iter().any(|p| {
        b.iter().any(|q| {
            let dx = q.p.x - p.p.x;
            let dy = q.p.y - p.p.y;
            let dz = q.p.z - p.p.z;
            dx * dx + dy * dy + dz * dz <= r2
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::perception::spatial::IndexEntry;

    extern crate std;
    use std::vec::Vec;

    #[test]
    fn keeps_objects_drops_specks() {
        let mut pts: Vec<Vec3> = Vec::new();
        // Object A: a 5 cm square patch at 2 mm spacing (676 points).
        for i in 0..26 {
            for j in 0..26 {
                pts.push(Vec3::new(i as f32 * 0.002, j as f32 * 0.002, 0.05));
            }
        }
        // Object B, 20 cm away: a 2 cm patch (121 points) — kept (≥ 5 %).
        for i in 0..11 {
            for j in 0..11 {
                pts.push(Vec3::new(0.2 + i as f32 * 0.002, j as f32 * 0.002, 0.05));
            }
        }
        // Specks: three clumps of 4 points — dropped.
        for c in 0..3 {
            for k in 0..4 {
                pts.push(Vec3::new(-0.2, 0.1 * c as f32, 0.001 * k as f32));
            }
        }
        let n = pts.len();
        let mut starts = std::vec![0u32; SpatialIndex::starts_len_for(n)];
        let mut entries = std::vec![IndexEntry::default(); n];
        let idx =
            SpatialIndex::build(pts.iter().copied(), 0.005, &mut starts, &mut entries).unwrap();
        let mut labels = std::vec![0u32; n];
        let mut queue = std::vec![0u32; n];
        let p = |i: usize| pts[i];
        let rep = filter_clusters(
            n,
            &p,
            &idx,
            &ClusterConfig::default(),
            &mut labels,
            &mut queue,
        )
        .unwrap();
        assert_eq!(rep.components, 5);
        assert_eq!(rep.largest, 676);
        assert_eq!(rep.kept_components, 2);
        assert_eq!(rep.kept_points, 676 + 121);
        assert!(labels[..797].iter().all(|&l| l == 1));
        assert!(labels[797..].iter().all(|&l| l == 0));
        // Too little storage is an error, not a panic.
        assert_eq!(
            filter_clusters(
                n,
                &p,
                &idx,
                &ClusterConfig::default(),
                &mut labels[..3],
                &mut queue
            ),
            Err(ClusterError::Storage)
        );
    }

    /// The components by brute force: union–find over every pair closer
    /// than the radius.
    fn components_by_pairs(pts: &[Vec3], r: f32) -> Vec<usize> {
        fn root(p: &mut [usize], mut i: usize) -> usize {
            while p[i] != i {
                p[i] = p[p[i]];
                i = p[i];
            }
            i
        }
        let mut parent: Vec<usize> = (0..pts.len()).collect();
        for i in 0..pts.len() {
            for j in i + 1..pts.len() {
                if (pts[i] - pts[j]).norm_squared() <= r * r {
                    let (a, b) = (root(&mut parent, i), root(&mut parent, j));
                    parent[a] = b;
                }
            }
        }
        (0..pts.len()).map(|i| root(&mut parent, i)).collect()
    }

    #[test]
    fn keeps_exactly_the_components_a_pairwise_search_finds_large_enough() {
        let mut rng = crate::rng::Prng::new(3);
        for trial in 0..20 {
            // Clumps of random sizes and spreads, some touching, and strays.
            let mut pts: Vec<Vec3> = Vec::new();
            for _ in 0..(2 + trial % 5) {
                let c = Vec3::new(
                    rng.uniform(-0.1, 0.1),
                    rng.uniform(-0.1, 0.1),
                    rng.uniform(0.0, 0.1),
                );
                let spread = rng.uniform(0.002, 0.03);
                for _ in 0..rng.below(300) {
                    let d = Vec3::new(rng.normal(), rng.normal(), rng.normal()) * spread;
                    pts.push(c + d);
                }
            }
            for _ in 0..rng.below(40) {
                pts.push(Vec3::new(
                    rng.uniform(-0.2, 0.2),
                    rng.uniform(-0.2, 0.2),
                    rng.uniform(0.0, 0.2),
                ));
            }
            let n = pts.len();
            let cfg = ClusterConfig::default();
            let mut starts = std::vec![0u32; SpatialIndex::starts_len_for(n)];
            let mut entries = std::vec![IndexEntry::default(); n];
            // Cells of half the radius take the union–find over cells; of the
            // radius, the flood fill.
            let cell = if trial % 2 == 0 { 0.5 } else { 1.0 } * cfg.radius;
            let idx =
                SpatialIndex::build(pts.iter().copied(), cell, &mut starts, &mut entries).unwrap();
            let mut labels = std::vec![7u32; n];
            let mut queue = std::vec![7u32; n];
            let p = |i: usize| pts[i];
            let rep = filter_clusters(n, &p, &idx, &cfg, &mut labels, &mut queue).unwrap();

            let roots = components_by_pairs(&pts, cfg.radius);
            let size = |r: usize| roots.iter().filter(|&&x| x == r).count() as u32;
            let mut distinct = roots.clone();
            distinct.sort_unstable();
            distinct.dedup();
            let largest = distinct.iter().map(|&r| size(r)).max().unwrap_or(0);
            let keep_at =
                ((largest as f32 * cfg.min_fraction) as u32).max(cfg.min_points.min(largest));
            assert_eq!(rep.components as usize, distinct.len(), "trial {trial}");
            assert_eq!(rep.largest, largest, "trial {trial}");
            let kept: Vec<usize> = distinct
                .iter()
                .copied()
                .filter(|&r| size(r) >= keep_at)
                .collect();
            assert_eq!(rep.kept_components as usize, kept.len(), "trial {trial}");
            assert_eq!(
                rep.kept_points,
                kept.iter().map(|&r| size(r)).sum::<u32>(),
                "trial {trial}"
            );
            for i in 0..n {
                assert_eq!(
                    labels[i],
                    kept.contains(&roots[i]) as u32,
                    "trial {trial} point {i}"
                );
            }
        }
    }

    #[test]
    fn isolated_pairs_link_exactly_within_the_radius_in_any_direction() {
        // Pairs 0.5–1.1 radii apart in random directions, each pair far from
        // the others: a pair is one component exactly when its distance is
        // within the radius, whichever cells its points fall in (up to three
        // cells apart per axis at half-radius cells).
        let mut rng = crate::rng::Prng::new(11);
        let cfg = ClusterConfig {
            radius: 0.01,
            min_fraction: 0.0,
            min_points: 2,
        };
        for cell in [0.5, 0.55, 1.0] {
            let mut pts: Vec<Vec3> = Vec::new();
            for i in 0..400 {
                let base = Vec3::new((i % 20) as f32, (i / 20) as f32, (i % 7) as f32) * 0.04;
                let d = Vec3::new(rng.normal(), rng.normal(), rng.normal()).normalize();
                pts.push(base);
                pts.push(base + d * (cfg.radius * rng.uniform(0.5, 1.1)));
            }
            let n = pts.len();
            let mut starts = std::vec![0u32; 1 << 21];
            let mut entries = std::vec![IndexEntry::default(); n];
            let idx = SpatialIndex::build(
                pts.iter().copied(),
                cell * cfg.radius,
                &mut starts,
                &mut entries,
            )
            .unwrap();
            // The cells asked for (not enlarged to fit the table).
            assert!((idx.cell_size() - cell * cfg.radius).abs() < 1e-6);
            let mut labels = std::vec![0u32; n];
            let mut queue = std::vec![0u32; n];
            let p = |i: usize| pts[i];
            let rep = filter_clusters(n, &p, &idx, &cfg, &mut labels, &mut queue).unwrap();
            let mut linked = 0;
            for k in 0..n / 2 {
                let d = pts[2 * k + 1] - pts[2 * k];
                let want = (d.x * d.x + d.y * d.y + d.z * d.z <= cfg.radius * cfg.radius) as u32;
                assert_eq!(labels[2 * k], want, "cell {cell} pair {k}");
                assert_eq!(labels[2 * k + 1], want, "cell {cell} pair {k}");
                linked += want;
            }
            assert!(linked > 100 && linked < 350, "{linked}");
            assert_eq!(rep.components, n as u32 - linked, "cell {cell}");
        }
    }

    #[test]
    fn any_radius_and_cell_size_gives_the_same_components() {
        // Fine cells (many neighbours: the flood fill), cells for the
        // union–find, and an infinite radius (everything linked) must agree
        // with the pairwise search and not panic.
        let mut rng = crate::rng::Prng::new(5);
        let pts: Vec<Vec3> = (0..300)
            .map(|_| {
                Vec3::new(
                    rng.uniform(0.0, 0.08),
                    rng.uniform(0.0, 0.08),
                    rng.uniform(0.0, 0.02),
                )
            })
            .collect();
        let n = pts.len();
        let p = |i: usize| pts[i];
        for (radius, cell) in [(0.01, 0.0005), (0.01, 0.005), (f32::INFINITY, 0.005)] {
            let cfg = ClusterConfig {
                radius,
                min_fraction: 0.0,
                min_points: 1,
            };
            let mut starts = std::vec![0u32; 1 << 22];
            let mut entries = std::vec![IndexEntry::default(); n];
            let idx =
                SpatialIndex::build(pts.iter().copied(), cell, &mut starts, &mut entries).unwrap();
            let (mut labels, mut queue) = (std::vec![0u32; n], std::vec![0u32; n]);
            let rep = filter_clusters(n, &p, &idx, &cfg, &mut labels, &mut queue).unwrap();
            let roots = components_by_pairs(&pts, radius);
            let mut distinct = roots.clone();
            distinct.sort_unstable();
            distinct.dedup();
            assert_eq!(rep.components as usize, distinct.len(), "{radius} {cell}");
            assert_eq!(rep.kept_points, n as u32);
        }
    }

    #[test]
    fn empty_set_is_fine() {
        let pts: [Vec3; 0] = [];
        let mut starts = std::vec![0u32; SpatialIndex::starts_len_for(0)];
        let mut entries: [IndexEntry; 0] = [];
        let idx =
            SpatialIndex::build(pts.iter().copied(), 0.005, &mut starts, &mut entries).unwrap();
        let p = |_: usize| Vec3::zeros();
        let rep =
            filter_clusters(0, &p, &idx, &ClusterConfig::default(), &mut [], &mut []).unwrap();
        assert_eq!(rep, ClusterReport::default());
    }
}
