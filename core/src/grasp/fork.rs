//! Splitting a plan's stages into independent chunks, so that a host with
//! threads can spread them over its cores while a bare-metal target runs them
//! one after the other — with the same result, bit for bit.
//!
//! Every candidate of [`super::Planner::plan_forked`] draws from its own
//! stream (derived from the plan's seed and the candidate's index) and writes
//! only its own slot, and the counters of [`super::PlanStats`] are sums. So the
//! order in which the chunks run, and on which thread, cannot change the
//! ranked list or the statistics. The core has no threads: it hands the
//! chunks to a [`Fork`], which the host implements (`gazegrasp_sim::Threads`
//! runs them on scoped threads); [`Sequential`] runs them in order.

use super::planner::{Candidate, PlanStats};

/// The most chunks one stage is split into (contiguous ranges of candidates
/// of nearly equal length; more chunks than threads balance the load, since
/// candidates differ in cost).
pub const FORK_CHUNKS: usize = 16;

/// One chunk of a planning stage: the slots of candidates `first ..
/// first + len`, and the counters of the work done on them.
#[derive(Debug)]
pub struct Chunk<'c> {
    pub(super) first: usize,
    pub(super) slots: &'c mut [Candidate],
    /// Slots written from the start (stage one writes its candidates
    /// compactly: a draw that yields none leaves no gap).
    pub(super) filled: usize,
    pub(super) stats: PlanStats,
}

impl Chunk<'_> {
    /// Index of the chunk's first candidate in its stage.
    pub fn first(&self) -> usize {
        self.first
    }

    /// Number of candidates in the chunk.
    pub fn len(&self) -> usize {
        self.slots.len()
    }

    /// True for a chunk of no candidates.
    pub fn is_empty(&self) -> bool {
        self.slots.is_empty()
    }
}

/// Runs the chunks of a planning stage.
pub trait Fork {
    /// Calls `job` exactly once on every chunk, in any order and on any
    /// threads, and returns when every call has returned. A chunk left out
    /// loses its candidates (the plan stays well-formed); a chunk run twice
    /// counts its work twice.
    fn fork(&self, chunks: &mut [Chunk<'_>], job: &(dyn Fn(&mut Chunk<'_>) + Sync));

    /// Calls `a` and `b` once each, possibly at the same time on two
    /// threads, and returns when both have returned. The two must not
    /// depend on each other (the borrow checker sees to that: each holds
    /// its own `&mut`). The default calls `a`, then `b`, on the calling
    /// thread.
    fn join(&self, a: &mut (dyn FnMut() + Send), b: &mut (dyn FnMut() + Send)) {
        a();
        b();
    }
}

/// Runs the chunks one after the other, in order, on the calling thread.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Sequential;

impl Fork for Sequential {
    fn fork(&self, chunks: &mut [Chunk<'_>], job: &(dyn Fn(&mut Chunk<'_>) + Sync)) {
        for c in chunks.iter_mut() {
            job(c);
        }
    }
}

/// Splits `slots` into at most [`FORK_CHUNKS`] chunks, runs `job` on them
/// through `fork`, adds their counters to `stats`, and — with `compact` —
/// moves each chunk's filled slots to the front in chunk order (what a single
/// pass writing slot after slot would have left). Returns the number of slots
/// filled in total (`slots.len()` without `compact`).
pub(super) fn run_chunks(
    fork: &dyn Fork,
    slots: &mut [Candidate],
    compact: bool,
    job: &(dyn Fn(&mut Chunk<'_>) + Sync),
    stats: &mut PlanStats,
) -> usize {
    let n = slots.len();
    if n == 0 {
        return 0;
    }
    let per = n.div_ceil(FORK_CHUNKS).max(1);
    // (first, filled) of every chunk, for the compaction.
    let mut layout = [(0usize, 0usize); FORK_CHUNKS];
    let mut count = 0;
    {
        let mut chunks: heapless::Vec<Chunk<'_>, FORK_CHUNKS> = heapless::Vec::new();
        let mut rest: &mut [Candidate] = slots;
        let mut first = 0;
        while !rest.is_empty() {
            let k = per.min(rest.len());
            let (a, b) = core::mem::take(&mut rest).split_at_mut(k);
            // At most FORK_CHUNKS chunks of `per` = ⌈n / FORK_CHUNKS⌉ slots.
            if chunks
                .push(Chunk {
                    first,
                    slots: a,
                    filled: 0,
                    stats: PlanStats::default(),
                })
                .is_err()
            {
                break;
            }
            first += k;
            rest = b;
        }
        fork.fork(&mut chunks, job);
        for (c, l) in chunks.iter().zip(layout.iter_mut()) {
            stats.absorb(&c.stats);
            *l = (c.first, c.filled.min(c.slots.len()));
            count += 1;
        }
    }
    if !compact {
        return n;
    }
    let mut at = 0;
    for &(first, filled) in &layout[..count] {
        if filled > 0 && first + filled <= n {
            slots.copy_within(first..first + filled, at);
            at += filled;
        }
    }
    at
}
