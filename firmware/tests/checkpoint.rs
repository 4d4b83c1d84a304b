//! Checkpoint and resume of a whole simulated trial (issue 8): a checkpoint
//! taken at any step holds the whole state (re-saving a resumed trial gives
//! the same bytes), resuming continues with the same trace as the
//! uninterrupted run, and a corrupted or truncated checkpoint is refused and
//! the trial starts fresh.

use gazegrasp_core::controller::{Phase, TraceEvent};
use gazegrasp_core::grasp::GraspType;
use gazegrasp_core::snapshot::SnapshotError;
use gazegrasp_firmware::trial::{
    CheckpointInfo, HostStorage, NoObserver, Progress, SimDevices, Trial, TrialSetup, learn_models,
};
use gazegrasp_sim::faults::FaultPlan;
use gazegrasp_sim::scene::builtin_scene;
use std::cell::RefCell;

fn setup() -> TrialSetup {
    TrialSetup::new(builtin_scene("coke").expect("built-in scene"), 3)
}

#[test]
fn checkpoints_hold_the_whole_state_and_resume_the_same_trace() {
    let models = learn_models(&[GraspType::Pinch]).unwrap();
    let setup = setup();
    let mut store_a = HostStorage::new(&setup.capacities, setup.pixels());
    let mut store_b = HostStorage::new(&setup.capacities, setup.pixels());
    let obs = RefCell::new(NoObserver);
    let mut dev_a = SimDevices::new(FaultPlan::none(), &obs);
    let mut dev_b = SimDevices::new(FaultPlan::none(), &obs);
    let mut a = Trial::new(&setup, &models, &mut store_a, &mut dev_a).unwrap();
    let mut b = Trial::new(&setup, &models, &mut store_b, &mut dev_b).unwrap();

    // Run A uninterrupted, checkpointing at every step; after each, B resumes
    // the checkpoint and must save exactly the same bytes back.
    let mut trace: Vec<TraceEvent> = Vec::new();
    let mut checkpoints: Vec<(usize, Vec<u8>)> = Vec::new();
    let mut steps = 0;
    loop {
        let cp = a.checkpoint().unwrap();
        let info = CheckpointInfo::read(&cp).unwrap();
        assert_eq!((info.scene.as_str(), info.seed), ("coke", 3));
        b.resume(&cp).unwrap();
        assert_eq!(b.controller().state(), a.controller().state());
        let again = b.checkpoint().unwrap();
        assert!(again == cp, "step {steps}: re-saved checkpoint differs");
        checkpoints.push((trace.len(), cp));
        let p = a.advance(&mut |e| trace.push(*e)).unwrap();
        if p == Progress::Ended {
            break;
        }
        steps += 1;
        assert!(steps < 500, "the trial does not end");
    }
    assert!(a.controller().phase().is_terminal());
    assert!(steps >= 4, "only {steps} steps");
    let end = a.finish().unwrap();
    assert_eq!(end.trace, trace);

    // Resume from a checkpoint in the middle, and from the one before the
    // last step: the rest of the trace is the uninterrupted run's.
    for pick in [checkpoints.len() / 2, checkpoints.len() - 2] {
        let (at, cp) = &checkpoints[pick];
        b.resume(cp).unwrap();
        let mut rest = Vec::new();
        while b.advance(&mut |e| rest.push(*e)).unwrap() != Progress::Ended {}
        assert_eq!(
            &rest[..],
            &trace[*at..],
            "resumed at step {pick} (event {at})"
        );
        assert_eq!(b.controller().summary(), end.summary);
    }
}

#[test]
fn damaged_checkpoints_are_refused_and_the_trial_starts_fresh() {
    let models = learn_models(&[GraspType::Pinch]).unwrap();
    let setup = setup();
    let mut store = HostStorage::new(&setup.capacities, setup.pixels());
    let obs = RefCell::new(NoObserver);
    let mut dev = SimDevices::new(FaultPlan::none(), &obs);
    let mut t = Trial::new(&setup, &models, &mut store, &mut dev).unwrap();
    let mut first_step = Vec::new();
    t.advance(&mut |e| first_step.push(*e)).unwrap();
    let mut more = Vec::new();
    t.advance(&mut |e| more.push(*e)).unwrap();
    let cp = t.checkpoint().unwrap();
    assert!(!t.controller().state().visited.is_empty());

    let fresh_start = |t: &mut Trial<'_, '_, SimDevices<'_, NoObserver>>| {
        assert_eq!(t.controller().phase(), Phase::Explore);
        assert_eq!(t.controller().state().visited.len(), 0);
        assert_eq!(t.clock().now().as_micros(), 0);
        // The fresh trial is the same trial as at the start.
        let mut again = Vec::new();
        t.advance(&mut |e| again.push(*e)).unwrap();
        assert_eq!(again, first_step);
    };

    // One flipped bit in the payload.
    let mut bad = cp.clone();
    let i = bad.len() / 2;
    bad[i] ^= 0x10;
    assert_eq!(t.resume(&bad), Err(SnapshotError::Checksum));
    fresh_start(&mut t);

    // Truncated.
    t.resume(&cp).unwrap();
    assert_eq!(
        t.resume(&cp[..cp.len() - 100]),
        Err(SnapshotError::Truncated)
    );
    fresh_start(&mut t);

    // Not a snapshot at all.
    assert_eq!(t.resume(b"hello"), Err(SnapshotError::Truncated));
    assert_eq!(
        t.resume(&[b'X'; 64]),
        Err(SnapshotError::BadMagic),
        "garbage"
    );
    fresh_start(&mut t);

    // A fresh checkpoint of another setup's trial.
    let checkpoint_of = |other: &TrialSetup| {
        let mut store = HostStorage::new(&other.capacities, other.pixels());
        let mut dev = SimDevices::new(FaultPlan::none(), &obs);
        let t = Trial::new(other, &models, &mut store, &mut dev).unwrap();
        t.checkpoint().unwrap()
    };

    // A checkpoint of another seed does not fit this trial.
    let cp2 = checkpoint_of(&TrialSetup::new(builtin_scene("coke").unwrap(), 4));
    assert_eq!(t.resume(&cp2), Err(SnapshotError::Mismatch));
    fresh_start(&mut t);

    // Nor does one of the same scene and seed taken with another camera
    // (its frames would not be this trial's) or another planner.
    let tweaks: [fn(&mut TrialSetup); 3] = [
        |s| s.noise = false,
        |s| s.shadows = true,
        |s| s.planner.stage2_steps += 1,
    ];
    for tweak in tweaks {
        let mut other = setup.clone();
        tweak(&mut other);
        assert_ne!(other.rig_id(), setup.rig_id());
        assert_eq!(
            t.resume(&checkpoint_of(&other)),
            Err(SnapshotError::Mismatch)
        );
        fresh_start(&mut t);
    }
    // The planner's thread count changes no trace, and no fingerprint.
    let mut threads = setup.clone();
    threads.threads = 2;
    assert_eq!(threads.rig_id(), setup.rig_id());

    // And the good one still resumes.
    t.resume(&cp).unwrap();
    assert!(!t.controller().state().visited.is_empty());
}
