//! The simulated DLR/HIT II hand as a `hal::hand::Hand`.
//!
//! It follows joint targets at once (clamped to the joint limits, with the
//! coupling J4 = J3 implicit in the 15-DOF vector), reports them back as
//! feedback, and refuses motion after [`SimHand::inject_fault`] until reset.
//! What the fingers touch is the judge's business ([`crate::judge`]); this
//! device only carries the commands of the runner.

use gazegrasp_hal::hand::{self as hal_hand, HandFeedback, JointTargets, Joints};

/// The simulated hand.
#[derive(Clone, Debug, Default)]
pub struct SimHand {
    position: Joints,
    fault: Option<hal_hand::ErrorKind>,
    holding: bool,
    commands: u64,
}

impl SimHand {
    /// An open hand (all joints at 0).
    pub fn new() -> SimHand {
        SimHand::default()
    }

    /// Makes every later call fail with `kind` until [`hal_hand::Hand::reset`].
    pub fn inject_fault(&mut self, kind: hal_hand::ErrorKind) {
        self.fault = Some(kind);
    }

    /// Accepted target commands so far.
    pub fn commands(&self) -> u64 {
        self.commands
    }

    /// True after a hold and before the next accepted target.
    pub fn is_holding(&self) -> bool {
        self.holding
    }

    /// The current joint angles.
    pub fn position(&self) -> Joints {
        self.position
    }
}

impl hal_hand::ErrorType for SimHand {
    type Error = hal_hand::ErrorKind;
}

impl hal_hand::Hand for SimHand {
    fn set_targets(&mut self, targets: &JointTargets) -> Result<(), hal_hand::ErrorKind> {
        if let Some(k) = self.fault {
            return Err(k);
        }
        if !targets.is_valid() {
            return Err(hal_hand::ErrorKind::InvalidTarget);
        }
        for (i, (p, t)) in self
            .position
            .iter_mut()
            .zip(targets.position.iter())
            .enumerate()
        {
            let (lo, hi) = hal_hand::limits(i);
            *p = t.clamp(lo, hi);
        }
        self.holding = false;
        self.commands += 1;
        Ok(())
    }

    fn hold(&mut self) -> Result<(), hal_hand::ErrorKind> {
        self.holding = true;
        Ok(())
    }

    fn feedback(&mut self) -> Result<HandFeedback, hal_hand::ErrorKind> {
        if let Some(k) = self.fault {
            return Err(k);
        }
        Ok(HandFeedback {
            position: self.position,
            velocity: [0.0; hal_hand::DOF],
            torque: [0.0; hal_hand::DOF],
            enabled: [true; hal_hand::FINGERS],
        })
    }

    fn reset(&mut self) -> Result<(), hal_hand::ErrorKind> {
        self.fault = None;
        self.holding = true;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gazegrasp_hal::hand::Hand;

    #[test]
    fn follows_clamped_targets_and_faults_until_reset() {
        let mut h = SimHand::new();
        let mut t = [0.0; hal_hand::DOF];
        t[1] = 5.0; // beyond J2's 85°
        h.set_targets(&JointTargets::new(t, 1.0)).unwrap();
        assert!((h.position()[1] - hal_hand::limits(1).1).abs() < 1e-6);
        t[1] = f32::NAN;
        assert_eq!(
            h.set_targets(&JointTargets::new(t, 1.0)),
            Err(hal_hand::ErrorKind::InvalidTarget)
        );
        h.inject_fault(hal_hand::ErrorKind::Watchdog);
        assert_eq!(h.feedback().unwrap_err(), hal_hand::ErrorKind::Watchdog);
        assert!(h.set_targets(&JointTargets::new([0.0; 15], 1.0)).is_err());
        h.reset().unwrap();
        assert!(h.set_targets(&JointTargets::new([0.0; 15], 1.0)).is_ok());
        assert_eq!(h.commands(), 2);
    }
}
