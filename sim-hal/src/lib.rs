//! # osif-sim: the simulated Franka Panda
//!
//! [`SimHal`] implements [`osif_hal::Hal`] the way a real Panda behaves behind the FCI:
//!
//! * **Torque convention** (spec §1): the command excludes gravity and friction. Once per 1 kHz
//!   cycle the simulated firmware adds its *nominal* gravity `g_nom(q)` (the URDF with the
//!   declared hand) and its nominal Gaz friction `tau_f,nom(dq)`, evaluated at the true state at
//!   the start of the cycle and held with the command for the cycle (zero-order hold, as a
//!   1 kHz torque interface does). The plant ([`plant::Plant`]) integrates the *true* model:
//!   link mass and COM errors, the undeclared payload, friction scaled by `sim.friction`.
//! * **Limits as the robot applies them**: the command's rate is limited to 1000 N m/s (the
//!   applied command moves at most 1 N m per cycle towards the requested one); the total motor
//!   torque (command + compensation) saturates at the effort limits, 87/12 N m.
//! * **Refusals**: [`Hal::write`] refuses a non-finite command, and one whose magnitude exceeds
//!   the joint's effort limit (87/12 N m: such a command can never be applied and means the
//!   controller has lost its limits; libfranka aborts on it too), with a typed [`HalError`];
//!   nothing changes then, not even the simulated time.
//! * **Faults**: a joint past its position or velocity limit stops the robot (brakes: the arm
//!   holds where it is, velocities zero) and latches a [`RobotFault`]; the write whose cycle
//!   faulted returns [`HalError::Fault`], and until [`SimHal::recover`] every later write is
//!   dropped (`Ok`, nothing applied: the fault is reported by [`Hal::robot_fault`], as the
//!   `Hal` contract has it). [`Hal::read`] keeps returning the (finite) state.
//! * **Time**: each [`Hal::write`] advances one cycle (`1 ms / physics_dt` physics steps). A
//!   [`Hal::read`] not preceded by a write since the last read is a missed cycle: the robot
//!   advances one cycle holding the last applied command (counted in
//!   [`SimHal::missed_cycles`]).
//! * **Pacing** ([`SimPacing`]): lockstep (nobody sleeps: tests, sweeps), caller (the daemon
//!   paces with its own absolute-deadline sleep), real time (`read` sleeps until the next
//!   absolute 1 kHz deadline: the simulated robot's clock paces the loop like a real robot's).
//! * **Sensors** ([`sensors`]): encoder noise and quantisation, velocity noise (optional
//!   low-pass), `tau_J` and the torque-sensor external torque (`tau_ext_sensor`, ground truth +
//!   noise). Seeded: same scenario, seed and commands give bit-identical streams.
//! * **Ground truth** for evaluation: [`SimHal::ground_truth`].
//! * **Fault injection** for tests: [`faults::FaultyHal`] wraps any HAL (NaN, stale, dropped,
//!   noisy or jumping state; every write recorded); [`SimHal::set_environment`] changes the world
//!   mid-run.

// The RT path and every library never panic: errors are typed values (architecture rule 4).
// Tests, benches and tool binaries may unwrap (clippy.toml allows it in unit tests).
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

pub mod builtin;
pub mod contact;
pub mod faults;
pub mod friction;
pub mod plant;
pub mod push;
pub mod scenario;
pub mod sensors;

pub use contact::{ContactMaterial, Environment, EnvironmentKind, Shaft, Surface};
pub use friction::GazFriction;
pub use plant::{Integrator, Plant};
pub use scenario::{Scenario, ScenarioError};
pub use sensors::{SensorChain, SensorConfig};

use nalgebra::{Vector3, Vector6};
use osif_hal::model::{InertiaProblem, PandaModel, RigidInertia};
use osif_hal::{
    Capabilities, DOF, Hal, HalError, JointState, JointVector, Pacing, RobotFault, TorqueCommand,
    TorqueConvention,
};
use std::path::Path;

use crate::push::PushSchedule;
use std::time::{Duration, Instant};

/// Control period, s.
pub const CYCLE_S: f64 = 1e-3;
/// Torque rate limit of the Panda, N m/s (spec §8).
pub const DTAU_MAX: f64 = 1000.0;

/// How the simulator is paced (see the crate docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SimPacing {
    /// Simulated time only; reports [`Pacing::Lockstep`].
    Lockstep,
    /// Simulated time; the caller sleeps between cycles; reports [`Pacing::Caller`].
    Caller,
    /// `read` blocks until the next absolute 1 kHz deadline; reports [`Pacing::External`].
    RealTime,
}

/// Absolute-deadline pacing: deadline n is `start + n · period`, so sleeping never
/// accumulates drift. A cycle later than one whole period is an overrun: counted, and the
/// schedule skips to the next future deadline (never "caught up" with a burst of short cycles).
#[derive(Debug, Clone)]
pub struct DeadlineClock {
    start: Option<Instant>,
    period_ns: u64,
    n: u64,
    overruns: u64,
}

impl DeadlineClock {
    /// A clock with the given period; it starts at the first [`DeadlineClock::wait`].
    pub fn new(period: Duration) -> Self {
        Self {
            start: None,
            period_ns: u64::try_from(period.as_nanos()).unwrap_or(u64::MAX).max(1),
            n: 0,
            overruns: 0,
        }
    }

    /// Sleeps until the next deadline (the first call returns at once and starts the clock).
    /// Uses `std::thread::sleep` on the remaining time to an absolute deadline: no allocation,
    /// one syscall.
    pub fn wait(&mut self) {
        let now = Instant::now();
        let Some(start) = self.start else {
            self.start = Some(now);
            return;
        };
        self.n += 1;
        let deadline = start + Duration::from_nanos(self.period_ns.saturating_mul(self.n));
        if now < deadline {
            std::thread::sleep(deadline - now);
        } else {
            let late = u64::try_from((now - deadline).as_nanos()).unwrap_or(u64::MAX);
            if late > self.period_ns {
                self.overruns += 1;
                self.n += late / self.period_ns;
            }
        }
    }

    /// Cycles that started more than a period late.
    pub fn overruns(&self) -> u64 {
        self.overruns
    }
}

/// The simulator's ground truth at the end of the last cycle (for evaluation, never for the
/// controller). Positions, velocities and the TCP are those at the end of the cycle; the
/// forces (`ddq`, friction, external torque, contact) are those the last physics step was
/// computed with, i.e. at its start (0.1 ms before the end in contact; the cycle start for a
/// free-space cycle integrated in one step, which has no contact).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroundTruth {
    /// Simulated time, s.
    pub time_s: f64,
    /// True joint positions, rad.
    pub q: JointVector,
    /// True joint velocities, rad/s.
    pub dq: JointVector,
    /// True joint accelerations (last physics step), rad/s².
    pub ddq: JointVector,
    /// Command after the rate limit (what the firmware used), N m.
    pub tau_command_applied: JointVector,
    /// Total motor torque (command + nominal compensation, saturated), N m.
    pub tau_motor: JointVector,
    /// True friction torque, N m.
    pub tau_friction: JointVector,
    /// True external joint torque `J_vᵀ f`, acting on the robot, N m.
    pub tau_ext: JointVector,
    /// Contact wrench on the robot at the TCP, base frame: force (N) then moment (N m; zero:
    /// the contact acts at the TCP).
    pub contact_wrench: Vector6<f64>,
    /// The scheduled push on the robot at the TCP, base frame, N (`crate::push`; zero
    /// without pushes).
    pub push_force: Vector3<f64>,
    /// Any contact active.
    pub in_contact: bool,
    /// Largest penetration, m.
    pub penetration: f64,
    /// TCP position, base frame, m.
    pub tcp_position: Vector3<f64>,
    /// TCP linear velocity, base frame, m/s.
    pub tcp_velocity: Vector3<f64>,
    /// The latched robot fault.
    pub fault: Option<RobotFault>,
}

impl GroundTruth {
    /// Everything external that acts on the robot at the TCP: the contact plus the scheduled
    /// push, base frame (what a wrench estimator estimates).
    pub fn external_wrench(&self) -> Vector6<f64> {
        let mut w = self.contact_wrench;
        for i in 0..3 {
            w[i] += self.push_force[i];
        }
        w
    }
}

/// The simulated Panda. Build it with [`SimHal::from_scenario`]; see the crate docs.
#[derive(Debug, Clone)]
pub struct SimHal {
    plant: Plant,
    nominal: PandaModel,
    nominal_friction: GazFriction,
    sensors: SensorChain,
    pacing: SimPacing,
    clock: DeadlineClock,
    substeps: usize,
    seq: u64,
    tau_max: JointVector,
    cmd_applied: JointVector,
    tau_motor: JointVector,
    read_pending: bool,
    missed: u64,
    pushes: PushSchedule,
    /// The scenario's hand (flange frame), what the true arm carries beside a part.
    hand: RigidInertia,
}

impl SimHal {
    /// Builds the simulator from a validated scenario (setup: allocates).
    pub fn from_scenario(scenario: &Scenario, pacing: SimPacing) -> Result<Self, ScenarioError> {
        let nominal = scenario.nominal_model()?;
        let truth = scenario.true_model()?;
        let kin = truth.forward_kinematics(&scenario.q0);
        let env = scenario::build_environment(&scenario.environment, &kin.tcp.translation.vector);
        // Validated by the scenario: 1 ms / physics_dt is an integer.
        let substeps = (CYCLE_S / scenario.physics_dt).round().max(1.0) as usize;
        let tau_max = nominal.limits().effort;
        let plant = Plant::new(
            truth,
            GazFriction::panda(scenario.friction),
            Environment::new(env),
            Integrator::Rk4,
            CYCLE_S / substeps as f64,
            scenario.q0,
        );
        Ok(Self {
            plant,
            nominal,
            nominal_friction: GazFriction::panda(1.0),
            sensors: SensorChain::new(scenario.sensors, scenario.seed, CYCLE_S),
            pacing,
            clock: DeadlineClock::new(Duration::from_millis(1)),
            substeps,
            seq: 0,
            tau_max,
            cmd_applied: JointVector::zeros(),
            tau_motor: JointVector::zeros(),
            read_pending: false,
            missed: 0,
            pushes: PushSchedule::new(scenario.pushes.clone()),
            hand: scenario.hand_inertia(),
        })
    }

    /// Loads a scenario (a file, else a built-in name: [`Scenario::load`]) and builds the
    /// simulator.
    pub fn from_scenario_file(
        path: impl AsRef<Path>,
        pacing: SimPacing,
    ) -> Result<Self, ScenarioError> {
        Self::from_scenario(&Scenario::load(path)?, pacing)
    }

    /// The firmware's nominal model (what it compensates gravity with).
    pub fn nominal_model(&self) -> &PandaModel {
        &self.nominal
    }

    /// The true plant (model, environment, state).
    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// Whether a cycle that cannot start a contact runs as one RK4 step of 1 ms instead of the
    /// physics steps (see [`Plant::set_free_space_macro_step`]; on by default). Setup.
    pub fn set_free_space_macro_step(&mut self, on: bool) {
        self.plant.set_free_space_macro_step(on);
    }

    /// Replaces the simulated world mid-run (fault-injection tests: remove the surface with
    /// [`EnvironmentKind::None`], or give it another stiffness). The contact latches start
    /// afresh; the arm and the command are untouched. RT-safe.
    pub fn set_environment(&mut self, kind: EnvironmentKind) {
        self.plant.set_environment(kind);
    }

    /// The true arm picks up (or drops) an undeclared part: `part` (flange frame) is what it
    /// carries beside the hand from now on (replacing the scenario's `payload_mass`). The
    /// firmware's nominal model is unchanged. A non-physical part is refused and nothing
    /// changes. RT-safe.
    pub fn set_true_part(&mut self, part: RigidInertia) -> Result<(), InertiaProblem> {
        self.plant.set_payload(self.hand.combined(&part))
    }

    /// Physics steps per control cycle.
    pub fn substeps(&self) -> usize {
        self.substeps
    }

    /// Puts the arm at `q`, `dq` (setup and tests; the command history is kept).
    pub fn set_state(&mut self, q: JointVector, dq: JointVector) -> Result<(), HalError> {
        self.plant
            .set_state(q, dq)
            .map_err(HalError::Fault)
            .map(|_| ())
    }

    /// The latched robot fault.
    pub fn fault(&self) -> Option<RobotFault> {
        self.plant.fault()
    }

    /// Clears a latched fault (the robot's automatic error recovery); the applied command is
    /// reset to zero, as after a restart of the control loop.
    pub fn recover(&mut self) {
        self.plant.clear_fault();
        self.cmd_applied = JointVector::zeros();
    }

    /// Cycles the robot ran without a command (a read without a write since the last read).
    pub fn missed_cycles(&self) -> u64 {
        self.missed
    }

    /// Real-time overruns (only with [`SimPacing::RealTime`]).
    pub fn overruns(&self) -> u64 {
        self.clock.overruns()
    }

    /// Simulated time, s.
    pub fn time_s(&self) -> f64 {
        self.seq as f64 * CYCLE_S
    }

    /// The ground truth at the end of the last cycle. RT-safe.
    pub fn ground_truth(&self) -> GroundTruth {
        let o = self.plant.output();
        let f = o.contact.force;
        GroundTruth {
            time_s: self.time_s(),
            q: *self.plant.q(),
            dq: *self.plant.dq(),
            ddq: o.ddq,
            tau_command_applied: self.cmd_applied,
            tau_motor: self.tau_motor,
            tau_friction: o.tau_friction,
            tau_ext: o.tau_ext,
            contact_wrench: Vector6::new(f.x, f.y, f.z, 0.0, 0.0, 0.0),
            push_force: o.push_force,
            in_contact: o.contact.in_contact,
            penetration: o.contact.penetration,
            tcp_position: o.tcp_position,
            tcp_velocity: o.tcp_velocity,
            fault: self.plant.fault(),
        }
    }

    /// One control cycle with the applied command held. RT-safe.
    fn advance_cycle(&mut self) -> Result<(), RobotFault> {
        self.seq += 1;
        if self.plant.fault().is_some() {
            self.tau_motor = JointVector::zeros();
            return self.plant.fault().map_or(Ok(()), Err);
        }
        let (q, dq) = (*self.plant.q(), *self.plant.dq());
        let comp = self.nominal.gravity_torque(&q) + self.nominal_friction.torque(&dq);
        let tau = self.cmd_applied + comp;
        self.tau_motor =
            JointVector::from_fn(|i, _| tau[i].clamp(-self.tau_max[i], self.tau_max[i]));
        let tau_motor = self.tau_motor;
        // The push over this cycle, at its midpoint (pushes are smooth on a 1 ms scale).
        let t_mid = self.time_s() - 0.5 * CYCLE_S;
        self.plant.set_push(self.pushes.force_at(t_mid));
        self.plant.advance(&tau_motor, self.substeps)
    }

    fn check(&self, command: &TorqueCommand) -> Result<(), HalError> {
        for i in 0..DOF {
            // u8 joint index: DOF is 7.
            let joint = i as u8;
            let value = command.tau[i];
            if !value.is_finite() {
                return Err(HalError::NonFiniteCommand { joint });
            }
            if value.abs() > self.tau_max[i] {
                return Err(HalError::CommandOverLimit {
                    joint,
                    value,
                    limit: self.tau_max[i],
                });
            }
        }
        Ok(())
    }
}

impl Hal for SimHal {
    fn ground_truth_wrench(&self) -> Option<[f64; 6]> {
        Some(self.ground_truth().external_wrench().into())
    }

    fn robot_fault(&self) -> Option<RobotFault> {
        self.fault()
    }

    fn recover(&mut self) -> Result<(), HalError> {
        SimHal::recover(self);
        Ok(())
    }

    /// The next cycle's model evaluation, discarded: the robot's own compensation (nominal
    /// gravity and friction) and the plant's first RK4 stage (contact, friction, forward
    /// dynamics) at the current state and motor torque. Changes nothing. RT-safe.
    fn warm(&self) {
        let (q, dq) = (self.plant.q(), self.plant.dq());
        let comp = self.nominal.gravity_torque(q) + self.nominal_friction.torque(dq);
        std::hint::black_box(&comp);
        self.plant.warm(&self.tau_motor);
    }

    fn capabilities(&self) -> Capabilities {
        Capabilities {
            dof: DOF,
            has_torque_sensors: true,
            pacing: match self.pacing {
                SimPacing::Lockstep => Pacing::Lockstep,
                SimPacing::Caller => Pacing::Caller,
                SimPacing::RealTime => Pacing::External,
            },
            torque_convention: TorqueConvention::ExcludesGravityAndFriction,
            cycle_s: CYCLE_S,
        }
    }

    /// The sensor readings for this cycle. With [`SimPacing::RealTime`] it first sleeps until
    /// the next 1 kHz deadline. Never fails (a faulted robot still reports its state). RT-safe.
    fn read(&mut self) -> Result<JointState, HalError> {
        if self.pacing == SimPacing::RealTime {
            self.clock.wait();
        }
        if self.read_pending {
            // No command since the last read: the robot ran a cycle on the held command.
            self.missed += 1;
            let _ = self.advance_cycle();
        }
        self.read_pending = true;
        let o = *self.plant.output();
        let (q, dq) = (*self.plant.q(), *self.plant.dq());
        let tau_j = if self.plant.fault().is_some() {
            // Brakes hold the arm: the link-side sensors carry its weight.
            self.plant.model().gravity_torque(&q)
        } else {
            // Link side of the gearbox: motor torque minus friction minus rotor inertia.
            self.tau_motor - o.tau_friction - self.plant.model().armature().component_mul(&o.ddq)
        };
        let r = self.sensors.sample(&q, &dq, &tau_j, &o.tau_ext);
        Ok(JointState {
            seq: self.seq,
            time_s: self.time_s(),
            q: r.q,
            dq: r.dq,
            tau_j: r.tau_j,
            tau_ext_sensor: r.tau_ext,
        })
    }

    /// Applies this cycle's command and advances the simulation by one cycle. A non-finite
    /// or over-limit command is refused and changes nothing; a fault in this cycle is
    /// [`HalError::Fault`]; while a fault is latched the command is dropped (`Ok`: the brakes
    /// hold the arm, the robot's clock runs on). RT-safe.
    fn write(&mut self, command: &TorqueCommand) -> Result<(), HalError> {
        self.check(command)?;
        if self.plant.fault().is_some() {
            self.read_pending = false;
            // A faulted cycle only runs the clock; its error is the latched fault, not news.
            let _ = self.advance_cycle();
            return Ok(());
        }
        let step = DTAU_MAX * CYCLE_S;
        self.cmd_applied += (command.tau - self.cmd_applied).map(|d| d.clamp(-step, step));
        self.read_pending = false;
        self.advance_cycle().map_err(HalError::Fault)
    }
}
