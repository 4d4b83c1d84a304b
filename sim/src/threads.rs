//! The planner's stages on the host's threads: a [`Fork`] over
//! `std::thread::scope`.
//!
//! Chunks are handed out from a shared queue, one at a time, to as many
//! threads as asked for (the calling thread is one of them); which thread runs
//! which chunk varies from run to run, the plan does not (see
//! `gazegrasp_core::grasp::fork`).

use std::sync::Mutex;

use gazegrasp_core::grasp::{Chunk, Fork, Sequential};

/// A [`Fork`] that runs chunks on up to `n` threads.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Threads {
    n: usize,
}

impl Threads {
    /// Up to `n` threads (at least one: 0 means one).
    pub fn new(n: usize) -> Threads {
        Threads { n: n.max(1) }
    }

    /// As many threads as the machine runs at once
    /// (`std::thread::available_parallelism`, one if unknown).
    pub fn available() -> Threads {
        Threads::new(std::thread::available_parallelism().map_or(1, |n| n.get()))
    }

    /// The number of threads.
    pub fn count(&self) -> usize {
        self.n
    }
}

impl Default for Threads {
    fn default() -> Self {
        Threads::new(1)
    }
}

impl Fork for Threads {
    fn fork(&self, chunks: &mut [Chunk<'_>], job: &(dyn Fn(&mut Chunk<'_>) + Sync)) {
        let n = self.n.min(chunks.len());
        if n <= 1 {
            Sequential.fork(chunks, job);
            return;
        }
        let queue = Mutex::new(chunks.iter_mut());
        let work = || {
            loop {
                // A poisoned queue means another worker panicked; the scope
                // re-raises that panic once every worker has stopped.
                let next = match queue.lock() {
                    Ok(mut q) => q.next(),
                    Err(_) => None,
                };
                match next {
                    Some(c) => job(c),
                    None => break,
                }
            }
        };
        std::thread::scope(|s| {
            for _ in 1..n {
                s.spawn(work);
            }
            work();
        });
    }

    /// With more than one thread, `a` runs on a thread of its own while `b`
    /// runs on the calling one (a `fork` inside `b` then starts its own
    /// threads beside `a`'s: for a while there are more threads than the
    /// count, which only the wall time sees).
    fn join(&self, a: &mut (dyn FnMut() + Send), b: &mut (dyn FnMut() + Send)) {
        if self.n <= 1 {
            a();
            b();
            return;
        }
        std::thread::scope(|s| {
            s.spawn(a);
            b();
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grasp_plan::{PlannerBuffers, builtin_model};
    use gazegrasp_core::grasp::synthetic::box_surface;
    use gazegrasp_core::grasp::{Candidate, GraspType, PlanStats, Plane, Planner, PlannerConfig};
    use gazegrasp_core::math::Vec3;
    use gazegrasp_core::rng::Prng;
    use gazegrasp_core::surface::SurfacePoint;
    use std::sync::atomic::{AtomicUsize, Ordering};

    /// Runs the chunks last first, counting them.
    struct Backwards(AtomicUsize);

    impl Fork for Backwards {
        fn fork(&self, chunks: &mut [Chunk<'_>], job: &(dyn Fn(&mut Chunk<'_>) + Sync)) {
            for c in chunks.iter_mut().rev() {
                self.0.fetch_add(1, Ordering::Relaxed);
                job(c);
            }
        }
    }

    fn cloud() -> Vec<SurfacePoint> {
        let mut c = Vec::new();
        let h = Vec3::new(0.04, 0.025, 0.06);
        box_surface(Vec3::new(0.0, 0.0, h.z), h, 0.004, false, |p| c.push(p));
        crate::grasp_features::estimate_curvatures(&mut c, 0.015);
        c
    }

    fn plan(t: GraspType, cloud: &[SurfacePoint], fork: &dyn Fork) -> (Vec<Candidate>, PlanStats) {
        let planner = Planner::new(PlannerConfig {
            table: Some(Plane {
                normal: Vec3::z(),
                offset: 0.0,
            }),
            seat_hand: true,
            ..PlannerConfig::default()
        });
        let m = builtin_model(t).unwrap();
        let mut b = PlannerBuffers::new(cloud.len(), 1024, 400);
        let mut ws = b.workspace();
        let mut out = vec![Candidate::ZERO; 40];
        let s = planner
            .plan_forked(&m, cloud, &mut ws, &mut out, &mut Prng::new(7), fork)
            .unwrap();
        out.truncate(s.candidates);
        (out, s)
    }

    fn bits(c: &[Candidate]) -> Vec<(u32, u32, [u32; 7])> {
        c.iter()
            .map(|c| {
                let t = c.world_from_hand.translation.vector;
                let q = c.world_from_hand.rotation.coords;
                (
                    c.origin,
                    c.score.to_bits(),
                    [t.x, t.y, t.z, q.x, q.y, q.z, q.w].map(f32::to_bits),
                )
            })
            .collect()
    }

    #[test]
    fn threads_never_fall_below_one() {
        assert_eq!(Threads::new(0).count(), 1);
        assert_eq!(Threads::new(3).count(), 3);
        assert!(Threads::available().count() >= 1);
    }

    #[test]
    fn a_plan_is_the_same_on_any_number_of_threads_and_in_any_chunk_order() {
        let cloud = cloud();
        for t in GraspType::ALL {
            let (one, s1) = plan(t, &cloud, &Sequential);
            assert!(!one.is_empty(), "{t:?}: the box has grasps");
            assert_eq!(s1.stage1, 400);
            for n in [2, 3, 5] {
                let (many, sn) = plan(t, &cloud, &Threads::new(n));
                assert_eq!(bits(&one), bits(&many), "{t:?} on {n} threads");
                assert_eq!(s1, sn, "{t:?} on {n} threads: the counters");
            }
            let back = Backwards(AtomicUsize::new(0));
            let (rev, sr) = plan(t, &cloud, &back);
            assert_eq!(bits(&one), bits(&rev), "{t:?}, chunks last first");
            assert_eq!(s1, sr);
            // Both stages ran in chunks of ⌈n / FORK_CHUNKS⌉ candidates: 16
            // of 25 for stage one's 400, 14 of 3 for stage two's 40; then
            // the hold test on the best `hold_top` (2) of the output, one
            // chunk each.
            let chunks = |n: usize| n.div_ceil(n.div_ceil(gazegrasp_core::grasp::FORK_CHUNKS));
            assert_eq!(s1.stage2, 40);
            let held = s1.candidates.min(PlannerConfig::default().hold_top);
            assert_eq!(
                back.0.load(Ordering::Relaxed),
                chunks(400) + chunks(40) + chunks(held)
            );
        }
    }

    #[test]
    fn join_runs_both_sides_once_on_two_threads_or_in_turn_on_one() {
        use std::sync::Mutex;
        for n in [1, 2, 4] {
            let seen: Mutex<Vec<(char, std::thread::ThreadId)>> = Mutex::new(Vec::new());
            let note = |c: char| seen.lock().unwrap().push((c, std::thread::current().id()));
            Threads::new(n).join(&mut || note('a'), &mut || note('b'));
            let seen = seen.into_inner().unwrap();
            let mut sides: Vec<char> = seen.iter().map(|s| s.0).collect();
            sides.sort();
            assert_eq!(sides, ['a', 'b'], "{n} threads");
            let here = std::thread::current().id();
            let b = seen.iter().find(|s| s.0 == 'b').unwrap();
            let a = seen.iter().find(|s| s.0 == 'a').unwrap();
            // `b` always runs on the caller; `a` beside it when there are
            // threads, first and on the caller when there are none.
            assert_eq!(b.1, here, "{n} threads");
            if n == 1 {
                assert_eq!(seen[0].0, 'a');
                assert_eq!(a.1, here);
            } else {
                assert_ne!(a.1, here, "{n} threads");
            }
        }
    }
}
