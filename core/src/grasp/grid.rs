//! A fixed-capacity uniform grid over 3-D positions, for the planner's
//! neighbourhood queries (cloud points inside a hand box; query-density kernels
//! near a link pose).
//!
//! The items are bucketed by cell with a counting sort (stable, O(n), so equal
//! input gives equal order bit for bit). The caller lends one `(u32, u32)` slot
//! per item; after a rebuild slot `c` holds in its first field the *end* of cell
//! `c`'s run in the sorted order (a dense table over all cells, cell `c` spans
//! `[end(c − 1), end(c))`), and slot `i` holds in its second field the index of
//! the `i`-th item in that order. The grid therefore has at most as many cells
//! as items: when the requested cell size would need more, it grows the cells
//! until they fit. A query box visits its cells row by row; a row of
//! consecutive x cells is one contiguous run of the sorted order, found in
//! O(1). No heap.

use core::ops::ControlFlow;

use crate::math::{Aabb, Vec3, is_finite3};

/// Cells of a row whose x gaps a ball query tables (see
/// [`SortedGrid::for_each_run_in_ball`]).
const ROW_CELLS: usize = 16;

/// A cell-sorted grid of indexed positions over caller-owned storage.
#[derive(Debug)]
pub struct SortedGrid<'a> {
    origin: Vec3,
    cell: f32,
    inv_cell: f32,
    dims: [u32; 3],
    storage: &'a mut [(u32, u32)],
    len: usize,
    cells: usize,
    bounds: Aabb,
    reordered: bool,
}

/// Items addressed by index that [`SortedGrid::reorder`] can permute in place.
pub trait Permute {
    /// One item, moved by value.
    type Item: Copy;
    /// Number of items.
    fn count(&self) -> usize;
    /// Item `i` (`i < count()`).
    fn get(&self, i: usize) -> Self::Item;
    /// Overwrites item `i` (`i < count()`).
    fn set(&mut self, i: usize, item: Self::Item);
}

impl<T: Copy> Permute for [T] {
    type Item = T;
    fn count(&self) -> usize {
        self.len()
    }
    fn get(&self, i: usize) -> T {
        self[i]
    }
    fn set(&mut self, i: usize, item: T) {
        self[i] = item;
    }
}

impl<'a> SortedGrid<'a> {
    /// An empty grid whose capacity is `storage.len()` items.
    pub fn new(storage: &'a mut [(u32, u32)]) -> Self {
        SortedGrid {
            origin: Vec3::new(0.0, 0.0, 0.0),
            cell: 1.0,
            inv_cell: 1.0,
            dims: [1, 1, 1],
            storage,
            len: 0,
            cells: 0,
            bounds: Aabb::EMPTY,
            reordered: false,
        }
    }

    /// Capacity in items.
    pub fn capacity(&self) -> usize {
        self.storage.len()
    }

    /// Rebuilds the grid over `positions` (index = position in the iterator)
    /// with cells of `cell` metres (or larger, see the module doc). Non-finite
    /// positions are skipped; past the capacity, positions are dropped. Returns
    /// the number of finite positions dropped, 0 normally.
    pub fn rebuild(&mut self, positions: impl Iterator<Item = Vec3> + Clone, cell: f32) -> usize {
        self.len = 0;
        self.cells = 0;
        self.bounds = Aabb::EMPTY;
        self.reordered = false;
        let cap = self.storage.len().min(u32::MAX as usize);
        let kept = || {
            positions
                .clone()
                .enumerate()
                .filter(|(_, p)| is_finite3(p))
                .take(cap)
        };
        let mut b = Aabb::EMPTY;
        let mut n = 0;
        for (_, p) in kept() {
            b.extend(&p);
            n += 1;
        }
        let dropped = positions.clone().filter(is_finite3).count() - n;
        if n == 0 {
            return dropped;
        }
        self.bounds = b;
        let mut cell = if cell.is_finite() && cell > 1e-4 {
            cell
        } else {
            0.01
        };
        let ext = b.max - b.min;
        // Grow the cells until the dense table fits in the storage.
        let dims = if !is_finite3(&ext) {
            cell = f32::MAX;
            [1, 1, 1]
        } else {
            let (c, dims) = fit_cells(&ext, cell, n as u64);
            cell = c;
            dims
        };
        self.cell = cell;
        self.inv_cell = 1.0 / cell;
        self.origin = b.min;
        self.dims = [dims[0] as u32, dims[1] as u32, dims[2] as u32];
        let cells = (dims[0] * dims[1] * dims[2]) as usize;
        self.cells = cells;
        // Counting sort: counts, exclusive prefix sums, placement.
        for s in self.storage[..cells].iter_mut() {
            s.0 = 0;
        }
        for (_, p) in kept() {
            let k = self.key_of(&p);
            self.storage[k].0 += 1;
        }
        let mut run = 0u32;
        for s in self.storage[..cells].iter_mut() {
            let c = s.0;
            s.0 = run;
            run += c;
        }
        for (i, p) in kept() {
            let k = self.key_of(&p);
            let at = self.storage[k].0 as usize;
            self.storage[at].1 = i as u32;
            self.storage[k].0 += 1;
        }
        self.len = n;
        dropped
    }

    /// Number of items.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True when the grid holds nothing.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Bounding box of the items.
    pub fn bounds(&self) -> Aabb {
        self.bounds
    }

    /// Index of the `i`-th item in cell order (`None` past the end; `i`
    /// itself after [`SortedGrid::reorder`]).
    pub fn sorted_index(&self, i: usize) -> Option<u32> {
        if i >= self.len {
            None
        } else if self.reordered {
            Some(i as u32)
        } else {
            self.storage.get(i).map(|s| s.1)
        }
    }

    /// Reorders `items` (the positions the grid was built from, by index)
    /// into cell order, so that afterwards the runs of
    /// [`SortedGrid::for_each_run_in`] index `items` directly; the stored order
    /// becomes the identity and its storage holds tags
    /// ([`SortedGrid::set_tag`]). Returns false, changing nothing, when
    /// `items` does not have one entry per grid item or the grid was already
    /// reordered.
    pub fn reorder<P: Permute + ?Sized>(&mut self, items: &mut P) -> bool {
        let n = self.len;
        if items.count() != n || self.reordered {
            return false;
        }
        let order = &mut self.storage[..n];
        // The stored order is a permutation of 0..n by construction; check it
        // anyway so that a broken invariant cannot scramble or panic.
        if order.iter().any(|o| o.1 as usize >= n) {
            return false;
        }
        // Follow each cycle of the permutation, marking placed slots.
        for i in 0..n {
            if order[i].1 as usize == i {
                continue;
            }
            let first = items.get(i);
            let mut j = i;
            for _ in 0..n {
                let k = order[j].1 as usize;
                order[j].1 = j as u32;
                if k == i {
                    items.set(j, first);
                    break;
                }
                items.set(j, items.get(k));
                j = k;
            }
        }
        for o in order.iter_mut() {
            o.1 = 0;
        }
        self.reordered = true;
        true
    }

    /// Sets the tag of item `i` (one `u32` of caller data per item, kept until
    /// the next rebuild; 0 after [`SortedGrid::reorder`]). Returns false,
    /// changing nothing, before a reorder or past the end.
    pub fn set_tag(&mut self, i: usize, tag: u32) -> bool {
        if !self.reordered || i >= self.len {
            return false;
        }
        match self.storage.get_mut(i) {
            Some(s) => {
                s.1 = tag;
                true
            }
            None => false,
        }
    }

    /// The tag of item `i` (`None` before a reorder or past the end).
    pub fn tag(&self, i: usize) -> Option<u32> {
        if !self.reordered || i >= self.len {
            return None;
        }
        self.storage.get(i).map(|s| s.1)
    }

    /// Cell coordinates of `p`, clamped to the grid (NaN maps to cell 0).
    fn cell_of(&self, p: &Vec3) -> [u32; 3] {
        let l = (p - self.origin) * self.inv_cell;
        // `as u32` saturates: negative and NaN give 0.
        [
            (l.x as u32).min(self.dims[0] - 1),
            (l.y as u32).min(self.dims[1] - 1),
            (l.z as u32).min(self.dims[2] - 1),
        ]
    }

    fn key(&self, x: u32, y: u32, z: u32) -> usize {
        ((z * self.dims[1] + y) * self.dims[0] + x) as usize
    }

    fn key_of(&self, p: &Vec3) -> usize {
        let c = self.cell_of(p);
        self.key(c[0], c[1], c[2])
    }

    /// Calls `f(start, end)` for each run `[start, end)` of the cell order
    /// covering the cells that overlap `query` (a superset of the items inside
    /// it; callers test exactly). Runs are visited z-major, then y, each
    /// ascending.
    pub fn for_each_run_in(&self, query: &Aabb, mut f: impl FnMut(usize, usize)) {
        let _ = self.try_for_each_run_in(query, |s, e| {
            f(s, e);
            ControlFlow::Continue(())
        });
    }

    /// [`SortedGrid::for_each_run_in`] until `f` breaks (then `Break`).
    #[inline]
    pub fn try_for_each_run_in(
        &self,
        query: &Aabb,
        mut f: impl FnMut(usize, usize) -> ControlFlow<()>,
    ) -> ControlFlow<()> {
        if self.len == 0 || query.is_empty() {
            return ControlFlow::Continue(());
        }
        if !is_finite3(&query.min) || !is_finite3(&query.max) {
            return ControlFlow::Continue(());
        }
        let b = &self.bounds;
        if query.min.x > b.max.x
            || query.min.y > b.max.y
            || query.min.z > b.max.z
            || query.max.x < b.min.x
            || query.max.y < b.min.y
            || query.max.z < b.min.z
        {
            return ControlFlow::Continue(());
        }
        let lo = self.cell_of(&query.min);
        let hi = self.cell_of(&query.max);
        let table = &self.storage[..self.cells];
        for z in lo[2]..=hi[2] {
            for y in lo[1]..=hi[1] {
                let k0 = self.key(lo[0], y, z);
                let k1 = self.key(hi[0], y, z);
                let start = if k0 == 0 { 0 } else { table[k0 - 1].0 as usize };
                let end = table[k1].0 as usize;
                if start < end {
                    f(start, end)?;
                }
            }
        }
        ControlFlow::Continue(())
    }

    /// Like [`SortedGrid::for_each_run_in`] for the ball of radius `r` about
    /// `c`: rows whose cells miss the ball are skipped and each row is trimmed
    /// to the cells its chord through the ball crosses (a superset of the
    /// items inside the ball, much smaller than its bounding box's).
    #[inline(always)]
    pub fn for_each_run_in_ball(&self, c: &Vec3, r: f32, mut f: impl FnMut(usize, usize)) {
        if self.len == 0 || !is_finite3(c) || !(r >= 0.0) || !r.is_finite() {
            return;
        }
        let d = Vec3::new(r, r, r);
        let b = &self.bounds;
        let (qmin, qmax) = (c - d, c + d);
        if qmin.x > b.max.x
            || qmin.y > b.max.y
            || qmin.z > b.max.z
            || qmax.x < b.min.x
            || qmax.y < b.min.y
            || qmax.z < b.min.z
        {
            return;
        }
        let lo = self.cell_of(&qmin);
        let hi = self.cell_of(&qmax);
        // A hair of slack for items rounded into a neighbouring cell.
        let r2 = r * r * (1.0 + 1e-4) + 1e-12;
        let gap = |v: f32, lo: f32, cell: f32| (lo - v).max(v - (lo + cell)).max(0.0);
        let table = &self.storage[..self.cells];
        // The squared x gaps of the row's cells, once per query: a row then
        // keeps the cells whose gap fits in its chord's half-length (the
        // cells the chord crosses) without a square root. Balls wider than
        // the table take the chord's ends by `sqrt`.
        let nx = (hi[0] - lo[0] + 1) as usize;
        let mut gx2 = [0.0f32; ROW_CELLS];
        let tabled = nx <= ROW_CELLS;
        if tabled {
            for (i, g2) in gx2.iter_mut().enumerate().take(nx) {
                let x = lo[0] + i as u32;
                let g = gap(c.x, self.origin.x + x as f32 * self.cell, self.cell);
                *g2 = g * g;
            }
        }
        for z in lo[2]..=hi[2] {
            let dz = gap(c.z, self.origin.z + z as f32 * self.cell, self.cell);
            let rz = r2 - dz * dz;
            if rz < 0.0 {
                continue;
            }
            for y in lo[1]..=hi[1] {
                let dy = gap(c.y, self.origin.y + y as f32 * self.cell, self.cell);
                let ry = rz - dy * dy;
                if ry < 0.0 {
                    continue;
                }
                let (x0, x1) = if tabled {
                    let row = &gx2[..nx];
                    let Some(a) = row.iter().position(|&g2| g2 <= ry) else {
                        continue;
                    };
                    let b = row.iter().rposition(|&g2| g2 <= ry).unwrap_or(a);
                    (lo[0] + a as u32, lo[0] + b as u32)
                } else {
                    let h = libm::sqrtf(ry);
                    (
                        self.cell_of(&Vec3::new(c.x - h, 0.0, 0.0))[0].max(lo[0]),
                        self.cell_of(&Vec3::new(c.x + h, 0.0, 0.0))[0].min(hi[0]),
                    )
                };
                let k0 = self.key(x0, y, z);
                let k1 = self.key(x1, y, z);
                let start = if k0 == 0 { 0 } else { table[k0 - 1].0 as usize };
                let end = table[k1].0 as usize;
                if start < end {
                    f(start, end);
                }
            }
        }
    }

    /// An upper bound, over balls of radius `r` centred anywhere, of the summed
    /// weight of the items inside: the largest total over the cells a ball
    /// centred in one cell can reach (centres outside the grid reach no more
    /// than from the nearest cell). `run_weight(start, end)` is the weight of
    /// the run `[start, end)` of the cell order. 0 when empty or `r` is not
    /// finite (queries then visit nothing).
    pub fn max_ball_weight(&self, r: f32, run_weight: impl Fn(usize, usize) -> f32) -> f32 {
        if self.len == 0 || !(r >= 0.0) || !r.is_finite() {
            return 0.0;
        }
        let d = [
            self.dims[0] as i64,
            self.dims[1] as i64,
            self.dims[2] as i64,
        ];
        // Cells up to m away can hold points within r of a centre in this one.
        let m = ((r * self.inv_cell) as i64 + 1).min(d[0].max(d[1]).max(d[2]));
        let r2 = r * r * (1.0 + 1e-4) + 1e-12;
        let gap = |k: i64| (k.abs() - 1).max(0) as f32 * self.cell;
        let table = &self.storage[..self.cells];
        let end = |k: usize| table.get(k).map_or(0, |t| t.0 as usize);
        let mut best = 0.0f32;
        for z in 0..d[2] {
            for y in 0..d[1] {
                for x in 0..d[0] {
                    let mut sum = 0.0f32;
                    for dz in -m..=m {
                        let zz = z + dz;
                        let rz = r2 - gap(dz) * gap(dz);
                        if zz < 0 || zz >= d[2] || rz < 0.0 {
                            continue;
                        }
                        for dy in -m..=m {
                            let yy = y + dy;
                            let ry = rz - gap(dy) * gap(dy);
                            if yy < 0 || yy >= d[1] || ry < 0.0 {
                                continue;
                            }
                            let mx = ((libm::sqrtf(ry) * self.inv_cell) as i64 + 1).min(m);
                            let x0 = (x - mx).max(0) as u32;
                            let x1 = (x + mx).min(d[0] - 1) as u32;
                            let k0 = self.key(x0, yy as u32, zz as u32);
                            let k1 = self.key(x1, yy as u32, zz as u32);
                            let start = if k0 == 0 { 0 } else { end(k0 - 1) };
                            let stop = end(k1);
                            if start < stop {
                                sum += run_weight(start, stop);
                            }
                        }
                    }
                    best = best.max(sum);
                }
            }
        }
        best
    }

    /// Calls `f(index)` for every item whose cell overlaps `query` (a superset
    /// of the items inside it; callers test exactly).
    pub fn for_each_in(&self, query: &Aabb, mut f: impl FnMut(u32)) {
        let _ = self.try_for_each_in(query, |i| {
            f(i);
            ControlFlow::Continue(())
        });
    }

    /// [`SortedGrid::for_each_in`] until `f` breaks (then `Break`).
    #[inline]
    pub fn try_for_each_in(
        &self,
        query: &Aabb,
        mut f: impl FnMut(u32) -> ControlFlow<()>,
    ) -> ControlFlow<()> {
        let order = &self.storage[..self.len];
        let reordered = self.reordered;
        self.try_for_each_run_in(query, |s, e| {
            if reordered {
                (s..e).try_for_each(|i| f(i as u32))
            } else {
                order[s..e].iter().try_for_each(|o| f(o.1))
            }
        })
    }
}

/// The cell edge (`cell`, or grown by ×1.25 steps) and the cells per axis
/// (at most 2²⁰ + 1 each) of the first dense grid over a box of extent `ext`
/// (finite, non-negative) that has at most `cap` cells (`cap` ≥ 1).
pub(crate) fn fit_cells(ext: &Vec3, mut cell: f32, cap: u64) -> (f32, [u64; 3]) {
    loop {
        let d = |e: f32| ((e / cell) as u64).min(1 << 20) + 1;
        let dims = [d(ext.x), d(ext.y), d(ext.z)];
        if dims[0] * dims[1] * dims[2] <= cap {
            return (cell, dims);
        }
        cell *= 1.25;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_query_finds_exactly_the_inside_points() {
        let mut rng = crate::rng::Prng::new(11);
        let pts: heapless::Vec<Vec3, 2000> = (0..2000)
            .map(|_| {
                Vec3::new(
                    rng.uniform(-0.1, 0.1),
                    rng.uniform(-0.1, 0.1),
                    rng.uniform(0.0, 0.2),
                )
            })
            .collect();
        for cell in [0.013, 0.004, 0.1] {
            let mut store = [(0u32, 0u32); 2000];
            let mut g = SortedGrid::new(&mut store);
            assert_eq!(g.rebuild(pts.iter().copied(), cell), 0);
            // Every index appears exactly once in the cell order.
            let mut seen = [false; 2000];
            for i in 0..2000 {
                let j = g.sorted_index(i).unwrap() as usize;
                assert!(!seen[j]);
                seen[j] = true;
            }
            assert_eq!(g.sorted_index(2000), None);
            for _ in 0..50 {
                let c = Vec3::new(
                    rng.uniform(-0.12, 0.12),
                    rng.uniform(-0.12, 0.12),
                    rng.uniform(-0.02, 0.22),
                );
                let q = Aabb::from_corners(c, c + Vec3::new(0.03, 0.05, 0.02));
                let mut found = 0;
                let mut visits = 0;
                g.for_each_in(&q, |i| {
                    visits += 1;
                    if q.contains(&pts[i as usize]) {
                        found += 1;
                    }
                });
                let want = pts.iter().filter(|p| q.contains(p)).count();
                assert_eq!(found, want);
                assert!(visits <= 2000);
            }
        }
        // Ball queries find every point inside the ball, visiting fewer.
        let mut store = [(0u32, 0u32); 2000];
        let mut g = SortedGrid::new(&mut store);
        g.rebuild(pts.iter().copied(), 0.01);
        let mut order = [0usize; 2000];
        for (i, o) in order.iter_mut().enumerate() {
            *o = g.sorted_index(i).unwrap() as usize;
        }
        let (mut visits_ball, mut visits_box) = (0, 0);
        for _ in 0..200 {
            let c = Vec3::new(
                rng.uniform(-0.12, 0.12),
                rng.uniform(-0.12, 0.12),
                rng.uniform(-0.02, 0.22),
            );
            // Mostly balls whose rows fit the x-gap table; one in five wider
            // (more than `ROW_CELLS` cells across: chord ends by sqrt).
            let r = if rng.below(5) == 0 {
                rng.uniform(0.09, 0.11)
            } else {
                rng.uniform(0.0, 0.04)
            };
            let mut found = 0;
            g.for_each_run_in_ball(&c, r, |s, e| {
                for &i in &order[s..e] {
                    visits_ball += 1;
                    found += ((pts[i] - c).norm() <= r) as usize;
                }
            });
            let want = pts.iter().filter(|p| (*p - c).norm() <= r).count();
            assert_eq!(found, want);
            let d = Vec3::new(r, r, r);
            g.for_each_in(&Aabb::from_corners(c - d, c + d), |_| visits_box += 1);
        }
        assert!(
            visits_ball * 4 < visits_box * 3,
            "{visits_ball} {visits_box}"
        );
        // The ball-weight bound (unit weights: a count) holds for balls about
        // every point and random centres, and is no looser than a cell block.
        let r = 0.025;
        let bound = g.max_ball_weight(r, |s, e| (e - s) as f32);
        let mut most = 0;
        for i in 0..2200 {
            let c = if i < 2000 {
                pts[i]
            } else {
                Vec3::new(
                    rng.uniform(-0.3, 0.3),
                    rng.uniform(-0.3, 0.3),
                    rng.uniform(-0.2, 0.4),
                )
            };
            let n = pts.iter().filter(|p| (*p - c).norm() < r).count();
            assert!(n as f32 <= bound, "{n} > {bound}");
            most = most.max(n);
        }
        assert!(
            bound < 2000.0 && bound <= 30.0 * most as f32,
            "{bound} {most}"
        );
        assert_eq!(g.max_ball_weight(f32::NAN, |s, e| (e - s) as f32), 0.0);
        let mut store10 = [(0u32, 0u32); 10];
        let mut small = SortedGrid::new(&mut store10);
        assert_eq!(small.rebuild(pts.iter().copied(), 0.01), 1990);
        assert_eq!(small.len(), 10);
        // The ten kept points are the first ten, all found by a covering query.
        let mut found = [false; 10];
        small.for_each_in(
            &Aabb::from_corners(Vec3::new(-1.0, -1.0, -1.0), Vec3::new(1.0, 1.0, 1.0)),
            |i| found[i as usize] = true,
        );
        assert!(found.iter().all(|&f| f));
    }

    #[test]
    fn cells_run_in_order_and_skip_non_finite() {
        // Points on a line along x, one per 1 cm, with NaNs between.
        let pts: [Vec3; 21] = core::array::from_fn(|i| {
            if i % 2 == 1 {
                Vec3::new(f32::NAN, 0.0, 0.0)
            } else {
                // Cell k holds x in [0.01 k, 0.01 (k + 1)); the grid starts
                // at the smallest x, 0.
                let k = 10 - i / 2;
                let x = if k == 0 { 0.0 } else { 0.01 * k as f32 + 0.005 };
                Vec3::new(x, 0.0, 0.0)
            }
        });
        let mut store = [(0u32, 0u32); 21];
        let mut g = SortedGrid::new(&mut store);
        assert_eq!(g.rebuild(pts.iter().copied(), 0.01), 0);
        assert_eq!(g.len(), 11);
        // Cell order is ascending x: the last point (smallest x) comes first.
        assert_eq!(g.sorted_index(0), Some(20));
        assert_eq!(g.sorted_index(10), Some(0));
        let mut runs = 0;
        g.for_each_run_in(
            &Aabb::from_corners(Vec3::new(0.021, -0.1, -0.1), Vec3::new(0.049, 0.1, 0.1)),
            |s, e| {
                runs += 1;
                assert_eq!((s, e), (2, 5));
            },
        );
        assert_eq!(runs, 1);
        // With NaNs skipped the indices are not 0..len: no reordering.
        let mut eleven = [0.0f32; 11];
        assert!(!g.reorder(&mut eleven[..]));
        // Reordering items by the cell order sorts them by x here.
        let finite: [Vec3; 11] = core::array::from_fn(|i| pts[2 * i]);
        let mut store11 = [(0u32, 0u32); 11];
        let mut g11 = SortedGrid::new(&mut store11);
        assert_eq!(g11.rebuild(finite.iter().copied(), 0.01), 0);
        let mut xs: [f32; 11] = core::array::from_fn(|i| finite[i].x);
        let mut wrong = [0.0f32; 3];
        assert!(!g11.reorder(&mut wrong[..]));
        assert!(g11.reorder(&mut xs[..]));
        assert!(
            !g11.reorder(&mut xs[..]),
            "a second reorder changes nothing"
        );
        // Tags live in the freed order storage, only after a reorder.
        assert!(!g.set_tag(0, 7));
        assert_eq!(g.tag(0), None);
        assert!(g11.set_tag(3, 7));
        assert!(!g11.set_tag(11, 1));
        assert_eq!(
            (g11.tag(3), g11.tag(0), g11.tag(11)),
            (Some(7), Some(0), None)
        );
        // Queries of a reordered grid index the reordered items.
        let mut hits = 0;
        g11.for_each_in(
            &Aabb::from_corners(Vec3::new(0.021, -0.1, -0.1), Vec3::new(0.049, 0.1, 0.1)),
            |i| {
                hits += 1;
                assert!(xs[i as usize] > 0.02 && xs[i as usize] < 0.05);
            },
        );
        assert_eq!(hits, 3);
        assert!(xs.windows(2).all(|w| w[0] < w[1]), "{xs:?}");
        assert_eq!(g11.sorted_index(0), Some(0));
        assert_eq!(g11.sorted_index(10), Some(10));
        let nan = Aabb {
            min: Vec3::new(f32::NAN, 0.0, 0.0),
            max: Vec3::new(0.1, 0.1, 0.1),
        };
        g.for_each_in(&nan, |_| panic!("NaN query visits nothing"));
        g.for_each_run_in_ball(&Vec3::new(0.0, f32::NAN, 0.0), 0.1, |_, _| {
            panic!("NaN centre visits nothing")
        });
        g.for_each_run_in_ball(&Vec3::zeros(), f32::NAN, |_, _| {
            panic!("NaN radius visits nothing")
        });
        let mut empty: [(u32, u32); 0] = [];
        let mut e = SortedGrid::new(&mut empty);
        assert_eq!(e.rebuild(pts.iter().copied(), 0.01), 11);
        assert!(e.is_empty());
    }
}
