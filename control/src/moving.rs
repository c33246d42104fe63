//! The move activity of [`Controller`](crate::controller::Controller): what a move asks for,
//! its phases and outcome, and the state machine the controller steps once per cycle
//! ([`Controller::start_move`](crate::controller::Controller::start_move)).
//!
//! ```text
//! start_move ─► Tare (the arm holds still, stiff, while the wrench is tared: 200 ms)
//!            ─► Moving (the trajectory of `motion`, tracked as below)
//!                 ├─ at the target ───────────────────────────────► Finished(Reached)
//!                 ├─ tared force norm > contact-force-n ─► Stopping ─► Finished(ContactStop)
//!                 └─ stop / hold command ────────────────► Stopping ─► Finished(Stopped)
//! ```
//! After a move the arm holds compliantly where the trajectory came to rest (after a contact
//! stop the compliant hold releases the contact force). A rejected tare (a contact force at the
//! start) ends the move at once with [`MoveOutcome::TareInContact`], before it moves.
//!
//! **Tracking** (a decision, measured in `control/tests/move_on_sim.rs` and
//! `control/README.md`): the trajectory is not fed to the impedance as its target (eq. 1 with
//! `x_d(t)`: the compliant reference then lags by `M ẍ_d / K` — 10 mm at 2 m/s² with M = 10 kg,
//! K = 2000 N/m — and its damping `D (ẋ_c − ẋ_d)` adds a velocity lag on top). Instead, during a
//! Cartesian move the compliant reference *is* the trajectory sample (pose and twist; the joint
//! reference, eq. 4, and the PID track it), and during a joint move the joint reference is the
//! sample (`q_d = q(t)`, `q̇_d = q̇(t)`: eq. 4's null-space pull towards the start posture would
//! fight a joint-space path) while the compliant reference follows `FK(q(t))`, so that the hold
//! afterwards starts from it without a jump. Contact is watched on the tared wrench; the stop
//! then brakes the trajectory as fast as the limits allow and the hold is compliant.
//! [`MoveTracking::ImpedanceTarget`] keeps the other option for the comparison.

#![deny(
    clippy::disallowed_types,
    clippy::disallowed_methods,
    clippy::disallowed_macros
)]

use crate::motion::{CartesianMotionLimits, JointMotionLimits};
use crate::reach::MovePlan;

/// How the controller tracks a move's trajectory (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum MoveTracking {
    /// The compliant reference (Cartesian moves) or the joint reference (joint moves) is the
    /// trajectory sample. The default.
    #[default]
    Direct,
    /// The trajectory is the impedance's target `x_d, ẋ_d` (at K_max, D_max).
    ImpedanceTarget,
}

/// A checked move ([`crate::reach::plan_move`]) with its limits (already scaled by the move's
/// velocity scale) and the unexpected-contact threshold.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MoveRequest {
    pub plan: MovePlan,
    pub joint_limits: JointMotionLimits,
    pub cartesian_limits: CartesianMotionLimits,
    /// Tared force norm above which the move stops, N (finite, > 0).
    pub contact_force_n: f64,
    pub tracking: MoveTracking,
}

/// Where a move is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MovePhase {
    Tare,
    Moving,
    Stopping,
    Finished,
}

/// How a move ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MoveOutcome {
    /// At the target.
    Reached,
    /// An unexpected contact stopped it (the tared force norm exceeded the threshold).
    ContactStop,
    /// A stop or hold command (or a lost lease) stopped it.
    Stopped,
    /// The tare measured a contact force: the move did not start.
    TareInContact,
}

/// A move's telemetry (in [`ControllerOutput`](crate::controller::ControllerOutput)).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MoveStatus {
    pub phase: MovePhase,
    pub outcome: Option<MoveOutcome>,
    /// Fraction of the trajectory's time elapsed, 0..1.
    pub progress: f64,
    /// The trajectory's duration to the target, s (0 before the tare is done).
    pub duration: f64,
    /// The largest tared force norm seen while moving, N.
    pub peak_force: f64,
    /// The tared force norm that stopped it (ContactStop), N.
    pub stop_force: f64,
}

/// The move state machine (module docs). RT-safe.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MoveRunner {
    pub request: MoveRequest,
    pub status: MoveStatus,
    /// A stop was asked for during the tare: finish as soon as it is done, without moving.
    stop_requested: bool,
}

impl MoveRunner {
    pub fn new(request: MoveRequest) -> Self {
        Self {
            request,
            status: MoveStatus {
                phase: MovePhase::Tare,
                outcome: None,
                progress: 0.0,
                duration: 0.0,
                peak_force: 0.0,
                stop_force: 0.0,
            },
            stop_requested: false,
        }
    }

    /// Still moving (or about to): not finished.
    pub fn active(&self) -> bool {
        self.status.phase != MovePhase::Finished
    }

    /// The tare was accepted and the trajectory started (duration, s).
    pub fn started(&mut self, duration: f64) {
        self.status.phase = MovePhase::Moving;
        self.status.duration = duration;
    }

    pub fn finish(&mut self, outcome: MoveOutcome) {
        self.status.phase = MovePhase::Finished;
        self.status.outcome.get_or_insert(outcome);
    }

    /// A stop or hold command: during the tare the move ends at once; while moving the
    /// caller brakes the trajectory (returns true then).
    pub fn request_stop(&mut self) -> bool {
        match self.status.phase {
            MovePhase::Tare => {
                self.stop_requested = true;
                self.finish(MoveOutcome::Stopped);
                false
            }
            MovePhase::Moving => {
                self.status.phase = MovePhase::Stopping;
                self.status.outcome = Some(MoveOutcome::Stopped);
                true
            }
            MovePhase::Stopping | MovePhase::Finished => false,
        }
    }

    /// This cycle's tared force norm while moving: true when it is an unexpected contact
    /// (the caller brakes).
    pub fn watch_force(&mut self, force: f64) -> bool {
        if self.status.phase != MovePhase::Moving {
            return false;
        }
        let f = if force.is_finite() {
            force
        } else {
            f64::INFINITY
        };
        self.status.peak_force = self.status.peak_force.max(f);
        if f > self.request.contact_force_n {
            self.status.phase = MovePhase::Stopping;
            self.status.outcome = Some(MoveOutcome::ContactStop);
            self.status.stop_force = f;
            return true;
        }
        false
    }
}
