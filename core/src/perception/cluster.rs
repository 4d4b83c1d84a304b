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

use super::spatial::SpatialIndex;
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
    queue[tail] = seed as u32;
    tail += 1;
    let mut bad = false;
    while head < tail {
        let i = queue[head] as usize;
        head += 1;
        let p = positions(i);
        index.for_each_within(&p, radius, |j, _, _| {
            let j = j as usize;
            if j >= n {
                bad = true;
                return;
            }
            if labels[j] == UNSEEN {
                labels[j] = id;
                // Each point enters the queue once, so tail ≤ n.
                queue[tail] = j as u32;
                tail += 1;
            }
        });
        if bad {
            return Err(ClusterError::IndexMismatch);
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
    let mut rep = ClusterReport::default();
    // Pass 1: sizes, to know the largest component.
    labels.fill(UNSEEN);
    let mut id = 0u32;
    for i in 0..n {
        if labels[i] == UNSEEN {
            let s = fill(n, i, id, index, positions, cfg.radius, labels, queue)?;
            rep.largest = rep.largest.max(s);
            id += 1;
        }
    }
    rep.components = id;
    let keep_at =
        ((rep.largest as f32 * cfg.min_fraction) as u32).max(cfg.min_points.min(rep.largest));
    // Pass 2: refill each component, keeping the large ones. Components are
    // found in the same order, so their sizes are recomputed here rather than
    // stored (no per-component storage is needed).
    labels.fill(UNSEEN);
    const KEEP: u32 = u32::MAX - 1;
    const DROP: u32 = u32::MAX - 2;
    for i in 0..n {
        if labels[i] == UNSEEN {
            let s = fill(n, i, KEEP, index, positions, cfg.radius, labels, queue)?;
            if s < keep_at {
                for &q in queue[..s as usize].iter() {
                    labels[q as usize] = DROP;
                }
            } else {
                rep.kept_components += 1;
                rep.kept_points += s;
            }
        }
    }
    for l in labels.iter_mut() {
        *l = (*l == KEEP) as u32;
    }
    Ok(rep)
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
