//! The safety guard (osif-spec §6): the single choke point between the controller and the HAL.
//!
//! Every cycle the daemon passes the controller's torque command and the cycle's facts through
//! [`Guard::step`], and writes only what comes out. The guard
//! * replaces a non-finite command by the last good one and trips;
//! * saturates every joint torque at its limit (87/12 N m on the Panda);
//! * limits the rate of change to `dtau_max` (1000 N m/s: 1 N m per 1 ms cycle), so no fault,
//!   mode change or bad command turns into a torque step;
//! * trips on joint position (with a margin) and velocity limits, the Cartesian TCP speed, the
//!   contact-force abort limit, an unhealthy estimator, a non-finite state, and a run of
//!   consecutive lost cycles (20, as libfranka: late cycles and samples without a new
//!   measurement; a run of the latter alone is reported as a stale state);
//! * latches the first fault until [`Guard::recover`].
//!
//! Decision (the spec is silent on what a tripped guard commands): a joint-space damping torque
//! `-D dq`, rate-limited from the last command like everything else. With the FCI convention the
//! robot keeps compensating gravity, so the arm comes to rest where it is without a torque
//! step — as far as the robot's gravity model matches the load: a load it does not know sinks
//! slowly against the damping (the simulator's 2 % mass error: ~12 mm/s 1 s after a trip,
//! bounded at 20 mm/s by `daemon/tests/hal_faults.rs`). A HAL with brakes (a real Panda)
//! stops on its own fault as well; `osif recover` re-initialises the controller at the
//! measured pose.

// Runs on the RT thread: no heap types, allocating conversions or formatting (clippy.toml).
#![deny(
    clippy::disallowed_types,
    clippy::disallowed_methods,
    clippy::disallowed_macros
)]

use crate::param::{Field, ParamError, each_positive, joint_vector, non_negative, positive};
use osif_hal::{DOF, JointVector};
use serde::Deserialize;
use std::time::Duration;

/// Why the guard tripped. The first one is latched until [`Guard::recover`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FaultCode {
    /// The controller produced a NaN or infinite torque on this joint (0-based).
    NonFiniteCommand { joint: u8 },
    /// The measured state (q or dq) was not finite.
    NonFiniteState,
    /// A joint came within the margin of its position limit.
    JointPositionLimit { joint: u8 },
    /// A joint exceeded its velocity limit.
    JointVelocityLimit { joint: u8 },
    /// The TCP moved faster than the Cartesian speed limit.
    TcpSpeedLimit,
    /// The (estimated) contact force exceeded the abort limit.
    ContactForceLimit,
    /// The external-torque estimator reported itself unhealthy (innovation bound).
    EstimatorUnhealthy,
    /// This many consecutive cycles missed their deadline (late cycles and samples without a
    /// new measurement together).
    DeadlineMissed { run: u32 },
    /// The robot's state did not update: this many samples in a row without a new measurement
    /// (a frozen state packet; the HAL or the robot's link is at fault, not the RT loop).
    StaleState { run: u32 },
}

impl std::fmt::Display for FaultCode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::NonFiniteCommand { joint } => {
                write!(f, "NonFiniteCommand: joint {} torque not finite", joint + 1)
            }
            Self::NonFiniteState => write!(f, "NonFiniteState: q or dq not finite"),
            Self::JointPositionLimit { joint } => {
                write!(
                    f,
                    "JointPositionLimit: joint {} at its limit margin",
                    joint + 1
                )
            }
            Self::JointVelocityLimit { joint } => {
                write!(f, "JointVelocityLimit: joint {} too fast", joint + 1)
            }
            Self::TcpSpeedLimit => write!(f, "TcpSpeedLimit: TCP faster than the limit"),
            Self::ContactForceLimit => write!(f, "ContactForceLimit: contact force above abort"),
            Self::EstimatorUnhealthy => write!(f, "EstimatorUnhealthy: innovation out of bounds"),
            Self::DeadlineMissed { run } => {
                write!(f, "DeadlineMissed: {run} consecutive cycles late")
            }
            Self::StaleState { run } => {
                write!(
                    f,
                    "StaleState: {run} samples in a row without a new measurement"
                )
            }
        }
    }
}

/// The guard's limits, the config's `[safety]`. `Default` is the Panda's (spec §6, §8).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct SafetyLimits {
    /// Torque limit per joint, N m (also the PID's saturation).
    #[serde(deserialize_with = "joint_vector")]
    pub tau_max: JointVector,
    /// Torque rate limit, N m/s.
    pub dtau_max: f64,
    /// Joint position limits, rad (not keys: the Panda's).
    #[serde(skip)]
    pub q_min: JointVector,
    #[serde(skip)]
    pub q_max: JointVector,
    /// Distance from a position limit at which the guard trips, rad.
    pub q_margin: f64,
    /// Joint velocity limits, rad/s.
    #[serde(deserialize_with = "joint_vector")]
    pub dq_max: JointVector,
    /// Cartesian TCP speed limit, m/s.
    pub tcp_speed_max: f64,
    /// Contact-force abort limit, N.
    pub force_abort_n: f64,
    /// Consecutive lost cycles (missed deadlines plus stale samples) that stop the robot (not
    /// a key here: the RT loop's `max-missed-run`, see [`SafetyLimits::resolved`]).
    #[serde(skip)]
    pub max_missed_run: u32,
    /// Damping of the tripped guard's hold torque `-D dq`, N m s/rad.
    #[serde(deserialize_with = "joint_vector")]
    pub hold_damping: JointVector,
    /// Control period, s (not a key: see [`SafetyLimits::resolved`]).
    #[serde(skip)]
    pub dt: f64,
}

impl SafetyLimits {
    /// These limits with the values that come from the RT loop's settings: the control
    /// `period` and the run of lost cycles that stops the robot. The one place they are set.
    pub fn resolved(self, period: Duration, max_missed_run: u32) -> Self {
        Self {
            dt: period.as_secs_f64(),
            max_missed_run,
            ..self
        }
    }

    /// Every limit finite and > 0, the margin >= 0 (setup; the keys only: [`Guard::new`] also
    /// checks the margin against the joint ranges, the period and the lost-cycle run).
    pub fn validate(&self) -> Result<(), ParamError> {
        let f = Field::new;
        each_positive(f("tau_max"), &self.tau_max)?;
        positive(f("dtau_max"), self.dtau_max)?;
        non_negative(f("q_margin"), self.q_margin)?;
        each_positive(f("dq_max"), &self.dq_max)?;
        positive(f("tcp_speed_max"), self.tcp_speed_max)?;
        positive(f("force_abort_n"), self.force_abort_n)?;
        each_positive(f("hold_damping"), &self.hold_damping)
    }
}

impl Default for SafetyLimits {
    fn default() -> Self {
        Self {
            tau_max: JointVector::from_column_slice(&[87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]),
            dtau_max: 1000.0,
            q_min: JointVector::from_column_slice(&[
                -2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973,
            ]),
            q_max: JointVector::from_column_slice(&[
                2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973,
            ]),
            q_margin: 0.02,
            dq_max: JointVector::from_column_slice(&[2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61]),
            // Far above any probe or assembly speed (v_ref is 4-8 mm/s), below a fling.
            tcp_speed_max: 0.5,
            force_abort_n: 60.0,
            max_missed_run: 20,
            hold_damping: JointVector::from_column_slice(&[20.0, 20.0, 20.0, 20.0, 5.0, 5.0, 2.0]),
            dt: 1e-3,
        }
    }
}

/// A limit that cannot be used.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum SafetyConfigError {
    #[error("safety: {0}")]
    Param(#[from] ParamError),
    #[error("safety limit `{0}` must be finite and > 0")]
    NotPositive(&'static str),
    #[error("joint {} position limits are empty once the margin is applied", .0 + 1)]
    EmptyRange(usize),
}

/// What the guard sees each cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GuardInput {
    /// Measured joint positions and velocities.
    pub q: JointVector,
    pub dq: JointVector,
    /// The controller's torque command (HAL convention).
    pub tau: JointVector,
    /// TCP linear speed, m/s.
    pub tcp_speed: f64,
    /// Contact force magnitude the controller acts on, N.
    pub contact_force: f64,
    /// The estimator's health flag.
    pub estimator_healthy: bool,
    /// Consecutive missed deadlines up to this cycle (0 when this one was on time).
    pub missed_run: u32,
    /// Consecutive samples without a new measurement up to this one (0 when this one is
    /// new). Each is a lost cycle too: `missed_run + stale_run` is the deadline policy's run.
    pub stale_run: u32,
}

/// What the guard lets through.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GuardOutput {
    /// The torque to write: finite, within limits, rate-limited.
    pub tau: JointVector,
    /// The latched fault, if any.
    pub fault: Option<FaultCode>,
    /// Whether saturation or the rate limit changed the command this cycle.
    pub limited: bool,
}

/// The guard. Setup: [`Guard::new`]; per cycle: [`Guard::step`].
#[derive(Debug, Clone)]
pub struct Guard {
    limits: SafetyLimits,
    last_tau: JointVector,
    fault: Option<FaultCode>,
}

impl Guard {
    /// A guard with validated limits, starting from a zero command.
    pub fn new(limits: SafetyLimits) -> Result<Self, SafetyConfigError> {
        limits.validate()?;
        for i in 0..DOF {
            let lo = limits.q_min[i] + limits.q_margin;
            let hi = limits.q_max[i] - limits.q_margin;
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(SafetyConfigError::EmptyRange(i));
            }
        }
        if !(limits.dt.is_finite() && limits.dt > 0.0) {
            return Err(SafetyConfigError::NotPositive("dt"));
        }
        if limits.max_missed_run == 0 {
            return Err(SafetyConfigError::NotPositive("max_missed_run"));
        }
        Ok(Self {
            limits,
            last_tau: JointVector::zeros(),
            fault: None,
        })
    }

    /// The limits in force.
    pub fn limits(&self) -> &SafetyLimits {
        &self.limits
    }

    /// The latched fault.
    pub fn fault(&self) -> Option<FaultCode> {
        self.fault
    }

    /// The last torque the guard let through.
    pub fn last_tau(&self) -> &JointVector {
        &self.last_tau
    }

    /// Clears the latched fault (the operator's `recover`). The rate limit still starts from
    /// the last command, so recovery is bumpless. RT-safe.
    pub fn recover(&mut self) {
        self.fault = None;
    }

    /// The first limit this cycle's facts violate, if any.
    fn detect(&self, input: &GuardInput) -> Option<FaultCode> {
        let l = &self.limits;
        if !(input.q.iter().chain(input.dq.iter()).all(|v| v.is_finite())) {
            return Some(FaultCode::NonFiniteState);
        }
        for i in 0..DOF {
            let joint = i as u8; // DOF = 7
            if !input.tau[i].is_finite() {
                return Some(FaultCode::NonFiniteCommand { joint });
            }
            if input.q[i] < l.q_min[i] + l.q_margin || input.q[i] > l.q_max[i] - l.q_margin {
                return Some(FaultCode::JointPositionLimit { joint });
            }
            if input.dq[i].abs() > l.dq_max[i] {
                return Some(FaultCode::JointVelocityLimit { joint });
            }
        }
        // NaN speeds or forces count as violations.
        if input.tcp_speed.is_nan() || input.tcp_speed > l.tcp_speed_max {
            return Some(FaultCode::TcpSpeedLimit);
        }
        if input.contact_force.is_nan() || input.contact_force > l.force_abort_n {
            return Some(FaultCode::ContactForceLimit);
        }
        if !input.estimator_healthy {
            return Some(FaultCode::EstimatorUnhealthy);
        }
        // Both are lost cycles for libfranka's 20-in-a-row rule; a run made of stale samples
        // alone gets its own code, since its cause is the robot's link, not the scheduling.
        if input.stale_run >= l.max_missed_run {
            return Some(FaultCode::StaleState {
                run: input.stale_run,
            });
        }
        let lost = input.missed_run.saturating_add(input.stale_run);
        if lost >= l.max_missed_run {
            return Some(FaultCode::DeadlineMissed { run: lost });
        }
        None
    }

    /// One cycle: check, choose the command (the controller's, or the hold torque once
    /// tripped), saturate, rate-limit. The output is always finite, within `tau_max` and within
    /// `dtau_max · dt` of the previous output. RT-safe.
    pub fn step(&mut self, input: &GuardInput) -> GuardOutput {
        if self.fault.is_none() {
            self.fault = self.detect(input);
        }
        let l = &self.limits;
        let wanted = match self.fault {
            None => input.tau,
            Some(_) => {
                // Hold: damp the motion; a non-finite velocity contributes nothing.
                JointVector::from_fn(|i, _| {
                    let v = input.dq[i];
                    if v.is_finite() {
                        -l.hold_damping[i] * v
                    } else {
                        0.0
                    }
                })
            }
        };
        let step_max = l.dtau_max * l.dt;
        let mut limited = false;
        let tau = JointVector::from_fn(|i, _| {
            let w = if wanted[i].is_finite() {
                wanted[i]
            } else {
                self.last_tau[i]
            };
            let sat = w.clamp(-l.tau_max[i], l.tau_max[i]);
            let last = self.last_tau[i];
            let out = sat.clamp(last - step_max, last + step_max);
            if out != w {
                limited = true;
            }
            out
        });
        self.last_tau = tau;
        GuardOutput {
            tau,
            fault: self.fault,
            limited,
        }
    }
}
