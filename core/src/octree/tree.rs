//! The fixed-capacity occupancy octree Λ: a pool of 8-byte index-linked nodes
//! in caller-owned storage, with OctoMap's update, pruning and query semantics.
//!
//! ## Layout
//! The pool is a slice of [`Node`]s (8 bytes, `align 4`). Slot 0 is the root.
//! Every other cell belongs to a *block* holding the children of one node:
//!
//! - an **inner block** is 8 consecutive nodes, one per child of a node at
//!   depth 0..=14; each child slot holds `(first index of its own children's
//!   block or NONE, log-odds bits)`;
//! - the 8 voxels (depth 16) under a depth-15 node live in a **compact
//!   block** of one cell while they hold at most two distinct known values
//!   (2 bits per voxel: unknown / the node's own value, which is their
//!   maximum / the value stored in the cell) — always the case after a
//!   single scan — and in a **full block** of 4 cells (8 `f32`) otherwise.
//!   The depth-15 slot's index carries a tag bit telling which.
//!
//! An unknown child is a reserved NaN bit pattern. Freed blocks (after
//! pruning) go on one free list per block size (8, 4, 1 cells); a larger free
//! block is split when a smaller one is needed. Bytes in use are
//! `8 · (1 + 8 · inner + 4 · full + compact)`.
//!
//! ## Invariants
//! A slot with children has at least one known child and holds the maximum of
//! its known children's log-odds (OctoMap's `updateOccupancyChildren`). Every
//! update path ends by *canonicalising* the nodes it passed: a node whose eight
//! children are known, childless and equal is pruned to a leaf holding that
//! value (OctoMap's `pruneNode`); a node left without known children returns to
//! unknown. When an allocation fails midway, the same canonicalisation runs on
//! the way out, so the tree is valid and every voxel is either fully updated
//! or untouched.

use super::key::{Grid, GridError, Key, TREE_DEPTH, cells_per_axis};
use super::params::{LogOddsModel, OccupancyParams, ParamError, bernoulli_entropy, probability};
use crate::math::Vec3;
use crate::snapshot::{Reader, SnapshotError, Writer};

/// "No children" in a slot's index field.
pub(crate) const NONE: u32 = u32::MAX;
/// "Unknown" in a value field: a NaN that no arithmetic on finite values makes.
pub(crate) const UNKNOWN: u32 = 0x7FC0_5A5A;

/// One 8-byte cell of the node pool (see the module docs for its two uses).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Node {
    pub(crate) a: u32,
    pub(crate) b: u32,
}

impl Node {
    /// An unused / unknown node. Pools may start with any content: the tree
    /// initialises every block it hands out.
    pub const EMPTY: Node = Node {
        a: NONE,
        b: UNKNOWN,
    };
}

impl Default for Node {
    fn default() -> Self {
        Node::EMPTY
    }
}

/// Errors of octree operations.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OctreeError {
    /// The node pool is full. The tree is valid; the operation that failed
    /// was not applied (or, for a scan, applied in part, see the integrators).
    OutOfNodes,
    /// The storage holds fewer than [`Octree::MIN_NODES`] nodes.
    StorageTooSmall,
    /// The storage holds 2³¹ nodes (16 GiB) or more.
    StorageTooLarge,
    /// Bad resolution.
    Grid(GridError),
    /// Bad occupancy probabilities.
    Params(ParamError),
    /// A point outside the addressable range, or not finite.
    OutOfRange,
}

impl core::fmt::Display for OctreeError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            OctreeError::OutOfNodes => f.write_str("octree node pool exhausted"),
            OctreeError::StorageTooSmall => f.write_str("octree storage too small"),
            OctreeError::StorageTooLarge => f.write_str("octree storage exceeds 32-bit indexing"),
            OctreeError::Grid(e) => write!(f, "{e}"),
            OctreeError::Params(e) => write!(f, "{e}"),
            OctreeError::OutOfRange => f.write_str("point outside the octree's addressable range"),
        }
    }
}

impl core::error::Error for OctreeError {}

impl From<GridError> for OctreeError {
    fn from(e: GridError) -> Self {
        OctreeError::Grid(e)
    }
}

impl From<ParamError> for OctreeError {
    fn from(e: ParamError) -> Self {
        OctreeError::Params(e)
    }
}

/// Occupancy state of a voxel.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Occupancy {
    /// Not in the map.
    Unknown,
    /// Known and below the occupancy threshold.
    Free,
    /// Known and at or above the occupancy threshold.
    Occupied,
}

/// A leaf of the tree (a voxel at depth 16, or a pruned node covering
/// `8^(16 − depth)` voxels of equal value).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Leaf {
    /// Key of the leaf's minimum-corner voxel.
    pub key: Key,
    /// Depth (16 = a single voxel).
    pub depth: u8,
    /// Log-odds of every voxel the leaf covers.
    pub log_odds: f32,
}

impl Leaf {
    /// Voxels per axis the leaf covers.
    pub fn cells_per_axis(&self) -> u32 {
        cells_per_axis(self.depth)
    }

    /// Number of finest-level voxels the leaf covers.
    pub fn voxel_count(&self) -> u64 {
        let c = u64::from(self.cells_per_axis());
        c * c * c
    }

    /// True when the leaf covers `key`.
    pub fn contains(&self, key: Key) -> bool {
        key.at_depth(self.depth) == self.key
    }
}

/// A node found by [`Octree::search_depth`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NodeInfo {
    /// Minimum-corner key.
    pub key: Key,
    /// Depth of the node.
    pub depth: u8,
    /// Log-odds: the node's own for a leaf, the maximum over its children
    /// otherwise.
    pub log_odds: f32,
    /// True when the node has no children.
    pub is_leaf: bool,
}

/// Construction parameters of an octree.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct OctreeConfig {
    /// Voxel edge in metres.
    pub resolution: f64,
    /// Sensor model.
    pub occupancy: OccupancyParams,
}

impl OctreeConfig {
    /// OctoMap's default sensor model at `resolution`.
    pub fn new(resolution: f64) -> OctreeConfig {
        OctreeConfig {
            resolution,
            occupancy: OccupancyParams::default(),
        }
    }
}

/// Allocator state of the pool.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Alloc {
    bump: u32,
    free8: u32,
    free4: u32,
    free1: u32,
    /// Live inner blocks (8 cells).
    pub(crate) inner: u32,
    /// Live full leaf blocks (4 cells).
    pub(crate) full: u32,
    /// Live compact leaf blocks (1 cell).
    pub(crate) compact: u32,
}

impl Alloc {
    fn new() -> Alloc {
        Alloc {
            bump: 1,
            free8: NONE,
            free4: NONE,
            free1: NONE,
            inner: 0,
            full: 0,
            compact: 0,
        }
    }
}

/// Checks a pool read from outside (a checkpoint) before the tree trusts it.
///
/// Every index reached from the root must leave room for its block inside
/// the first `al.bump` cells, every value reached must be unknown or finite,
/// the live-block counters must equal the blocks reached, and the free lists
/// must be chains of blocks inside the pool whose cells, with the live ones
/// and the root, add up to `bump` (the allocator's invariant). The work is
/// bounded by `bump`: a walk stops as soon as it has reached more blocks than
/// the counters (or the pool) allow, so a cycle or a shared block cannot make
/// it, or any later traversal, run away. Blocks are not checked for overlap
/// (that needs a bitmap the size of the pool): an overlap can make the map
/// wrong, never an index go out of range.
fn pool_is_consistent(n: &[Node], al: &Alloc) -> bool {
    let bump = al.bump as usize;
    if bump == 0 || bump > n.len() {
        return false;
    }
    let value_ok = |bits: u32| bits == UNKNOWN || f32::from_bits(bits).is_finite();
    // The first cell of a block of `size` cells at `a`, when it fits.
    let block = |a: u32, size: usize| -> Option<usize> {
        let a = a as usize;
        (a >= 1 && a.checked_add(size)? <= bump).then_some(a)
    };
    if !value_ok(n[0].b) {
        return false;
    }
    let (mut inner, mut full, mut compact) = (0u32, 0u32, 0u32);
    // Depth-first over the slots that have children: at most 7 siblings
    // wait on each of the 15 inner levels, plus the 8 just pushed.
    let mut stack = [(0u32, 0u8); 7 * 15 + 8];
    let mut len = 1;
    while len > 0 {
        len -= 1;
        let (s, d) = stack[len];
        let a = n[s as usize].a;
        if a == NONE {
            continue;
        }
        if d < TREE_DEPTH - 1 {
            inner += 1;
            let Some(c) = block(a, 8).filter(|_| inner <= al.inner) else {
                return false;
            };
            for j in 0..8 {
                let ch = n[c + j];
                if !value_ok(ch.b) {
                    return false;
                }
                if ch.a != NONE {
                    let Some(slot) = stack.get_mut(len) else {
                        return false;
                    };
                    *slot = ((c + j) as u32, d + 1);
                    len += 1;
                }
            }
        } else if a & COMPACT != 0 {
            compact += 1;
            match block(a & !COMPACT, 1).filter(|_| compact <= al.compact) {
                Some(c) if value_ok(n[c].b) => {}
                _ => return false,
            }
        } else {
            full += 1;
            match block(a, 4).filter(|_| full <= al.full) {
                Some(c) if n[c..c + 4].iter().all(|v| value_ok(v.a) && value_ok(v.b)) => {}
                _ => return false,
            }
        }
    }
    if (inner, full, compact) != (al.inner, al.full, al.compact) {
        return false;
    }
    let mut cells = 1 + 8 * u64::from(inner) + 4 * u64::from(full) + u64::from(compact);
    for (head, size) in [(al.free8, 8), (al.free4, 4), (al.free1, 1)] {
        let mut b = head;
        while b != NONE {
            let Some(c) = block(b, size) else {
                return false;
            };
            cells += size as u64;
            if cells > bump as u64 {
                return false;
            }
            b = n[c].a;
        }
    }
    cells == bump as u64
}

/// Mutable view of the pool plus the model: the engine every update runs on.
pub(crate) struct Ctx<'p> {
    pub(crate) n: &'p mut [Node],
    pub(crate) al: &'p mut Alloc,
    pub(crate) lo: LogOddsModel,
}

/// Tag in a depth-15 slot's index: its voxels are in a compact block.
pub(crate) const COMPACT: u32 = 1 << 31;

/// Log-odds bits of voxel `j` under the depth-15 slot `p` (which has a block).
///
/// A *full* block is 4 cells holding the 8 values. A *compact* block is one
/// cell: 2 bits per voxel in `a` (0 unknown, 1 the slot's own value — the
/// maximum —, 2 the value in `b`), used while the voxels hold at most two
/// distinct known values (always so after one scan).
#[inline(always)]
pub(crate) fn leaf_bits(n: &[Node], p: Node, j: usize) -> u32 {
    if p.a & COMPACT != 0 {
        let blk = n[(p.a & !COMPACT) as usize];
        match (blk.a >> (2 * j)) & 3 {
            1 => p.b,
            2 => blk.b,
            _ => UNKNOWN,
        }
    } else {
        let node = n[p.a as usize + (j >> 1)];
        if j & 1 == 0 { node.a } else { node.b }
    }
}

/// All eight voxel values under a depth-15 slot: decoded from its block, its
/// own value repeated for a pruned leaf, unknown for an unknown slot.
#[inline]
pub(crate) fn leaf_values(n: &[Node], p: Node) -> [u32; 8] {
    if p.a == NONE {
        return [p.b; 8];
    }
    let mut v = [UNKNOWN; 8];
    if p.a & COMPACT != 0 {
        let blk = n[(p.a & !COMPACT) as usize];
        for (j, x) in v.iter_mut().enumerate() {
            *x = match (blk.a >> (2 * j)) & 3 {
                1 => p.b,
                2 => blk.b,
                _ => UNKNOWN,
            };
        }
    } else {
        let b = p.a as usize;
        for (j, x) in v.iter_mut().enumerate() {
            let node = n[b + (j >> 1)];
            *x = if j & 1 == 0 { node.a } else { node.b };
        }
    }
    v
}

#[inline(always)]
pub(crate) fn known(bits: u32) -> Option<f32> {
    if bits == UNKNOWN {
        None
    } else {
        Some(f32::from_bits(bits))
    }
}

/// What a sweep decides for one node (see [`Ctx::sweep`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Verdict {
    /// Leave the node's voxels alone.
    Skip,
    /// Every voxel of the node is crossed by a ray: one miss each.
    Miss,
    /// The voxel holds a ray endpoint: one hit (voxels only).
    Hit,
    /// Decide per child; the byte is a hint handed to the children.
    Split(u8),
}

/// Classifier driving a top-down sweep.
pub(crate) trait Sweep {
    /// Classifies the node at `depth` whose minimum-corner key is `key`; at
    /// depth 16 it must not return `Split`.
    fn classify(&mut self, key: Key, depth: u8, hint: u8) -> Verdict;

    /// Classifies the eight voxels of the depth-15 node `key` at once (after
    /// `classify(key, 15, _)` returned `Split(hint)`); `out[j]` is child `j`'s
    /// verdict, never `Split`.
    fn classify_voxels(&mut self, key: Key, hint: u8, out: &mut [Verdict; 8]) {
        for (j, o) in out.iter_mut().enumerate() {
            *o = self.classify(key.child(j, TREE_DEPTH - 1), TREE_DEPTH, hint);
        }
    }
}

/// Voxels updated by a sweep so far.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SweepCount {
    /// Finest-level voxels given a miss.
    pub free_voxels: u64,
    /// Voxels given a hit.
    pub occupied_voxels: u64,
}

impl<'p> Ctx<'p> {
    fn pop_free(&mut self, list: u8) -> Option<u32> {
        let head = match list {
            8 => &mut self.al.free8,
            4 => &mut self.al.free4,
            _ => &mut self.al.free1,
        };
        if *head == NONE {
            return None;
        }
        let b = *head;
        *head = self.n[b as usize].a;
        Some(b)
    }

    fn push_free(&mut self, b: u32, list: u8) {
        let head = match list {
            8 => &mut self.al.free8,
            4 => &mut self.al.free4,
            _ => &mut self.al.free1,
        };
        self.n[b as usize].a = *head;
        *head = b;
    }

    /// `size` contiguous cells (8, 4 or 1): from the free list of that size,
    /// fresh pool, or by splitting a larger free block.
    fn alloc(&mut self, size: u8) -> Option<u32> {
        if let Some(b) = self.pop_free(size) {
            return Some(b);
        }
        if (self.n.len() as u64) >= u64::from(self.al.bump) + u64::from(size) {
            let b = self.al.bump;
            self.al.bump += u32::from(size);
            return Some(b);
        }
        match size {
            1 => {
                let b = self.alloc(4)?;
                for k in 1..4 {
                    self.push_free(b + k, 1);
                }
                Some(b)
            }
            4 => {
                let b = self.pop_free(8)?;
                self.push_free(b + 4, 4);
                Some(b)
            }
            _ => None,
        }
    }

    fn alloc_inner(&mut self) -> Option<u32> {
        let b = self.alloc(8)?;
        self.n[b as usize..b as usize + 8].fill(Node::EMPTY);
        self.al.inner += 1;
        Some(b)
    }

    fn free_inner(&mut self, b: u32) {
        self.push_free(b, 8);
        self.al.inner -= 1;
    }

    /// Releases the voxel block of a depth-15 slot index.
    fn free_leaves(&mut self, a: u32) {
        if a == NONE {
            return;
        }
        if a & COMPACT != 0 {
            self.push_free(a & !COMPACT, 1);
            self.al.compact -= 1;
        } else {
            self.push_free(a, 4);
            self.al.full -= 1;
        }
    }

    /// Stores the eight voxel values of the depth-15 slot `s`, choosing the
    /// block: none (all unknown, or — with `prune` — all known and equal: the
    /// slot becomes a leaf), compact (at most two distinct values) or full.
    /// Only a switch from compact (or none) to full, or from none to compact,
    /// allocates; when that fails nothing changes. Rewriting a slot's own
    /// values never allocates.
    pub(crate) fn store_leaves(
        &mut self,
        s: u32,
        vals: &[u32; 8],
        prune: bool,
    ) -> Result<(), OctreeError> {
        let old = self.n[s as usize].a;
        let mut count = 0u32;
        let mut max = -f32::MAX;
        let mut a_bits = UNKNOWN;
        let mut b_bits = UNKNOWN;
        let mut distinct = 0u32;
        let mut equal = true;
        let mut first = 0.0f32;
        for &x in vals {
            let Some(v) = known(x) else { continue };
            if count == 0 {
                first = v;
            } else if v != first {
                equal = false;
            }
            count += 1;
            if v > max {
                max = v;
            }
            if x != a_bits && x != b_bits {
                distinct += 1;
                if a_bits == UNKNOWN {
                    a_bits = x;
                } else {
                    b_bits = x;
                }
            }
        }
        if count == 0 {
            self.free_leaves(old);
            self.n[s as usize] = Node::EMPTY;
            return Ok(());
        }
        if prune && count == 8 && equal {
            self.free_leaves(old);
            self.n[s as usize] = Node {
                a: NONE,
                b: first.to_bits(),
            };
            return Ok(());
        }
        let max_bits = max.to_bits();
        if distinct <= 2 {
            // The block holds the other value; the slot holds the maximum.
            let other = if a_bits == max_bits { b_bits } else { a_bits };
            let blk = if old != NONE && old & COMPACT != 0 {
                old & !COMPACT
            } else if old != NONE {
                // Full to compact in place: keep the first cell, free the rest.
                for k in 1..4 {
                    self.push_free(old + k, 1);
                }
                self.al.full -= 1;
                self.al.compact += 1;
                old
            } else {
                let b = self.alloc(1).ok_or(OctreeError::OutOfNodes)?;
                self.al.compact += 1;
                b
            };
            let mut codes = 0u32;
            for (j, &x) in vals.iter().enumerate() {
                let c = if x == UNKNOWN {
                    0
                } else if x == max_bits {
                    1
                } else {
                    2
                };
                codes |= c << (2 * j);
            }
            self.n[blk as usize] = Node {
                a: codes,
                b: if distinct == 2 { other } else { UNKNOWN },
            };
            self.n[s as usize] = Node {
                a: blk | COMPACT,
                b: max_bits,
            };
            return Ok(());
        }
        let blk = if old != NONE && old & COMPACT == 0 {
            old
        } else {
            let b = self.alloc(4).ok_or(OctreeError::OutOfNodes)?;
            self.al.full += 1;
            if old != NONE {
                self.push_free(old & !COMPACT, 1);
                self.al.compact -= 1;
            }
            b
        };
        for m in 0..4 {
            self.n[blk as usize + m] = Node {
                a: vals[2 * m],
                b: vals[2 * m + 1],
            };
        }
        self.n[s as usize] = Node {
            a: blk,
            b: max_bits,
        };
        Ok(())
    }

    /// Restores the invariants of slot `s` (depth `d` < 16) after its children
    /// changed: prune, forget, or recompute the maximum.
    pub(crate) fn canonicalize(&mut self, s: u32, d: u8) {
        let c = self.n[s as usize].a;
        if c == NONE {
            return;
        }
        if d + 1 == TREE_DEPTH {
            let vals = leaf_values(self.n, self.n[s as usize]);
            // Same values: never needs a new block.
            let _ = self.store_leaves(s, &vals, true);
            return;
        }
        let mut count = 0u32;
        let mut max = -f32::MAX;
        let mut first = 0.0f32;
        let mut equal = true;
        let mut all_leaves = true;
        for j in 0..8 {
            let ch = self.n[c as usize + j];
            if let Some(v) = known(ch.b) {
                if count == 0 {
                    first = v;
                } else if v != first {
                    equal = false;
                }
                if v > max {
                    max = v;
                }
                if ch.a != NONE {
                    all_leaves = false;
                }
                count += 1;
            }
        }
        if count == 0 {
            self.free_inner(c);
            self.n[s as usize] = Node::EMPTY;
        } else if count == 8 && all_leaves && equal {
            self.free_inner(c);
            self.n[s as usize] = Node {
                a: NONE,
                b: first.to_bits(),
            };
        } else {
            self.n[s as usize].b = max.to_bits();
        }
    }

    /// Gives slot `s` (depth `d` < 15) a child block, expanding a pruned leaf
    /// into eight copies of itself (OctoMap's `expandNode`).
    fn ensure_children(&mut self, s: u32) -> Result<u32, OctreeError> {
        let node = self.n[s as usize];
        if node.a != NONE {
            return Ok(node.a);
        }
        let b = self.alloc_inner().ok_or(OctreeError::OutOfNodes)?;
        if node.b != UNKNOWN {
            self.n[b as usize..b as usize + 8].fill(Node { a: NONE, b: node.b });
        }
        self.n[s as usize].a = b;
        Ok(b)
    }

    /// Applies `delta` to every voxel under slot `s` (depth `d` ≤ 15; unknown
    /// voxels become known), adding the voxels updated to `done`. Voxels of a
    /// depth-15 node whose values need a bigger block than the pool has are
    /// left as they were (`OutOfNodes`); every other voxel is updated.
    pub(crate) fn update_subtree(
        &mut self,
        s: u32,
        d: u8,
        delta: f32,
        done: &mut u64,
    ) -> Result<(), OctreeError> {
        let node = self.n[s as usize];
        if node.a == NONE {
            self.n[s as usize].b = self.lo.update(known(node.b), delta).to_bits();
            let c = u64::from(cells_per_axis(d));
            *done += c * c * c;
            return Ok(());
        }
        if d + 1 == TREE_DEPTH {
            let mut vals = leaf_values(self.n, node);
            for x in vals.iter_mut() {
                *x = self.lo.update(known(*x), delta).to_bits();
            }
            self.store_leaves(s, &vals, true)?;
            *done += 8;
            return Ok(());
        }
        let mut r = Ok(());
        for j in 0..8 {
            if let Err(e) = self.update_subtree(node.a + j as u32, d + 1, delta, done) {
                r = Err(e);
            }
        }
        self.canonicalize(s, d);
        r
    }

    /// OctoMap's `updateNode(key, delta)` without lazy evaluation (`set`:
    /// `setNodeValue`): descend, creating or expanding nodes, update the voxel,
    /// canonicalise upwards.
    fn update_voxel(&mut self, key: Key, delta: f32, set: bool) -> Result<f32, OctreeError> {
        let mut path = [0u32; TREE_DEPTH as usize];
        let mut s = 0u32;
        let mut depth_reached = 0usize;
        let mut result = Err(OctreeError::OutOfNodes);
        for d in 0..TREE_DEPTH - 1 {
            path[d as usize] = s;
            match self.ensure_children(s) {
                Ok(b) => {
                    depth_reached = d as usize + 1;
                    s = b + key.child_index(d) as u32;
                }
                Err(e) => {
                    result = Err(e);
                    break;
                }
            }
        }
        if depth_reached == TREE_DEPTH as usize - 1 {
            let mut vals = leaf_values(self.n, self.n[s as usize]);
            let j = key.child_index(TREE_DEPTH - 1);
            let v = if set {
                self.lo.clamp(delta)
            } else {
                self.lo.update(known(vals[j]), delta)
            };
            vals[j] = v.to_bits();
            result = self.store_leaves(s, &vals, true).map(|()| v);
        }
        for d in (0..depth_reached).rev() {
            self.canonicalize(path[d], d as u8);
        }
        result
    }

    pub(crate) fn update_key(&mut self, key: Key, delta: f32) -> Result<f32, OctreeError> {
        self.update_voxel(key, delta, false)
    }

    /// Sets one voxel's log-odds (clamped), like OctoMap's `setNodeValue`.
    pub(crate) fn set_key(&mut self, key: Key, value: f32) -> Result<f32, OctreeError> {
        self.update_voxel(key, value, true)
    }

    /// Top-down sweep from the root driven by `sw`. On pool exhaustion the
    /// sweep stops; every node on the way out is canonicalised.
    pub(crate) fn sweep<W: Sweep>(
        &mut self,
        sw: &mut W,
        count: &mut SweepCount,
    ) -> Result<(), OctreeError> {
        self.sweep_node(0, 0, Key([0, 0, 0]), 0, sw, count)
    }

    fn sweep_node<W: Sweep>(
        &mut self,
        s: u32,
        d: u8,
        key: Key,
        hint: u8,
        sw: &mut W,
        count: &mut SweepCount,
    ) -> Result<(), OctreeError> {
        match sw.classify(key, d, hint) {
            Verdict::Skip => Ok(()),
            Verdict::Miss => self.update_subtree(s, d, self.lo.miss, &mut count.free_voxels),
            Verdict::Hit => self.update_subtree(s, d, self.lo.hit, &mut count.occupied_voxels),
            Verdict::Split(h) if d + 1 == TREE_DEPTH => {
                let mut v = [Verdict::Skip; 8];
                sw.classify_voxels(key, h, &mut v);
                if v.iter().all(|x| *x == Verdict::Skip) {
                    return Ok(());
                }
                let mut vals = leaf_values(self.n, self.n[s as usize]);
                let (mut free, mut occ) = (0u64, 0u64);
                for (x, verdict) in vals.iter_mut().zip(v) {
                    let delta = match verdict {
                        Verdict::Miss => {
                            free += 1;
                            self.lo.miss
                        }
                        Verdict::Hit => {
                            occ += 1;
                            self.lo.hit
                        }
                        _ => continue,
                    };
                    *x = self.lo.update(known(*x), delta).to_bits();
                }
                self.store_leaves(s, &vals, true)?;
                count.free_voxels += free;
                count.occupied_voxels += occ;
                Ok(())
            }
            Verdict::Split(h) => {
                let b = self.ensure_children(s)?;
                let mut r = Ok(());
                for j in 0..8 {
                    r = self.sweep_node(b + j as u32, d + 1, key.child(j, d), h, sw, count);
                    if r.is_err() {
                        break;
                    }
                }
                self.canonicalize(s, d);
                r
            }
        }
    }

    /// A fresh inner block (all unknown) for a node at depth `d` < 15.
    pub(crate) fn alloc_children(&mut self) -> Option<u32> {
        self.alloc_inner()
    }

    /// Sets slot `s` (with an inner block) to the maximum of its known
    /// children, without pruning.
    pub(crate) fn set_max_of_children(&mut self, s: u32) {
        let c = self.n[s as usize].a;
        let mut max = -f32::MAX;
        for j in 0..8 {
            if let Some(v) = known(self.n[c as usize + j].b) {
                if v > max {
                    max = v;
                }
            }
        }
        self.n[s as usize].b = max.to_bits();
    }

    /// Canonicalises the whole subtree under `s` bottom-up.
    fn prune_rec(&mut self, s: u32, d: u8) {
        let c = self.n[s as usize].a;
        if c == NONE {
            return;
        }
        if d + 1 < TREE_DEPTH {
            for j in 0..8 {
                self.prune_rec(c + j as u32, d + 1);
            }
        }
        self.canonicalize(s, d);
    }
}

/// The occupancy octree Λ over caller-owned storage `S` (a `&mut [Node]`, a
/// `Vec<Node>`, a `[Node; N]`…). See the module docs of [`crate::octree`].
pub struct Octree<S> {
    pub(crate) pool: S,
    pub(crate) grid: Grid,
    pub(crate) params: OccupancyParams,
    pub(crate) lo: LogOddsModel,
    pub(crate) al: Alloc,
}

impl Octree<&mut [Node]> {
    /// Moves the tree out, leaving in `self` a husk with no pool, which must
    /// not be used until the tree is moved back in (its lookups index the
    /// empty pool). For lending the map to another thread while the rest of
    /// its owner is in use (`ActiveVision`'s frame integration).
    pub(crate) fn take(&mut self) -> Self {
        let tree = Octree {
            pool: core::mem::take(&mut self.pool),
            grid: self.grid,
            params: self.params,
            lo: self.lo,
            al: self.al,
        };
        self.al = Alloc::new();
        tree
    }
}

impl<S: AsRef<[Node]> + AsMut<[Node]>> Octree<S> {
    /// Smallest usable pool: the root and one block.
    pub const MIN_NODES: usize = 9;

    /// An empty tree over `storage` (its contents are ignored).
    pub fn new(mut storage: S, config: OctreeConfig) -> Result<Self, OctreeError> {
        let grid = Grid::new(config.resolution)?;
        let lo = LogOddsModel::new(&config.occupancy)?;
        let len = storage.as_ref().len();
        if len < Self::MIN_NODES {
            return Err(OctreeError::StorageTooSmall);
        }
        if len >= COMPACT as usize {
            return Err(OctreeError::StorageTooLarge);
        }
        storage.as_mut()[0] = Node::EMPTY;
        Ok(Octree {
            pool: storage,
            grid,
            params: config.occupancy,
            lo,
            al: Alloc::new(),
        })
    }

    /// Empties the tree (keeps the storage and configuration).
    pub fn clear(&mut self) {
        self.pool.as_mut()[0] = Node::EMPTY;
        self.al = Alloc::new();
    }

    /// Writes the tree into a checkpoint: its configuration, the allocator
    /// and the used part of the pool, node for node (the free lists live in
    /// the pool), so [`Octree::restore`] rebuilds it bit for bit.
    pub fn save(&self, w: &mut Writer<'_>) -> Result<(), SnapshotError> {
        let used = self.al.bump as usize;
        let pool = self.pool.as_ref();
        let nodes = pool.get(..used).ok_or(SnapshotError::Malformed)?;
        w.put(&self.grid.resolution())?;
        w.put(&self.params)?;
        let a = &self.al;
        for v in [
            a.bump, a.free8, a.free4, a.free1, a.inner, a.full, a.compact,
        ] {
            w.put_u32(v)?;
        }
        for n in nodes {
            w.put_u32(n.a)?;
            w.put_u32(n.b)?;
        }
        Ok(())
    }

    /// Reads back what [`Octree::save`] wrote. The snapshot must have the
    /// same resolution and sensor model and fit the pool
    /// ([`SnapshotError::Mismatch`] otherwise). On `Err` the tree is emptied.
    pub fn restore(&mut self, r: &mut Reader<'_>) -> Result<(), SnapshotError> {
        let res = self.try_restore(r);
        if res.is_err() {
            self.clear();
        }
        res
    }

    fn try_restore(&mut self, r: &mut Reader<'_>) -> Result<(), SnapshotError> {
        let resolution: f64 = r.take()?;
        let params: OccupancyParams = r.take()?;
        if resolution.to_bits() != self.grid.resolution().to_bits() || params != self.params {
            return Err(SnapshotError::Mismatch);
        }
        let cap = self.pool.as_ref().len();
        let mut f = [0u32; 7];
        for v in f.iter_mut() {
            *v = r.take_u32()?;
        }
        let [bump, free8, free4, free1, inner, full, compact] = f;
        if bump == 0 || bump as usize > cap {
            return Err(SnapshotError::Mismatch);
        }
        // Every link must stay inside the used part of the pool.
        for l in [free8, free4, free1] {
            if l != NONE && l >= bump {
                return Err(SnapshotError::Malformed);
            }
        }
        let bytes = r.take_bytes(bump as usize * 8)?;
        let pool = self.pool.as_mut();
        for (n, b) in pool.iter_mut().zip(bytes.chunks_exact(8)) {
            n.a = u32::from_le_bytes([b[0], b[1], b[2], b[3]]);
            n.b = u32::from_le_bytes([b[4], b[5], b[6], b[7]]);
        }
        let al = Alloc {
            bump,
            free8,
            free4,
            free1,
            inner,
            full,
            compact,
        };
        // The nodes' links are indices every traversal follows unchecked:
        // believe them only once they form a tree inside the pool.
        if !pool_is_consistent(pool, &al) {
            return Err(SnapshotError::Malformed);
        }
        self.al = al;
        Ok(())
    }

    /// Empties the tree and changes its resolution.
    pub fn reset(&mut self, resolution: f64) -> Result<(), OctreeError> {
        self.grid = Grid::new(resolution)?;
        self.clear();
        Ok(())
    }

    /// Gives the storage back.
    pub fn into_storage(self) -> S {
        self.pool
    }

    pub(crate) fn ctx(&mut self) -> Ctx<'_> {
        Ctx {
            n: self.pool.as_mut(),
            al: &mut self.al,
            lo: self.lo,
        }
    }
}

impl<S: AsRef<[Node]>> Octree<S> {
    pub(crate) fn nodes(&self) -> &[Node] {
        self.pool.as_ref()
    }

    /// The metric grid (resolution, key ↔ coordinate).
    pub fn grid(&self) -> &Grid {
        &self.grid
    }

    /// Voxel edge in metres.
    pub fn resolution(&self) -> f64 {
        self.grid.resolution()
    }

    /// The sensor-model probabilities.
    pub fn params(&self) -> &OccupancyParams {
        &self.params
    }

    /// The log-odds model: hit and miss increments, clamping bounds and the
    /// occupancy threshold, as `f32` log-odds.
    pub fn log_odds_model(&self) -> &LogOddsModel {
        &self.lo
    }

    /// The key of the voxel containing `p` (`None` out of range / not finite).
    pub fn key_of(&self, p: &Vec3) -> Option<Key> {
        self.grid.point_to_key(p)
    }

    /// Centre of a voxel.
    pub fn center_of(&self, key: Key) -> Vec3 {
        self.grid.key_to_point(key)
    }

    /// True when the tree holds no known voxel.
    pub fn is_empty(&self) -> bool {
        self.nodes()[0].b == UNKNOWN
    }

    /// The leaf covering `key`: a voxel, or a pruned coarser node whose value
    /// every voxel inside shares. `None` when the voxel is unknown.
    #[inline]
    pub fn search(&self, key: Key) -> Option<Leaf> {
        let n = self.nodes();
        let mut s = 0u32;
        for d in 0..TREE_DEPTH {
            let node = n[s as usize];
            let v = known(node.b)?;
            if node.a == NONE {
                return Some(Leaf {
                    key: key.at_depth(d),
                    depth: d,
                    log_odds: v,
                });
            }
            let j = key.child_index(d);
            if d + 1 == TREE_DEPTH {
                return known(leaf_bits(n, node, j)).map(|v| Leaf {
                    key,
                    depth: TREE_DEPTH,
                    log_odds: v,
                });
            }
            s = node.a + j as u32;
        }
        None
    }

    /// The node on the path to `key` at depth `max_depth`, or the leaf above
    /// it. Inner nodes report the maximum log-odds of their children, so a
    /// value below the occupancy threshold proves every known voxel inside free.
    pub fn search_depth(&self, key: Key, max_depth: u8) -> Option<NodeInfo> {
        let n = self.nodes();
        let max_depth = max_depth.min(TREE_DEPTH);
        let mut s = 0u32;
        for d in 0..TREE_DEPTH {
            let node = n[s as usize];
            let v = known(node.b)?;
            if node.a == NONE || d == max_depth {
                return Some(NodeInfo {
                    key: key.at_depth(d),
                    depth: d,
                    log_odds: v,
                    is_leaf: node.a == NONE,
                });
            }
            let j = key.child_index(d);
            if d + 1 == TREE_DEPTH {
                return known(leaf_bits(n, node, j)).map(|v| NodeInfo {
                    key,
                    depth: TREE_DEPTH,
                    log_odds: v,
                    is_leaf: true,
                });
            }
            s = node.a + j as u32;
        }
        None
    }

    /// Log-odds of a voxel, `None` when unknown.
    #[inline]
    pub fn log_odds(&self, key: Key) -> Option<f32> {
        self.search(key).map(|l| l.log_odds)
    }

    /// Occupancy state of a voxel.
    pub fn occupancy(&self, key: Key) -> Occupancy {
        match self.log_odds(key) {
            None => Occupancy::Unknown,
            Some(l) if self.lo.is_occupied(l) => Occupancy::Occupied,
            Some(_) => Occupancy::Free,
        }
    }

    /// Occupancy state at a point (unknown outside the addressable range).
    pub fn occupancy_at(&self, p: &Vec3) -> Occupancy {
        match self.key_of(p) {
            Some(k) => self.occupancy(k),
            None => Occupancy::Unknown,
        }
    }

    /// True when the voxel is known and occupied.
    pub fn is_occupied(&self, key: Key) -> bool {
        self.occupancy(key) == Occupancy::Occupied
    }

    /// True when the voxel is known and free.
    pub fn is_free(&self, key: Key) -> bool {
        self.occupancy(key) == Occupancy::Free
    }

    /// True when the voxel is not in the map.
    pub fn is_unknown(&self, key: Key) -> bool {
        self.search(key).is_none()
    }

    /// Occupancy probability of a voxel; unknown voxels give `None` (callers
    /// computing information gain treat them as 0.5).
    pub fn probability(&self, key: Key) -> Option<f32> {
        self.log_odds(key).map(probability)
    }

    /// Bernoulli entropy (Eq 7, nats) of a voxel; unknown voxels give ln 2.
    pub fn entropy(&self, key: Key) -> f32 {
        bernoulli_entropy(self.probability(key).unwrap_or(0.5))
    }

    /// Every leaf of the tree, depth first in child order.
    pub fn leaves(&self) -> super::iter::Leaves<'_> {
        super::iter::Leaves::new(self.nodes(), Key([0, 0, 0]), Key([u16::MAX; 3]), TREE_DEPTH)
    }

    /// The leaves intersecting the key box `[min, max]` (inclusive), each
    /// reported whole (a pruned leaf may extend beyond the box).
    pub fn leaves_in_box(&self, min: Key, max: Key) -> super::iter::Leaves<'_> {
        super::iter::Leaves::new(self.nodes(), min, max, TREE_DEPTH)
    }

    /// As [`Octree::leaves_in_box`], treating nodes at `max_depth` as leaves
    /// (their log-odds is then the maximum of their children).
    pub fn leaves_in_box_to_depth(
        &self,
        min: Key,
        max: Key,
        max_depth: u8,
    ) -> super::iter::Leaves<'_> {
        super::iter::Leaves::new(self.nodes(), min, max, max_depth)
    }

    /// The leaves intersecting a metric box; empty when the box is empty, not
    /// finite or out of range.
    pub fn leaves_in_aabb(&self, b: &crate::math::Aabb) -> super::iter::Leaves<'_> {
        match self.grid.box_keys(&b.min, &b.max) {
            Some((lo, hi)) => self.leaves_in_box(lo, hi),
            None => super::iter::Leaves::empty(self.nodes()),
        }
    }

    /// Number of known nodes, inner and leaf (OctoMap's `size()`); walks the tree.
    pub fn num_nodes(&self) -> usize {
        let n = self.nodes();
        if n[0].b == UNKNOWN {
            return 0;
        }
        1 + count_nodes(n, n[0], 0)
    }

    /// Number of leaves (voxels and pruned nodes); walks the tree.
    pub fn num_leaves(&self) -> usize {
        self.leaves().count()
    }

    /// Bytes of the pool in use: the root and every live block.
    pub fn bytes_used(&self) -> usize {
        8 * (1 + 8 * self.al.inner as usize + 4 * self.al.full as usize + self.al.compact as usize)
    }

    /// Bytes of the whole pool.
    pub fn capacity_bytes(&self) -> usize {
        8 * self.nodes().len()
    }

    /// Nodes of the pool in use (8-byte cells).
    pub fn pool_cells_used(&self) -> usize {
        self.bytes_used() / 8
    }

    /// Live blocks: inner (8 cells each), full voxel blocks (4 cells) and
    /// compact voxel blocks (1 cell).
    pub fn blocks_used(&self) -> (usize, usize, usize) {
        (
            self.al.inner as usize,
            self.al.full as usize,
            self.al.compact as usize,
        )
    }
}

fn count_nodes(n: &[Node], p: Node, d: u8) -> usize {
    if p.a == NONE {
        return 0;
    }
    let mut c = 0;
    if d + 1 == TREE_DEPTH {
        for x in leaf_values(n, p) {
            if x != UNKNOWN {
                c += 1;
            }
        }
    } else {
        for j in 0..8 {
            let ch = n[p.a as usize + j];
            if ch.b != UNKNOWN {
                c += 1 + count_nodes(n, ch, d + 1);
            }
        }
    }
    c
}

impl<S: AsRef<[Node]> + AsMut<[Node]>> Octree<S> {
    /// Adds `delta` to a voxel's log-odds with OctoMap's `updateNode`
    /// semantics (clamping, early abort at the bounds, pruning on the way up).
    /// Returns the new value.
    pub fn update(&mut self, key: Key, delta: f32) -> Result<f32, OctreeError> {
        if !delta.is_finite() {
            return Err(OctreeError::OutOfRange);
        }
        if let Some(l) = self.search(key) {
            let v = l.log_odds;
            if (delta >= 0.0 && v >= self.lo.max) || (delta <= 0.0 && v <= self.lo.min) {
                return Ok(v);
            }
        }
        self.ctx().update_key(key, delta)
    }

    /// Integrates one hit (`occupied`) or miss into a voxel.
    pub fn integrate(&mut self, key: Key, occupied: bool) -> Result<f32, OctreeError> {
        let d = if occupied { self.lo.hit } else { self.lo.miss };
        self.update(key, d)
    }

    /// Integrates one hit or miss at a point.
    pub fn integrate_point(&mut self, p: &Vec3, occupied: bool) -> Result<f32, OctreeError> {
        let k = self.key_of(p).ok_or(OctreeError::OutOfRange)?;
        self.integrate(k, occupied)
    }

    /// Sets a voxel's log-odds, clamped to the bounds (OctoMap's `setNodeValue`).
    pub fn set_log_odds(&mut self, key: Key, value: f32) -> Result<f32, OctreeError> {
        if !value.is_finite() {
            return Err(OctreeError::OutOfRange);
        }
        self.ctx().set_key(key, value)
    }

    /// Prunes every node whose eight children are identical leaves, bottom-up,
    /// and recomputes inner values. The update paths keep the tree pruned; this
    /// is for trees imported without pruning.
    pub fn prune(&mut self) {
        let mut c = self.ctx();
        c.prune_rec(0, 0);
    }

    pub(crate) fn sweep<W: Sweep>(
        &mut self,
        sw: &mut W,
        count: &mut SweepCount,
    ) -> Result<(), OctreeError> {
        self.ctx().sweep(sw, count)
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use crate::rng::Prng;
    use std::vec;
    use std::vec::Vec;

    fn tree(nodes: usize, res: f64) -> Octree<Vec<Node>> {
        Octree::new(vec![Node::EMPTY; nodes], OctreeConfig::new(res)).unwrap()
    }

    #[test]
    fn node_is_at_most_eight_bytes() {
        std::println!("size_of::<Node>() = {}", core::mem::size_of::<Node>());
        assert!(core::mem::size_of::<Node>() <= 8);
    }

    #[test]
    fn empty_tree_is_unknown_everywhere() {
        let t = tree(64, 0.01);
        assert!(t.is_empty());
        assert_eq!(t.num_nodes(), 0);
        assert_eq!(t.occupancy(Key::new(1, 2, 3)), Occupancy::Unknown);
        assert_eq!(t.leaves().count(), 0);
        assert!((t.entropy(Key::new(0, 0, 0)) - core::f32::consts::LN_2).abs() < 1e-6);
        assert_eq!(t.bytes_used(), 8);
    }

    #[test]
    fn single_update_creates_a_path_of_seventeen_nodes() {
        let mut t = tree(1000, 0.01);
        let k = t.key_of(&Vec3::new(0.123, -0.4, 1.0)).unwrap();
        let v = t.integrate(k, true).unwrap();
        assert_eq!(v, t.log_odds_model().hit);
        assert_eq!(t.num_nodes(), 17);
        assert_eq!(t.occupancy(k), Occupancy::Occupied);
        let mut other = k;
        other.0[0] ^= 1;
        assert_eq!(t.occupancy(other), Occupancy::Unknown);
        // Inner nodes hold the max of their children.
        let root = t.search_depth(k, 0).unwrap();
        assert_eq!(root.log_odds, v);
        assert!(!root.is_leaf);
        // 15 inner blocks and one compact voxel block.
        assert_eq!(t.blocks_used(), (15, 0, 1));
        assert_eq!(t.bytes_used(), 8 * (1 + 15 * 8 + 1));
    }

    #[test]
    fn log_odds_update_and_clamping_follow_octomap() {
        let mut t = tree(1000, 0.01);
        let m = *t.log_odds_model();
        let k = Key::new(100, 200, 300);
        let mut want = 0.0f32;
        for i in 0..12 {
            let v = t.integrate(k, true).unwrap();
            want = (want + m.hit).min(m.max);
            assert_eq!(v, want, "hit {i}");
        }
        assert_eq!(t.log_odds(k), Some(m.max));
        for i in 0..20 {
            let v = t.integrate(k, false).unwrap();
            want = (want + m.miss).max(m.min);
            assert_eq!(v, want, "miss {i}");
        }
        assert_eq!(t.log_odds(k), Some(m.min));
        assert_eq!(t.occupancy(k), Occupancy::Free);
        assert_eq!(t.set_log_odds(k, 100.0).unwrap(), m.max);
        assert_eq!(t.set_log_odds(k, -100.0).unwrap(), m.min);
        assert!(t.update(k, f32::NAN).is_err());
    }

    #[test]
    fn eight_equal_siblings_are_pruned_and_expanded_again() {
        let mut t = tree(1000, 0.01);
        let base = Key::new(1000, 2000, 3000);
        for j in 0..8 {
            t.integrate(base.child(j, 15), false).unwrap();
        }
        // The depth-15 node became a leaf: 16 nodes on the path, one pruned leaf.
        assert_eq!(t.num_nodes(), 16);
        let leaf = t.search(base).unwrap();
        assert_eq!(leaf.depth, 15);
        assert_eq!(leaf.key, base.at_depth(15));
        assert_eq!(t.blocks_used(), (15, 0, 0));
        // Updating one voxel expands it again; the siblings keep the value.
        let k = base.child(3, 15);
        t.integrate(k, true).unwrap();
        assert_eq!(t.num_nodes(), 16 + 8);
        assert_eq!(t.occupancy(k), Occupancy::Occupied);
        for j in 0..8 {
            if j != 3 {
                assert_eq!(t.log_odds(base.child(j, 15)), Some(t.log_odds_model().miss));
            }
        }
    }

    /// Writes random updates into a tree and into a dense array, then checks
    /// that every query agrees, before and after `prune()` and with the pruned
    /// structure canonical (no prunable node left).
    #[test]
    #[allow(clippy::needless_range_loop)]
    fn pruning_leaves_every_query_unchanged() {
        let mut rng = Prng::new(11);
        let mut t = tree(200_000, 0.01);
        let m = *t.log_odds_model();
        const N: usize = 16;
        let base = Key::new(32760, 32760, 32760);
        let mut dense = [[[None::<f32>; N]; N]; N];
        for _ in 0..60_000 {
            let (x, y, z) = (
                rng.below(N as u32) as usize,
                rng.below(N as u32) as usize,
                rng.below(N as u32) as usize,
            );
            // Mostly misses so that whole blocks become free and prune.
            let hit = rng.below(20) == 0;
            let k = Key::new(
                base.0[0] + x as u16,
                base.0[1] + y as u16,
                base.0[2] + z as u16,
            );
            let d = if hit { m.hit } else { m.miss };
            t.update(k, d).unwrap();
            dense[x][y][z] = Some(m.update(dense[x][y][z], d));
        }
        let check = |t: &Octree<Vec<Node>>| {
            for x in 0..N {
                for y in 0..N {
                    for z in 0..N {
                        let k = Key::new(
                            base.0[0] + x as u16,
                            base.0[1] + y as u16,
                            base.0[2] + z as u16,
                        );
                        assert_eq!(t.log_odds(k), dense[x][y][z]);
                    }
                }
            }
        };
        check(&t);
        let before = t.num_nodes();
        t.prune();
        assert_eq!(t.num_nodes(), before, "update paths keep the tree pruned");
        check(&t);
        // Leaves tile exactly the known voxels.
        let total: u64 = t.leaves().map(|l| l.voxel_count()).sum();
        let known = dense
            .iter()
            .flatten()
            .flatten()
            .filter(|v| v.is_some())
            .count() as u64;
        assert_eq!(total, known);
        // Some pruning happened (all-miss blocks at the min clamp merge).
        assert!(t.leaves().any(|l| l.depth < 16));
    }

    #[test]
    fn capacity_exhaustion_is_an_error_and_the_tree_stays_valid() {
        // Root + 15 inner blocks + 1 compact voxel block = 122 cells: one path.
        let mut t = tree(122, 0.01);
        let k1 = Key::new(10, 10, 10);
        t.integrate(k1, true).unwrap();
        let cells = t.pool_cells_used();
        assert_eq!(cells, 122);
        // A sibling voxel with a second value fits (same compact block)...
        let mut k2 = k1;
        k2.0[0] ^= 1;
        t.integrate(k2, false).unwrap();
        // ...a third value needs a full block, a far voxel a new path: no room.
        let mut k3 = k1;
        k3.0[1] ^= 1;
        assert_eq!(t.set_log_odds(k3, 1.0), Err(OctreeError::OutOfNodes));
        let far = Key::new(60000, 60000, 60000);
        assert_eq!(t.integrate(far, true), Err(OctreeError::OutOfNodes));
        // Nothing changed, nothing leaked, queries still work.
        assert_eq!(t.pool_cells_used(), cells);
        assert_eq!(t.occupancy(far), Occupancy::Unknown);
        assert_eq!(t.occupancy(k3), Occupancy::Unknown);
        assert_eq!(t.occupancy(k1), Occupancy::Occupied);
        assert_eq!(t.occupancy(k2), Occupancy::Free);
        assert_eq!(t.num_nodes(), 18);
        // Freed space is reused: clearing allows the far voxel.
        t.clear();
        t.integrate(far, true).unwrap();
        assert_eq!(t.occupancy(far), Occupancy::Occupied);
        assert!(matches!(
            Octree::new(vec![Node::EMPTY; 3], OctreeConfig::new(0.01)),
            Err(OctreeError::StorageTooSmall)
        ));
    }

    #[test]
    fn voxel_blocks_switch_between_compact_and_full() {
        let mut t = tree(1000, 0.01);
        let base = Key::new(500, 600, 700).at_depth(15);
        let m = *t.log_odds_model();
        t.integrate(base.child(0, 15), true).unwrap();
        t.integrate(base.child(1, 15), false).unwrap();
        assert_eq!(t.blocks_used(), (15, 0, 1));
        // A third distinct value: a full block of four cells.
        t.set_log_odds(base.child(2, 15), 1.5).unwrap();
        assert_eq!(t.blocks_used(), (15, 1, 0));
        assert_eq!(t.bytes_used(), 8 * (1 + 15 * 8 + 4));
        assert_eq!(t.log_odds(base.child(0, 15)), Some(m.hit));
        assert_eq!(t.log_odds(base.child(1, 15)), Some(m.miss));
        assert_eq!(t.log_odds(base.child(2, 15)), Some(1.5));
        assert_eq!(t.log_odds(base.child(3, 15)), None);
        // Back to two values: compact again, in place.
        t.set_log_odds(base.child(2, 15), m.hit).unwrap();
        assert_eq!(t.blocks_used(), (15, 0, 1));
        assert_eq!(t.log_odds(base.child(2, 15)), Some(m.hit));
        // The max is the node's value; filling all eight with one value prunes.
        assert_eq!(t.search_depth(base, 15).unwrap().log_odds, m.hit);
        for j in 0..8 {
            t.set_log_odds(base.child(j, 15), -1.0).unwrap();
        }
        assert_eq!(t.blocks_used(), (15, 0, 0));
        assert_eq!(t.search(base.child(5, 15)).unwrap().depth, 15);
        // Freed cells are reused for the next blocks.
        let used = t.pool_cells_used();
        t.set_log_odds(base.child(4, 15), 2.0).unwrap();
        assert_eq!(t.pool_cells_used(), used + 1);
    }

    #[test]
    fn partial_path_failure_releases_blocks() {
        // Room for the root block chain only partially.
        let mut t = tree(60, 0.01);
        assert_eq!(
            t.integrate(Key::new(1, 2, 3), true),
            Err(OctreeError::OutOfNodes)
        );
        assert!(t.is_empty());
        assert_eq!(t.bytes_used(), 8);
        assert_eq!(t.blocks_used(), (0, 0, 0));
    }

    #[test]
    fn queries_reject_out_of_range_points() {
        let mut t = tree(1000, 0.01);
        for p in [
            Vec3::new(f32::NAN, 0.0, 0.0),
            Vec3::new(f32::INFINITY, 0.0, 0.0),
            Vec3::new(1e9, 0.0, 0.0),
        ] {
            assert_eq!(t.occupancy_at(&p), Occupancy::Unknown);
            assert_eq!(t.integrate_point(&p, true), Err(OctreeError::OutOfRange));
        }
        assert!(t.is_empty());
    }

    /// A saved tree with inner, compact and full blocks and freed (pruned)
    /// blocks on the free lists, as snapshot bytes; and its `bump`.
    fn saved_tree() -> (Vec<Leaf>, Vec<u8>, usize) {
        use crate::snapshot::Writer;
        let mut t = tree(4096, 0.01);
        for i in 0..40u16 {
            t.integrate(Key::new(30_000 + i, 31_000, 32_000 + i % 3), i % 4 != 0)
                .unwrap();
        }
        // Three distinct values under one depth-15 node: a full block.
        for (dx, hits) in [(0u16, 1), (1, 2)] {
            for _ in 0..hits {
                t.integrate(Key::new(10_000 + dx, 10_000, 10_000), true)
                    .unwrap();
            }
        }
        t.integrate(Key::new(10_000, 10_001, 10_000), false)
            .unwrap();
        // Eight equal voxels prune to one leaf: their block is freed.
        for j in 0..8u16 {
            let k = Key::new(20_000 + (j & 1), 20_000 + (j >> 1 & 1), 20_000 + (j >> 2));
            t.set_log_odds(k, 1.0).unwrap();
        }
        assert!(t.al.free1 != NONE || t.al.free4 != NONE || t.al.free8 != NONE);
        assert!(t.al.inner > 0 && t.al.compact > 0 && t.al.full > 0);
        let mut buf = vec![0u8; 64 * 1024];
        let mut w = Writer::new(&mut buf).unwrap();
        t.save(&mut w).unwrap();
        let n = w.finish().unwrap();
        buf.truncate(n);
        (t.leaves().collect(), buf, t.al.bump as usize)
    }

    /// Rewrites the allocator words and the nodes of a saved tree, then
    /// re-seals the checksum.
    fn patched(bytes: &[u8], bump: usize, f: impl FnOnce(&mut [u32], &mut [u32])) -> Vec<u8> {
        let mut b = bytes.to_vec();
        let nodes = b.len() - 8 * bump;
        let words = |r: &[u8]| -> Vec<u32> {
            r.chunks_exact(4)
                .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect()
        };
        let mut al = words(&b[nodes - 28..nodes]);
        let mut pool = words(&b[nodes..]);
        f(&mut al, &mut pool);
        for (o, v) in al.iter().chain(pool.iter()).enumerate() {
            let at = nodes - 28 + 4 * o;
            b[at..at + 4].copy_from_slice(&v.to_le_bytes());
        }
        let crc = crate::snapshot::crc32(0, &b[crate::snapshot::HEADER_LEN..]);
        b[12..16].copy_from_slice(&crc.to_le_bytes());
        b
    }

    fn restore(t: &mut Octree<Vec<Node>>, bytes: &[u8]) -> Result<(), SnapshotError> {
        let mut r = Reader::open(bytes)?;
        t.restore(&mut r)?;
        r.finish()
    }

    #[test]
    fn restore_round_trips_a_tree_with_free_blocks() {
        let (leaves, bytes, bump) = saved_tree();
        let mut t = tree(4096, 0.01);
        restore(&mut t, &bytes).unwrap();
        assert_eq!(t.leaves().collect::<Vec<_>>(), leaves);
        // The same words patched with themselves: still accepted.
        restore(&mut t, &patched(&bytes, bump, |_, _| {})).unwrap();
        // A pool too small for the snapshot is a mismatch.
        let mut small = tree(bump - 1, 0.01);
        assert_eq!(restore(&mut small, &bytes), Err(SnapshotError::Mismatch));
    }

    #[test]
    fn restore_refuses_a_pool_that_is_not_a_tree_and_empties_the_tree() {
        let (_, bytes, bump) = saved_tree();
        // Word offsets: allocator [bump, free8, free4, free1, inner, full,
        // compact]; node k is pool[2k] (link) and pool[2k + 1] (value).
        let root_block = |p: &[u32]| p[0] as usize;
        let cases: Vec<(&str, Vec<u8>)> = vec![
            // Found by the `snapshot` fuzz target: the traversal indexed
            // 2^31 cells past the pool and panicked.
            (
                "root link past the pool",
                patched(&bytes, bump, |_, p| p[0] = 0x7FFF_FF00),
            ),
            (
                "link to the last cell",
                patched(&bytes, bump, |_, p| p[0] = bump as u32 - 1),
            ),
            (
                "link to the root cell",
                patched(&bytes, bump, |_, p| p[0] = 0),
            ),
            (
                "a child sharing its parent's block",
                patched(&bytes, bump, |_, p| {
                    let c = root_block(p);
                    let j = (0..8).find(|&j| p[2 * (c + j)] != NONE).unwrap();
                    let grandchildren = p[2 * (c + j)] as usize;
                    p[2 * (grandchildren + 1)] = c as u32;
                }),
            ),
            (
                "inner count off by one",
                patched(&bytes, bump, |a, _| a[4] += 1),
            ),
            (
                "compact count off by one",
                patched(&bytes, bump, |a, _| a[6] -= 1),
            ),
            (
                "a NaN value",
                patched(&bytes, bump, |_, p| p[1] = 0x7FC0_0001),
            ),
            (
                "an infinite value",
                patched(&bytes, bump, |_, p| p[1] = f32::INFINITY.to_bits()),
            ),
            (
                "a free list through live cells",
                patched(&bytes, bump, |a, p| a[3] = root_block(p) as u32),
            ),
            (
                "a free list cycle",
                patched(&bytes, bump, |a, p| {
                    let head = [a[1], a[2], a[3]].into_iter().find(|&h| h != NONE).unwrap();
                    p[2 * head as usize] = head;
                }),
            ),
            (
                "a free block past bump",
                patched(&bytes, bump, |a, _| a[3] = bump as u32),
            ),
        ];
        for (what, bad) in cases {
            let mut t = tree(4096, 0.01);
            t.integrate(Key::new(1, 2, 3), true).unwrap();
            assert_eq!(
                restore(&mut t, &bad),
                Err(SnapshotError::Malformed),
                "{what}"
            );
            assert!(
                t.is_empty() && t.leaves().next().is_none(),
                "{what}: tree not emptied"
            );
            // The emptied tree is usable.
            t.integrate(Key::new(1, 2, 3), true).unwrap();
            assert!(t.is_occupied(Key::new(1, 2, 3)), "{what}");
        }
    }
}
