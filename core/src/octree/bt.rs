//! OctoMap's binary `.bt` format (tree type `OcTree`): export and import.
//!
//! A file is a text header then the tree:
//!
//! ```text
//! # Octomap OcTree binary file
//! # (feel free to add / change comments, but leave the first line as it is!)
//! #
//! id OcTree
//! size <number of nodes>
//! res <resolution, C++ ostream default format>
//! data
//! <binary>
//! ```
//!
//! The binary part is, depth first from the root, two bytes per inner node
//! giving two bits per child: children 0–3 in the first byte, 4–7 in the
//! second, child `i` at bits `2i` (low) and `2i + 1`: `(1,0)` free leaf,
//! `(0,1)` occupied leaf, `(1,1)` inner node (its own two bytes follow, in
//! child order, after the parent's), `(0,0)` unknown. Only occupancy
//! classes are stored: OctoMap's reader gives free leaves the lower clamping
//! bound and occupied leaves the upper one, and so does [`read_bt`].
//!
//! [`write_bt`] writes what OctoMap's `writeBinary` writes for the same map:
//! OctoMap first converts the map to maximum likelihood (every leaf to its
//! class) and calls `prune()`, which merges eight children of equal class
//! level by level from depth 15 upwards and stops at the first level where
//! nothing merged; the root is never merged. The writer applies the same
//! rule on the fly, without modifying the tree, so for the same map the
//! bytes are identical to OctoMap's.

use core::fmt::Write as _;

use super::key::TREE_DEPTH;
use super::tree::{NONE, Node, Octree, OctreeError, UNKNOWN, known, leaf_bits};

/// First line of a `.bt` file.
pub const BT_MAGIC: &str = "# Octomap OcTree binary file";

/// Errors reading a `.bt` file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BtError {
    /// The first line is not OctoMap's `.bt` header.
    NotBt,
    /// The header has no `data` line, no `id`, or an unreadable field.
    BadHeader,
    /// The tree type is not `OcTree` (e.g. `ColorOcTree`).
    UnsupportedType,
    /// `res` is not a positive number.
    BadResolution,
    /// The data ends inside a node.
    Truncated,
    /// A voxel (depth 16) is marked as having children.
    TooDeep,
    /// The number of nodes read differs from the header's `size`.
    SizeMismatch {
        /// `size` in the header.
        header: u64,
        /// Nodes in the data.
        read: u64,
    },
    /// The tree's node pool is too small for the file.
    OutOfNodes,
}

impl core::fmt::Display for BtError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            BtError::NotBt => f.write_str("not an OctoMap .bt file (bad first line)"),
            BtError::BadHeader => f.write_str("malformed .bt header"),
            BtError::UnsupportedType => f.write_str(".bt tree type is not OcTree"),
            BtError::BadResolution => f.write_str(".bt resolution is not a positive number"),
            BtError::Truncated => f.write_str(".bt data is truncated"),
            BtError::TooDeep => f.write_str(".bt data nests deeper than 16 levels"),
            BtError::SizeMismatch { header, read } => {
                write!(f, ".bt header says {header} nodes, data holds {read}")
            }
            BtError::OutOfNodes => f.write_str("octree node pool too small for the .bt file"),
        }
    }
}

impl core::error::Error for BtError {}

/// Header fields of a `.bt` file.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BtHeader {
    /// Node count from `size`.
    pub size: u64,
    /// Resolution from `res`.
    pub resolution: f64,
    /// Byte offset of the binary data.
    pub data_offset: usize,
}

/// A fixed-capacity text buffer for formatting header lines.
struct Line {
    buf: [u8; 64],
    len: usize,
}

impl core::fmt::Write for Line {
    fn write_str(&mut self, s: &str) -> core::fmt::Result {
        let b = s.as_bytes();
        let end = self.len + b.len();
        if end > self.buf.len() {
            return Err(core::fmt::Error);
        }
        self.buf[self.len..end].copy_from_slice(b);
        self.len = end;
        Ok(())
    }
}

impl Line {
    fn new() -> Line {
        Line {
            buf: [0; 64],
            len: 0,
        }
    }
    fn bytes(&self) -> &[u8] {
        &self.buf[..self.len]
    }
}

/// Formats `x` as C++ `ostream << double` does by default (`%g`, 6 significant
/// digits, trailing zeros removed).
fn write_g6(out: &mut Line, x: f64) -> core::fmt::Result {
    if x == 0.0 {
        return out.write_str("0");
    }
    if !x.is_finite() {
        return write!(out, "{x}");
    }
    // Exponent after rounding to 6 significant digits.
    let mut e = libm::floor(libm::log10(libm::fabs(x))) as i32;
    let mut sci = Line::new();
    write!(sci, "{:.5e}", x)?;
    // Rust gives "d.ddddde<exp>"; take the exponent from it (rounding may bump it).
    if let Some(p) = sci.bytes().iter().position(|&c| c == b'e') {
        let exp_str = core::str::from_utf8(&sci.bytes()[p + 1..]).map_err(|_| core::fmt::Error)?;
        e = exp_str.parse::<i32>().map_err(|_| core::fmt::Error)?;
    }
    if (-4..6).contains(&e) {
        let decimals = (5 - e).max(0) as usize;
        let mut s = Line::new();
        write!(s, "{:.*}", decimals, x)?;
        let t = trim_zeros(s.bytes());
        out.write_str(core::str::from_utf8(t).map_err(|_| core::fmt::Error)?)
    } else {
        let b = sci.bytes();
        let p = b.iter().position(|&c| c == b'e').ok_or(core::fmt::Error)?;
        let mant = trim_zeros(&b[..p]);
        out.write_str(core::str::from_utf8(mant).map_err(|_| core::fmt::Error)?)?;
        let sign = if e < 0 { '-' } else { '+' };
        write!(out, "e{}{:02}", sign, e.unsigned_abs())
    }
}

fn trim_zeros(b: &[u8]) -> &[u8] {
    if !b.contains(&b'.') {
        return b;
    }
    let mut end = b.len();
    while end > 0 && b[end - 1] == b'0' {
        end -= 1;
    }
    if end > 0 && b[end - 1] == b'.' {
        end -= 1;
    }
    &b[..end]
}

/// Maximum-likelihood view of a tree as OctoMap's `writeBinary` prunes it.
struct MlView<'a> {
    n: &'a [Node],
    occ: f32,
    /// Merging allowed at depth `d` iff `d > stop`.
    stop: u8,
}

impl MlView<'_> {
    /// Class of the subtree under a slot if it is (or merges into) a leaf:
    /// `Some(true)` occupied, `Some(false)` free, `None` inner / unknown.
    /// `counts[d]` collects merges per depth when given.
    fn class(&self, node: Node, d: u8, counts: &mut Option<&mut [u32; 17]>) -> Option<bool> {
        let v = known(node.b)?;
        if node.a == NONE {
            return Some(v >= self.occ);
        }
        let mut first = None;
        let mut same = true;
        if d + 1 == TREE_DEPTH {
            for j in 0..8 {
                match known(leaf_bits(self.n, node, j)) {
                    None => same = false,
                    Some(v) => {
                        let c = v >= self.occ;
                        match first {
                            None => first = Some(c),
                            Some(f) if f != c => same = false,
                            _ => {}
                        }
                    }
                }
                if !same && counts.is_none() {
                    return None;
                }
            }
        } else {
            for j in 0..8 {
                let ch = self.n[node.a as usize + j];
                match self.class(ch, d + 1, counts) {
                    None => same = false,
                    Some(c) => match first {
                        None => first = Some(c),
                        Some(f) if f != c => same = false,
                        _ => {}
                    },
                }
                if !same && counts.is_none() {
                    return None;
                }
            }
        }
        if same && d >= 1 && d > self.stop {
            if let Some(c) = counts.as_deref_mut() {
                c[d as usize] += 1;
            }
            first
        } else {
            None
        }
    }

    /// Nodes in the pruned view under (and including) a known slot.
    fn count(&self, node: Node, d: u8) -> u64 {
        if self.class(node, d, &mut None).is_some() || node.a == NONE {
            return 1;
        }
        let mut c = 1;
        if d + 1 == TREE_DEPTH {
            for j in 0..8 {
                if leaf_bits(self.n, node, j) != UNKNOWN {
                    c += 1;
                }
            }
        } else {
            for j in 0..8 {
                let ch = self.n[node.a as usize + j];
                if ch.b != UNKNOWN {
                    c += self.count(ch, d + 1);
                }
            }
        }
        c
    }

    /// Writes the two bytes of an inner node and then its inner children.
    fn write<E, W: FnMut(&[u8]) -> Result<(), E>>(
        &self,
        node: Node,
        d: u8,
        out: &mut W,
    ) -> Result<(), E> {
        let mut bits = 0u16;
        let mut inner = [false; 8];
        for (j, is_inner) in inner.iter_mut().enumerate() {
            let code: u16 = if d + 1 == TREE_DEPTH {
                match known(leaf_bits(self.n, node, j)) {
                    None => 0,
                    Some(v) if v >= self.occ => 2,
                    Some(_) => 1,
                }
            } else {
                let ch = self.n[node.a as usize + j];
                if ch.b == UNKNOWN {
                    0
                } else {
                    match self.class(ch, d + 1, &mut None) {
                        Some(true) => 2,
                        Some(false) => 1,
                        None => {
                            *is_inner = true;
                            3
                        }
                    }
                }
            };
            bits |= code << (2 * j);
        }
        out(&[(bits & 0xFF) as u8, (bits >> 8) as u8])?;
        for (j, &is_inner) in inner.iter().enumerate() {
            if is_inner {
                self.write(self.n[node.a as usize + j], d + 1, out)?;
            }
        }
        Ok(())
    }
}

fn ml_view<S: AsRef<[Node]>>(tree: &Octree<S>) -> MlView<'_> {
    let n = tree.nodes();
    let mut v = MlView {
        n,
        occ: tree.log_odds_model().occupied,
        stop: 0,
    };
    // Full bottom-up merge counts per depth, then OctoMap's early stop.
    let mut counts = [0u32; 17];
    if n[0].a != NONE {
        let _ = v.class(n[0], 0, &mut Some(&mut counts));
    }
    v.stop = 0;
    for d in (1..TREE_DEPTH).rev() {
        if counts[d as usize] == 0 {
            v.stop = d;
            break;
        }
    }
    v
}

/// Number of nodes OctoMap's `writeBinary` would report in `size` for this map.
pub fn bt_node_count<S: AsRef<[Node]>>(tree: &Octree<S>) -> u64 {
    let n = tree.nodes();
    if n[0].b == UNKNOWN {
        return 0;
    }
    if n[0].a == NONE {
        return 9;
    }
    ml_view(tree).count(n[0], 0)
}

/// Writes the map as an OctoMap `.bt` file through `out`, which receives the
/// file in order, in pieces. An empty map writes the header with `size 0`
/// and no data, as OctoMap does. A map whose root is a single leaf (every
/// voxel of the addressable space known and equal) is written as a root with
/// eight equal leaf children, which OctoMap reads back to the same voxels.
pub fn write_bt<S: AsRef<[Node]>, E, W: FnMut(&[u8]) -> Result<(), E>>(
    tree: &Octree<S>,
    mut out: W,
) -> Result<(), E> {
    let n = tree.nodes();
    let size = bt_node_count(tree);
    out(BT_MAGIC.as_bytes())?;
    out(b"\n# (feel free to add / change comments, but leave the first line as it is!)\n#\nid OcTree\n")?;
    let mut line = Line::new();
    let _ = write!(line, "size {size}\nres ");
    let _ = write_g6(&mut line, tree.resolution());
    let _ = line.write_str("\ndata\n");
    out(line.bytes())?;
    if n[0].b == UNKNOWN {
        return Ok(());
    }
    if n[0].a == NONE {
        let code: u8 = if f32::from_bits(n[0].b) >= tree.log_odds_model().occupied {
            0b1010_1010
        } else {
            0b0101_0101
        };
        return out(&[code, code]);
    }
    ml_view(tree).write(n[0], 0, &mut out)
}

/// Parses the text header of a `.bt` file (OctoMap's `readHeader`: tokens
/// `id`, `size`, `res`, `#` comments to end of line, unknown keywords
/// skipped to end of line, `data` ends the header at the next newline).
pub fn read_bt_header(bytes: &[u8]) -> Result<BtHeader, BtError> {
    let first_end = bytes
        .iter()
        .position(|&c| c == b'\n')
        .ok_or(BtError::NotBt)?;
    if !bytes[..first_end].starts_with(BT_MAGIC.as_bytes()) {
        return Err(BtError::NotBt);
    }
    let mut i = first_end + 1;
    let mut id: Option<&[u8]> = None;
    let mut size: u64 = 0;
    let mut res: f64 = 0.0;
    let is_ws =
        |c: u8| c == b' ' || c == b'\t' || c == b'\n' || c == b'\r' || c == 0x0B || c == 0x0C;
    let token = |i: &mut usize| -> Option<&[u8]> {
        while *i < bytes.len() && is_ws(bytes[*i]) {
            *i += 1;
        }
        let s = *i;
        while *i < bytes.len() && !is_ws(bytes[*i]) {
            *i += 1;
        }
        (s < *i).then(|| &bytes[s..*i])
    };
    let skip_line = |i: &mut usize| {
        while *i < bytes.len() && bytes[*i] != b'\n' {
            *i += 1;
        }
        if *i < bytes.len() {
            *i += 1;
        }
    };
    loop {
        let Some(t) = token(&mut i) else {
            return Err(BtError::BadHeader);
        };
        match t {
            b"data" => {
                skip_line(&mut i);
                break;
            }
            b"id" => id = token(&mut i),
            b"size" => {
                let v = token(&mut i).ok_or(BtError::BadHeader)?;
                size = core::str::from_utf8(v)
                    .ok()
                    .and_then(|s| s.parse().ok())
                    .ok_or(BtError::BadHeader)?;
            }
            b"res" => {
                let v = token(&mut i).ok_or(BtError::BadHeader)?;
                res = core::str::from_utf8(v)
                    .ok()
                    .and_then(|s| s.parse().ok())
                    .ok_or(BtError::BadResolution)?;
            }
            t if t.first() == Some(&b'#') => skip_line(&mut i),
            _ => skip_line(&mut i),
        }
    }
    match id {
        Some(b"OcTree") | Some(b"1") => {}
        Some(_) => return Err(BtError::UnsupportedType),
        None => return Err(BtError::BadHeader),
    }
    if !(res > 0.0 && res.is_finite()) {
        return Err(BtError::BadResolution);
    }
    Ok(BtHeader {
        size,
        resolution: res,
        data_offset: i,
    })
}

/// Reads a `.bt` file into `tree`, replacing its contents and resolution
/// (the sensor model stays the tree's). Leaves get the clamping bounds as
/// OctoMap's reader gives them; the structure is kept as stored (call
/// [`Octree::prune`] to merge). On error the tree is left empty.
pub fn read_bt<S: AsRef<[Node]> + AsMut<[Node]>>(
    tree: &mut Octree<S>,
    bytes: &[u8],
) -> Result<BtHeader, BtError> {
    let h = match read_bt_header(bytes) {
        Ok(h) => h,
        Err(e) => {
            tree.clear();
            return Err(e);
        }
    };
    if tree.reset(h.resolution).is_err() {
        tree.clear();
        return Err(BtError::BadResolution);
    }
    if h.size == 0 {
        return Ok(h);
    }
    let data = &bytes[h.data_offset..];
    let mut pos = 0usize;
    let mut read = 1u64;
    let r = {
        let mut c = tree.ctx();
        let (min, max) = (c.lo.min.to_bits(), c.lo.max.to_bits());
        read_node(&mut c, 0, 0, data, &mut pos, &mut read, min, max)
    };
    let r = match r {
        Ok(()) if read != h.size => Err(BtError::SizeMismatch {
            header: h.size,
            read,
        }),
        Ok(()) => Ok(h),
        Err(e) => Err(e),
    };
    if r.is_err() {
        tree.clear();
    }
    r
}

#[allow(clippy::too_many_arguments)]
fn read_node(
    c: &mut super::tree::Ctx<'_>,
    s: u32,
    d: u8,
    data: &[u8],
    pos: &mut usize,
    read: &mut u64,
    min: u32,
    max: u32,
) -> Result<(), BtError> {
    if d >= TREE_DEPTH {
        return Err(BtError::TooDeep);
    }
    let b0 = *data.get(*pos).ok_or(BtError::Truncated)?;
    let b1 = *data.get(*pos + 1).ok_or(BtError::Truncated)?;
    *pos += 2;
    let bits = u16::from(b0) | (u16::from(b1) << 8);
    if bits == 0 {
        // A node flagged as having children but listing none: OctoMap's reader
        // leaves the root at its default (occupied) value and gives any other
        // such node the maximum over no children (-FLT_MAX), i.e. free.
        c.n[s as usize].b = if d == 0 { max } else { min };
        return Ok(());
    }
    if d + 1 == TREE_DEPTH {
        // Voxels: codes 1 and 2 only (a voxel has no children).
        let mut vals = [UNKNOWN; 8];
        for (j, v) in vals.iter_mut().enumerate() {
            *read += u64::from((bits >> (2 * j)) & 3 != 0);
            *v = match (bits >> (2 * j)) & 3 {
                0 => UNKNOWN,
                1 => min,
                2 => max,
                _ => return Err(BtError::TooDeep),
            };
        }
        // Kept as stored (no pruning), as OctoMap's reader keeps it.
        return c
            .store_leaves(s, &vals, false)
            .map_err(|_| BtError::OutOfNodes);
    }
    let b = c.alloc_children().ok_or(BtError::OutOfNodes)?;
    c.n[s as usize].a = b;
    for j in 0..8 {
        let v = match (bits >> (2 * j)) & 3 {
            0 => continue,
            1 => min,
            2 => max,
            _ => UNKNOWN,
        };
        *read += 1;
        c.n[b as usize + j].b = v;
    }
    for j in 0..8 {
        if (bits >> (2 * j)) & 3 == 3 {
            read_node(c, b + j as u32, d + 1, data, pos, read, min, max)?;
        }
    }
    c.set_max_of_children(s);
    Ok(())
}

impl From<OctreeError> for BtError {
    fn from(_: OctreeError) -> Self {
        BtError::OutOfNodes
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::super::{Key, Occupancy, OctreeConfig, compare};
    use super::*;
    use std::string::String;
    use std::vec;
    use std::vec::Vec;

    fn tree(nodes: usize, res: f64) -> Octree<Vec<Node>> {
        Octree::new(vec![Node::EMPTY; nodes], OctreeConfig::new(res)).unwrap()
    }

    fn bytes(t: &Octree<Vec<Node>>) -> Vec<u8> {
        let mut out = Vec::new();
        write_bt(t, |b: &[u8]| {
            out.extend_from_slice(b);
            Ok::<(), ()>(())
        })
        .unwrap();
        out
    }

    fn g6(x: f64) -> String {
        let mut l = Line::new();
        write_g6(&mut l, x).unwrap();
        String::from(core::str::from_utf8(l.bytes()).unwrap())
    }

    #[test]
    fn resolution_is_printed_like_a_cpp_ostream() {
        for (x, s) in [
            (0.0025, "0.0025"),
            (0.01, "0.01"),
            (0.1, "0.1"),
            (1.0, "1"),
            (0.05, "0.05"),
            (0.001, "0.001"),
            (0.0001, "0.0001"),
            (1e-5, "1e-05"),
            (0.000123456789, "0.000123457"),
            (123456.0, "123456"),
            (1234567.0, "1.23457e+06"),
            (0.3333333333, "0.333333"),
            (2.5, "2.5"),
        ] {
            assert_eq!(g6(x), s, "{x}");
        }
    }

    #[test]
    fn empty_map_round_trips() {
        let t = tree(64, 0.05);
        let b = bytes(&t);
        let text = core::str::from_utf8(&b).unwrap();
        assert!(text.starts_with(BT_MAGIC));
        assert!(text.contains("\nid OcTree\nsize 0\nres 0.05\ndata\n"));
        let mut u = tree(64, 0.1);
        u.integrate(Key::new(1, 2, 3), true).unwrap_or(0.0);
        let h = read_bt(&mut u, &b).unwrap();
        assert_eq!((h.size, h.resolution), (0, 0.05));
        assert!(u.is_empty());
        assert_eq!(u.resolution(), 0.05);
    }

    /// A map with many different values written and read back classifies
    /// every voxel as before; writing the result again is byte-identical.
    #[test]
    fn bt_round_trip_keeps_every_voxel_class() {
        let mut rng = crate::rng::Prng::new(21);
        let mut t = tree(400_000, 0.01);
        for _ in 0..30_000 {
            let k = Key::new(
                32000 + rng.below(40) as u16,
                32000 + rng.below(40) as u16,
                32000 + rng.below(40) as u16,
            );
            t.integrate(k, rng.below(4) == 0).unwrap();
        }
        let b1 = bytes(&t);
        let mut u = tree(400_000, 0.5);
        let h = read_bt(&mut u, &b1).unwrap();
        assert_eq!(h.size as usize, u.num_nodes());
        assert_eq!(h.size, bt_node_count(&t));
        let c = compare(&t, &u).unwrap();
        assert_eq!(c.agreeing(), c.touched(), "{c:?}");
        assert!(c.both_free > 0 && c.both_occupied > 0);
        assert_eq!(bytes(&u), b1);
    }

    /// OctoMap's `prune()` after the maximum-likelihood conversion stops at
    /// the first depth (from 15 up) where nothing merged: eight free depth-15
    /// leaves of different values under one node stay eight in the file.
    #[test]
    fn writer_follows_octomaps_prune_early_stop() {
        let mut t = tree(10_000, 0.01);
        let base = Key::new(20000, 20000, 20000).at_depth(14);
        for j in 0..8 {
            let n15 = base.child(j, 14);
            for i in 0..8 {
                // j + 1 misses: eight different free values, one per depth-15 node.
                for _ in 0..=j {
                    t.integrate(n15.child(i, 15), false).unwrap();
                }
            }
        }
        assert_eq!(t.num_nodes(), 15 + 8);
        assert!(t.leaves().all(|l| l.depth == 15));
        // Nothing merges at depth 15, so OctoMap stops: 23 nodes in the file.
        assert_eq!(bt_node_count(&t), 23);
        let mut u = tree(10_000, 0.01);
        read_bt(&mut u, &bytes(&t)).unwrap();
        assert_eq!(u.num_nodes(), 23);
        // One depth-15 node with voxels of two different free values merges at
        // 15 in the ML view; then the loop goes on and depth 14 merges too.
        let extra = base.child(0, 14).child(0, 15);
        t.integrate(extra, false).unwrap();
        assert_eq!(t.num_nodes(), 15 + 8 + 8);
        assert_eq!(bt_node_count(&t), 15);
        let mut v = tree(10_000, 0.01);
        read_bt(&mut v, &bytes(&t)).unwrap();
        assert_eq!(v.num_nodes(), 15);
        assert_eq!(v.search(base).map(|l| l.depth), Some(14));
        assert_eq!(v.occupancy(extra), Occupancy::Free);
    }

    fn header(size: u64, res: &str, id: &str) -> Vec<u8> {
        let mut v = Vec::new();
        v.extend_from_slice(BT_MAGIC.as_bytes());
        v.extend_from_slice(b"\n# comment\n#\n");
        v.extend_from_slice(std::format!("id {id}\nsize {size}\nres {res}\ndata\n").as_bytes());
        v
    }

    #[test]
    fn malformed_files_are_errors_and_leave_the_tree_empty() {
        let mut t = tree(1000, 0.01);
        assert_eq!(read_bt(&mut t, b"hello\n"), Err(BtError::NotBt));
        assert_eq!(read_bt(&mut t, b""), Err(BtError::NotBt));
        let mut no_data = Vec::from(BT_MAGIC.as_bytes());
        no_data.extend_from_slice(b"\nid OcTree\nsize 3\nres 0.1\n");
        assert_eq!(read_bt(&mut t, &no_data), Err(BtError::BadHeader));
        assert_eq!(
            read_bt(&mut t, &header(1, "0.1", "ColorOcTree")),
            Err(BtError::UnsupportedType)
        );
        assert_eq!(
            read_bt(&mut t, &header(1, "-1", "OcTree")),
            Err(BtError::BadResolution)
        );
        assert_eq!(
            read_bt(&mut t, &header(1, "abc", "OcTree")),
            Err(BtError::BadResolution)
        );
        // Truncated: the root says child 0 is inner, then the data ends.
        let mut tr = header(2, "0.1", "OcTree");
        tr.extend_from_slice(&[0b11, 0]);
        assert_eq!(read_bt(&mut t, &tr), Err(BtError::Truncated));
        assert!(t.is_empty());
        // Size mismatch: root with one free leaf child is 2 nodes, not 5.
        let mut sm = header(5, "0.1", "OcTree");
        sm.extend_from_slice(&[0b01, 0]);
        assert_eq!(
            read_bt(&mut t, &sm),
            Err(BtError::SizeMismatch { header: 5, read: 2 })
        );
        assert!(t.is_empty());
        let mut ok = header(2, "0.1", "OcTree");
        ok.extend_from_slice(&[0b01, 0]);
        read_bt(&mut t, &ok).unwrap();
        assert_eq!(t.num_nodes(), 2);
        assert_eq!(t.occupancy(Key::new(0, 0, 0)), Occupancy::Free);
        assert_eq!(t.search(Key::new(0, 0, 0)).unwrap().depth, 1);
        // Seventeen nested inner levels: deeper than the tree.
        let mut deep = header(1, "0.1", "OcTree");
        for _ in 0..17 {
            deep.extend_from_slice(&[0b11, 0]);
        }
        assert_eq!(read_bt(&mut t, &deep), Err(BtError::TooDeep));
        assert!(t.is_empty());
        // A pool too small for the file.
        let mut big = tree(200_000, 0.01);
        for i in 0..200u16 {
            big.integrate(Key::new(i * 300, i * 7, 40000 - i * 3), true)
                .unwrap();
        }
        let mut small = tree(200, 0.01);
        assert_eq!(read_bt(&mut small, &bytes(&big)), Err(BtError::OutOfNodes));
        assert!(small.is_empty());
    }

    #[test]
    fn a_failed_read_leaves_the_tree_empty() {
        // Found by fuzzing: header errors (and a resolution the grid refuses)
        // returned before the tree was cleared, leaving the old map in place
        // although the docs promise an empty tree on error.
        let mut t = tree(256, 0.05);
        let res_too_small = "# Octomap OcTree binary file\nid OcTree\nsize 1\nres 1e-300\ndata\n";
        for bad in [
            &b"not a bt file\n"[..],
            b"# Octomap OcTree binary file\nid ColorOcTree\nres 0.1\ndata\n",
            b"# Octomap OcTree binary file\nid OcTree\nsize 1\nres 0.1\ndata\n",
            res_too_small.as_bytes(),
        ] {
            t.integrate(Key::new(32768, 32768, 32768), true).unwrap();
            assert!(!t.is_empty());
            assert!(read_bt(&mut t, bad).is_err());
            assert!(t.is_empty(), "{:?}", core::str::from_utf8(bad));
        }
    }
}
