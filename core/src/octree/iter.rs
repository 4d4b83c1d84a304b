//! Leaf iteration over a key box, without allocation: a depth-first walk with
//! a fixed stack of 16 frames.

use super::key::{Key, TREE_DEPTH, cells_per_axis};
use super::tree::{Leaf, NONE, Node, UNKNOWN, known, leaf_bits};

#[derive(Clone, Copy, Debug, Default)]
struct Frame {
    /// The node whose children are being visited.
    node: Node,
    depth: u8,
    key: Key,
    next: u8,
}

/// Iterator over the leaves of an [`super::Octree`] that intersect a key box
/// (see [`super::Octree::leaves_in_box`]).
#[derive(Clone, Debug)]
pub struct Leaves<'a> {
    n: &'a [Node],
    min: Key,
    max: Key,
    max_depth: u8,
    stack: [Frame; TREE_DEPTH as usize],
    len: usize,
    root_pending: bool,
}

#[inline]
fn intersects(key: Key, depth: u8, min: &Key, max: &Key) -> bool {
    let span = cells_per_axis(depth) - 1;
    (0..3).all(|i| {
        let lo = u32::from(key.0[i]);
        lo <= u32::from(max.0[i]) && lo + span >= u32::from(min.0[i])
    })
}

impl<'a> Leaves<'a> {
    pub(crate) fn new(n: &'a [Node], min: Key, max: Key, max_depth: u8) -> Leaves<'a> {
        let ok = (0..3).all(|i| min.0[i] <= max.0[i]);
        Leaves {
            n,
            min,
            max,
            max_depth: max_depth.min(TREE_DEPTH),
            stack: [Frame::default(); TREE_DEPTH as usize],
            len: 0,
            root_pending: ok,
        }
    }

    pub(crate) fn empty(n: &'a [Node]) -> Leaves<'a> {
        let mut l = Leaves::new(n, Key([0; 3]), Key([0; 3]), TREE_DEPTH);
        l.root_pending = false;
        l
    }
}

impl Iterator for Leaves<'_> {
    type Item = Leaf;

    fn next(&mut self) -> Option<Leaf> {
        if self.root_pending {
            self.root_pending = false;
            let root = *self.n.first()?;
            let v = known(root.b)?;
            if root.a == NONE || self.max_depth == 0 {
                return Some(Leaf {
                    key: Key([0; 3]),
                    depth: 0,
                    log_odds: v,
                });
            }
            self.stack[0] = Frame {
                node: root,
                depth: 0,
                key: Key([0; 3]),
                next: 0,
            };
            self.len = 1;
        }
        while self.len > 0 {
            let top = &mut self.stack[self.len - 1];
            if top.next >= 8 {
                self.len -= 1;
                continue;
            }
            let j = top.next as usize;
            top.next += 1;
            let (node, d, key) = (top.node, top.depth, top.key);
            let ck = key.child(j, d);
            let cd = d + 1;
            if !intersects(ck, cd, &self.min, &self.max) {
                continue;
            }
            if cd == TREE_DEPTH {
                if let Some(v) = known(leaf_bits(self.n, node, j)) {
                    return Some(Leaf {
                        key: ck,
                        depth: cd,
                        log_odds: v,
                    });
                }
                continue;
            }
            let ch = self.n[node.a as usize + j];
            if ch.b == UNKNOWN {
                continue;
            }
            if ch.a == NONE || cd >= self.max_depth {
                return Some(Leaf {
                    key: ck,
                    depth: cd,
                    log_odds: f32::from_bits(ch.b),
                });
            }
            self.stack[self.len] = Frame {
                node: ch,
                depth: cd,
                key: ck,
                next: 0,
            };
            self.len += 1;
        }
        None
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::super::{Octree, OctreeConfig};
    use super::*;
    use std::vec;
    use std::vec::Vec;

    #[test]
    fn box_iteration_returns_exactly_the_intersecting_leaves() {
        let mut t = Octree::new(vec![Node::EMPTY; 100_000], OctreeConfig::new(0.01)).unwrap();
        let mut keys = Vec::new();
        let mut rng = crate::rng::Prng::new(3);
        for _ in 0..500 {
            let k = Key::new(
                30000 + rng.below(64) as u16,
                30000 + rng.below(64) as u16,
                30000 + rng.below(64) as u16,
            );
            t.integrate(k, true).unwrap();
            keys.push(k);
        }
        // A full free 8x8x8 block prunes to one depth-13 leaf.
        let blk = Key::new(40000, 40000, 40000).at_depth(13);
        for x in 0..8u16 {
            for y in 0..8u16 {
                for z in 0..8u16 {
                    t.integrate(Key::new(blk.0[0] + x, blk.0[1] + y, blk.0[2] + z), false)
                        .unwrap();
                }
            }
        }
        let all: Vec<Leaf> = t.leaves().collect();
        assert!(all.iter().any(|l| l.depth == 13 && l.key == blk));
        keys.sort();
        keys.dedup();
        assert_eq!(all.len(), keys.len() + 1);
        let lo = Key::new(30010, 30020, 30000);
        let hi = Key::new(30040, 30030, 30063);
        let inside: Vec<Leaf> = t.leaves_in_box(lo, hi).collect();
        let want = keys
            .iter()
            .filter(|k| (0..3).all(|i| k.0[i] >= lo.0[i] && k.0[i] <= hi.0[i]))
            .count();
        assert_eq!(inside.len(), want);
        for l in &inside {
            assert!((0..3).all(|i| l.key.0[i] >= lo.0[i] && l.key.0[i] <= hi.0[i]));
        }
        // A box touching one voxel of the pruned block reports the whole leaf.
        let one = Key::new(blk.0[0] + 3, blk.0[1] + 3, blk.0[2] + 3);
        let hit: Vec<Leaf> = t.leaves_in_box(one, one).collect();
        assert_eq!(hit.len(), 1);
        assert_eq!((hit[0].depth, hit[0].key), (13, blk));
        // Depth-limited iteration reports coarser nodes with their max value.
        let coarse: Vec<Leaf> = t
            .leaves_in_box_to_depth(Key([0; 3]), Key([u16::MAX; 3]), 10)
            .collect();
        assert!(coarse.iter().all(|l| l.depth <= 10));
        let m = t.log_odds_model();
        assert!(coarse.iter().any(|l| l.log_odds == m.hit));
        // Reversed box: nothing.
        assert_eq!(t.leaves_in_box(hi, lo).count(), 0);
    }
}
