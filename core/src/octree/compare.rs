//! Voxel-level comparison of two maps of the same resolution: how many
//! finest-level voxels each classifies as free, occupied or unknown, walking
//! both trees together (a pruned leaf counts for all the voxels it covers).
//! Used to check the projective integrator against the ray caster.

use super::key::{TREE_DEPTH, cells_per_axis};
use super::tree::{NONE, Node, Octree, known, leaf_bits};

/// Counts of finest-level voxels by their class in map A and map B.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Agreement {
    /// Free in both.
    pub both_free: u64,
    /// Occupied in both.
    pub both_occupied: u64,
    /// Free in A, occupied in B.
    pub free_occupied: u64,
    /// Occupied in A, free in B.
    pub occupied_free: u64,
    /// Free in A, unknown in B.
    pub free_unknown: u64,
    /// Occupied in A, unknown in B.
    pub occupied_unknown: u64,
    /// Unknown in A, free in B.
    pub unknown_free: u64,
    /// Unknown in A, occupied in B.
    pub unknown_occupied: u64,
}

impl Agreement {
    /// Voxels known in at least one map.
    pub fn touched(&self) -> u64 {
        self.both_free
            + self.both_occupied
            + self.free_occupied
            + self.occupied_free
            + self.free_unknown
            + self.occupied_unknown
            + self.unknown_free
            + self.unknown_occupied
    }

    /// Voxels with the same class in both maps (among those touched).
    pub fn agreeing(&self) -> u64 {
        self.both_free + self.both_occupied
    }

    /// `agreeing / touched` (1 when neither map knows anything).
    pub fn fraction(&self) -> f64 {
        let t = self.touched();
        if t == 0 {
            1.0
        } else {
            self.agreeing() as f64 / t as f64
        }
    }

    /// Voxels occupied in A or B.
    pub fn occupied_either(&self) -> u64 {
        self.both_occupied
            + self.free_occupied
            + self.occupied_free
            + self.occupied_unknown
            + self.unknown_occupied
    }
}

#[derive(Clone, Copy)]
enum View {
    Unknown,
    Leaf(f32),
    Block(Node),
}

struct Side<'a> {
    n: &'a [Node],
    occ: f32,
}

impl Side<'_> {
    fn slot(&self, node: Node) -> View {
        match known(node.b) {
            None => View::Unknown,
            Some(v) if node.a == NONE => View::Leaf(v),
            Some(_) => View::Block(node),
        }
    }

    fn child(&self, v: View, d: u8, j: usize) -> View {
        match v {
            View::Block(p) => {
                if d + 1 == TREE_DEPTH {
                    match known(leaf_bits(self.n, p, j)) {
                        None => View::Unknown,
                        Some(x) => View::Leaf(x),
                    }
                } else {
                    self.slot(self.n[p.a as usize + j])
                }
            }
            other => other,
        }
    }

    /// 0 unknown, 1 free, 2 occupied.
    fn class(&self, v: View) -> u8 {
        match v {
            View::Unknown => 0,
            View::Leaf(x) if x >= self.occ => 2,
            View::Leaf(_) => 1,
            View::Block(_) => 3,
        }
    }
}

fn rec(a: &Side<'_>, b: &Side<'_>, va: View, vb: View, d: u8, out: &mut Agreement) {
    let (ca, cb) = (a.class(va), b.class(vb));
    if ca == 0 && cb == 0 {
        return;
    }
    if ca != 3 && cb != 3 {
        let c = u64::from(cells_per_axis(d));
        let n = c * c * c;
        match (ca, cb) {
            (1, 1) => out.both_free += n,
            (2, 2) => out.both_occupied += n,
            (1, 2) => out.free_occupied += n,
            (2, 1) => out.occupied_free += n,
            (1, 0) => out.free_unknown += n,
            (2, 0) => out.occupied_unknown += n,
            (0, 1) => out.unknown_free += n,
            _ => out.unknown_occupied += n,
        }
        return;
    }
    for j in 0..8 {
        rec(a, b, a.child(va, d, j), b.child(vb, d, j), d + 1, out);
    }
}

/// Compares two maps voxel by voxel; `None` when their resolutions differ.
pub fn compare<A: AsRef<[Node]>, B: AsRef<[Node]>>(
    a: &Octree<A>,
    b: &Octree<B>,
) -> Option<Agreement> {
    if a.resolution() != b.resolution() {
        return None;
    }
    let sa = Side {
        n: a.nodes(),
        occ: a.log_odds_model().occupied,
    };
    let sb = Side {
        n: b.nodes(),
        occ: b.log_odds_model().occupied,
    };
    let mut out = Agreement::default();
    rec(&sa, &sb, sa.slot(sa.n[0]), sb.slot(sb.n[0]), 0, &mut out);
    Some(out)
}
