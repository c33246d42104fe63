//! The true arm: rigid-body dynamics of the true model, joint friction, joint limits and the
//! environment, integrated with a fixed physics step.
//!
//! `B(q) ddq + C(q,dq) dq + g(q) + tau_f(dq) = tau_motor + J_v(q)ᵀ f_contact` (spec §1), B with
//! armature. The motor torque is held constant over a step (the firmware's zero-order hold).
//!
//! ## Integrator: RK4, chosen by measured energy drift
//! Measured on the released, frictionless Panda (Franka Hand, 0.1 kg m² armature) from the
//! ready pose, 5 s, energy `½ dqᵀ B dq + U` relative to the peak kinetic energy (88 J;
//! `cargo test --release -p osif-sim --test energy -- --ignored --nocapture energy_drift_figures`):
//!
//! | integrator | step | max \|E - E0\| | relative | FD calls per 1 ms |
//! |---|---|---|---|---|
//! | semi-implicit Euler | 0.1 ms | 0.46 J | 5.2e-3 | 10 |
//! | RK4 | 0.1 ms | 8.2e-11 J | 9.3e-13 | 40 |
//! | RK4, free-space cycle in one step | 1 ms | 7.7e-7 J | 8.7e-9 | 4 |
//!
//! Semi-implicit Euler in (q, dq) is not symplectic for a configuration-dependent mass matrix
//! and misses the 1e-4 requirement by 50x, so RK4 it is. Free-space cycles are integrated in one
//! RK4 step ([`Plant::set_free_space_macro_step`], on by default): four forward dynamics per
//! cycle instead of forty, still 1e4 below the requirement; the stiff contact always runs at
//! the physics step. Contact latches are frozen within an RK4 step and updated after it.
//!
//! ## Joint limits
//! When a joint passes its position limit the robot stops as the real one does: the fault is
//! latched ([`RobotFault::JointPositionLimit`]), the joint is put back on its limit and every
//! joint velocity is zeroed (brakes). The same for a velocity beyond the limit
//! ([`RobotFault::JointVelocityLimit`]). A non-finite result keeps the last good state
//! ([`RobotFault::NonFiniteState`]). The state is therefore always finite.

use crate::contact::{ContactSample, Environment, EnvironmentKind};
use crate::friction::GazFriction;
use nalgebra::{SMatrix, Vector3};
use osif_hal::model::PandaModel;
use osif_hal::{DOF, JointVector, RobotFault};

/// Physics integrator.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Integrator {
    /// Semi-implicit Euler: velocity first, then position (for comparison; drifts 5e-3).
    SemiImplicitEuler,
    /// Classical Runge–Kutta 4 (contact latches frozen over the step). The default.
    Rk4,
}

/// Everything that acted on the arm in the last physics step (ground truth).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepOutput {
    /// Joint accelerations, rad/s².
    pub ddq: JointVector,
    /// Friction torque (acting against the motor), N m.
    pub tau_friction: JointVector,
    /// External torque `J_vᵀ f` acting on the robot, N m.
    pub tau_ext: JointVector,
    /// Contact at the TCP.
    pub contact: ContactSample,
    /// TCP position, base frame, m.
    pub tcp_position: Vector3<f64>,
    /// TCP linear velocity, base frame, m/s.
    pub tcp_velocity: Vector3<f64>,
    /// The scheduled push acting on the robot at the TCP, base frame, N.
    pub push_force: Vector3<f64>,
}

impl StepOutput {
    fn zero() -> Self {
        Self {
            ddq: JointVector::zeros(),
            tau_friction: JointVector::zeros(),
            tau_ext: JointVector::zeros(),
            contact: ContactSample::FREE,
            tcp_position: Vector3::zeros(),
            tcp_velocity: Vector3::zeros(),
            push_force: Vector3::zeros(),
        }
    }
}

/// The true arm. RT-safe after construction ([`Plant::step`], [`Plant::advance`]).
#[derive(Debug, Clone)]
pub struct Plant {
    model: PandaModel,
    friction: GazFriction,
    env: Environment,
    integrator: Integrator,
    dt: f64,
    q: JointVector,
    dq: JointVector,
    lower: JointVector,
    upper: JointVector,
    dq_max: JointVector,
    enforce_limits: bool,
    fault: Option<RobotFault>,
    out: StepOutput,
    /// Skip contact evaluation for the current cycle (far from anything).
    contact_skip: bool,
    /// Integrate free-space cycles in one step (see [`Plant::set_free_space_macro_step`]).
    macro_step: bool,
    /// External push at the TCP, base frame, N, held over the cycle ([`Plant::set_push`]).
    push: Vector3<f64>,
}

/// Derivative of the state: (dq, ddq) and what produced it.
struct Deriv {
    ddq: JointVector,
    tau_friction: JointVector,
    tau_ext: JointVector,
    contact: ContactSample,
    p: Vector3<f64>,
    v: Vector3<f64>,
}

impl Plant {
    /// A plant at rest at `q0`. `dt` is the physics step, s.
    pub fn new(
        model: PandaModel,
        friction: GazFriction,
        env: Environment,
        integrator: Integrator,
        dt: f64,
        q0: JointVector,
    ) -> Self {
        let limits = *model.limits();
        let mut plant = Self {
            model,
            friction,
            env,
            integrator,
            dt,
            q: q0,
            dq: JointVector::zeros(),
            lower: limits.lower,
            upper: limits.upper,
            dq_max: limits.velocity,
            enforce_limits: true,
            fault: None,
            out: StepOutput::zero(),
            contact_skip: false,
            macro_step: integrator == Integrator::Rk4,
            push: Vector3::zeros(),
        };
        plant.refresh_output();
        plant
    }

    /// Turns the joint position and velocity limits off (for physics tests of a freely
    /// swinging arm) or on (the default).
    pub fn set_enforce_limits(&mut self, on: bool) {
        self.enforce_limits = on;
    }

    /// With RK4 (the default), [`Plant::advance`] integrates a control cycle in which no contact
    /// can start in a single RK4 step of the whole cycle instead of `n` physics steps. Why it is
    /// safe: the motor torque is constant over the cycle and, away from contact, every other
    /// force (rigid-body, friction) is smooth in the state with time constants far above 1 ms;
    /// the stiff contact is always integrated at the physics step. Measured: see
    /// [`Integrator`]. On by default with RK4, off with semi-implicit Euler (first order: it
    /// needs the small step).
    pub fn set_free_space_macro_step(&mut self, on: bool) {
        self.macro_step = on && self.integrator == Integrator::Rk4;
    }

    /// The true model.
    pub fn model(&self) -> &PandaModel {
        &self.model
    }

    /// The environment (with its latches).
    pub fn environment(&self) -> &Environment {
        &self.env
    }

    /// Replaces the environment mid-run (fault-injection tests: the surface vanishes, the
    /// material changes). Its contact latches start afresh. RT-safe.
    pub fn set_environment(&mut self, kind: EnvironmentKind) {
        self.env = Environment::new(kind);
    }

    /// Physics step, s.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// True joint positions, rad.
    pub fn q(&self) -> &JointVector {
        &self.q
    }

    /// True joint velocities, rad/s.
    pub fn dq(&self) -> &JointVector {
        &self.dq
    }

    /// What acted in the last step.
    pub fn output(&self) -> &StepOutput {
        &self.out
    }

    /// The latched fault, if any.
    pub fn fault(&self) -> Option<RobotFault> {
        self.fault
    }

    /// Clears the fault (the robot's error recovery). The arm stays where it stopped.
    pub fn clear_fault(&mut self) {
        self.fault = None;
    }

    /// Puts the arm at `q`, `dq` (setup and tests). Refuses non-finite values.
    pub fn set_state(&mut self, q: JointVector, dq: JointVector) -> Result<(), RobotFault> {
        if !(q.iter().all(|v| v.is_finite()) && dq.iter().all(|v| v.is_finite())) {
            return Err(RobotFault::NonFiniteState);
        }
        self.q = q;
        self.dq = dq;
        self.env = Environment::new(*self.env.kind());
        self.refresh_output();
        Ok(())
    }

    /// Mechanical energy `½ dqᵀ B dq + U(q)` of the true model, J.
    pub fn energy(&self) -> f64 {
        self.model.kinetic_energy(&self.q, &self.dq) + self.model.potential_energy(&self.q)
    }

    fn tcp_jv(&self, q: &JointVector) -> (Vector3<f64>, SMatrix<f64, 3, DOF>) {
        let kin = self.model.forward_kinematics(q);
        let j = self.model.tcp_jacobian(&kin);
        (
            kin.tcp.translation.vector,
            j.fixed_rows::<3>(0).into_owned(),
        )
    }

    fn refresh_output(&mut self) {
        let (p, jv) = self.tcp_jv(&self.q);
        let v = jv * self.dq;
        self.out.tcp_position = p;
        self.out.tcp_velocity = v;
    }

    fn derivative(
        &self,
        q: &JointVector,
        dq: &JointVector,
        tau: &JointVector,
    ) -> Result<Deriv, RobotFault> {
        let tau_friction = self.friction.torque(dq);
        let pushed = self.push != Vector3::zeros();
        let (contact, tau_ext, p, v) = if self.contact_skip && !pushed {
            (
                ContactSample::FREE,
                JointVector::zeros(),
                Vector3::zeros(),
                Vector3::zeros(),
            )
        } else if self.contact_skip {
            // Free space under a push: its torque only.
            let (p, jv) = self.tcp_jv(q);
            (ContactSample::FREE, jv.transpose() * self.push, p, jv * dq)
        } else {
            let (p, jv) = self.tcp_jv(q);
            let v = jv * dq;
            let c = self.env.evaluate(&p, &v);
            let tau_ext = if c.in_contact {
                jv.transpose() * (c.force + self.push)
            } else {
                jv.transpose() * self.push
            };
            (c, tau_ext, p, v)
        };
        let ddq = self
            .model
            .forward_dynamics(q, dq, &(tau + tau_ext - tau_friction))
            .map_err(|_| RobotFault::NonFiniteState)?;
        Ok(Deriv {
            ddq,
            tau_friction,
            tau_ext,
            contact,
            p,
            v,
        })
    }

    /// Decides once per control cycle whether contact can be skipped for the next `duration`
    /// seconds: the TCP is farther from every contact than it can travel (twice its current
    /// speed over the cycle plus 2 mm). Saves the Jacobian in free space. RT-safe.
    pub fn plan_cycle(&mut self, duration: f64) {
        // The TCP from the end of the last cycle (or at most one physics step old, well
        // inside the 2 mm margin): saves a kinematics pass per cycle.
        let (p, speed) = (self.out.tcp_position, self.out.tcp_velocity.norm());
        self.contact_skip =
            !self.env.latched() && self.env.distance_bound(&p) > 2.0 * speed * duration + 2e-3;
    }

    /// The first stage of the next physics step at the current state under `tau` (contact,
    /// friction, forward dynamics), its result discarded: a dry run that warms that code for
    /// the step ([`osif_hal::Hal::warm`]). Changes nothing. RT-safe.
    pub fn warm(&self, tau: &JointVector) {
        let _ = std::hint::black_box(self.derivative(&self.q, &self.dq, tau));
    }

    /// One physics step with the motor torque `tau` held. On a fault the state stays finite
    /// and the fault is latched (and returned). RT-safe.
    pub fn step(&mut self, tau: &JointVector) -> Result<(), RobotFault> {
        self.step_h(tau, self.dt)
    }

    fn step_h(&mut self, tau: &JointVector, h: f64) -> Result<(), RobotFault> {
        if let Some(f) = self.fault {
            return Err(f);
        }
        let (q0, dq0) = (self.q, self.dq);
        let result = match self.integrator {
            Integrator::SemiImplicitEuler => self.derivative(&q0, &dq0, tau).map(|d| {
                let dq = dq0 + d.ddq * h;
                (q0 + dq * h, dq, d)
            }),
            Integrator::Rk4 => (|| {
                let d1 = self.derivative(&q0, &dq0, tau)?;
                let (q2, dq2) = (q0 + dq0 * (0.5 * h), dq0 + d1.ddq * (0.5 * h));
                let d2 = self.derivative(&q2, &dq2, tau)?;
                let (q3, dq3) = (q0 + dq2 * (0.5 * h), dq0 + d2.ddq * (0.5 * h));
                let d3 = self.derivative(&q3, &dq3, tau)?;
                let (q4, dq4) = (q0 + dq3 * h, dq0 + d3.ddq * h);
                let d4 = self.derivative(&q4, &dq4, tau)?;
                let q = q0 + (dq0 + dq2 * 2.0 + dq3 * 2.0 + dq4) * (h / 6.0);
                let dq = dq0 + (d1.ddq + d2.ddq * 2.0 + d3.ddq * 2.0 + d4.ddq) * (h / 6.0);
                Ok((q, dq, d1))
            })(),
        };
        let (q, dq, d) = match result {
            Ok(r) if r.0.iter().chain(r.1.iter()).all(|v| v.is_finite()) => r,
            _ => return Err(self.stop(RobotFault::NonFiniteState)),
        };
        self.q = q;
        self.dq = dq;
        self.out = StepOutput {
            ddq: d.ddq,
            tau_friction: d.tau_friction,
            tau_ext: d.tau_ext,
            contact: d.contact,
            tcp_position: d.p,
            tcp_velocity: d.v,
            push_force: self.push,
        };
        if !self.contact_skip {
            // Latch onsets at the end of the step (the contact force used the start state).
            let (p, jv) = self.tcp_jv(&self.q);
            let v = jv * self.dq;
            self.env.commit(&p, &v);
        }
        if self.enforce_limits {
            for i in 0..DOF {
                // u8 joint index: DOF is 7.
                let joint = i as u8;
                if self.q[i] < self.lower[i] || self.q[i] > self.upper[i] {
                    self.q[i] = self.q[i].clamp(self.lower[i], self.upper[i]);
                    return Err(self.stop(RobotFault::JointPositionLimit { joint }));
                }
                if self.dq[i].abs() > self.dq_max[i] {
                    return Err(self.stop(RobotFault::JointVelocityLimit { joint }));
                }
            }
        }
        Ok(())
    }

    /// Latches `fault` and stops the arm: velocities zero, the position kept (it is finite:
    /// a non-finite step never reaches `self.q`).
    fn stop(&mut self, fault: RobotFault) -> RobotFault {
        self.dq = JointVector::zeros();
        self.out.ddq = JointVector::zeros();
        self.out.tau_ext = JointVector::zeros();
        self.out.tau_friction = JointVector::zeros();
        self.out.contact = ContactSample::FREE;
        self.refresh_output();
        self.fault = Some(fault);
        fault
    }

    /// Changes what the true arm carries at the flange (flange frame, the hand included, as
    /// the true model's payload): the gripper picked up or dropped a part. A non-physical
    /// payload is refused and nothing changes. RT-safe.
    pub fn set_payload(
        &mut self,
        payload: osif_hal::model::RigidInertia,
    ) -> Result<(), osif_hal::model::InertiaProblem> {
        self.model.set_payload(payload)
    }

    /// The external push at the TCP (base frame, N) for the next steps (held until changed).
    /// RT-safe.
    pub fn set_push(&mut self, f: Vector3<f64>) {
        self.push = if f.iter().all(|x| x.is_finite()) {
            f
        } else {
            Vector3::zeros()
        };
    }

    /// `n` physics steps with `tau` held (a control cycle). RT-safe.
    pub fn advance(&mut self, tau: &JointVector, n: usize) -> Result<(), RobotFault> {
        self.plan_cycle(self.dt * n as f64);
        if self.contact_skip && self.macro_step {
            // Free space: nothing stiff acts within the cycle (the motor torque is held, the
            // remaining forces are smooth in the state), so one RK4 step spans the cycle.
            self.step_h(tau, self.dt * n as f64)?;
        } else {
            for _ in 0..n {
                self.step(tau)?;
            }
        }
        if self.contact_skip {
            // Keep the ground truth's TCP pose current even when contact was skipped.
            self.refresh_output();
        }
        Ok(())
    }

    /// The linear rows of the TCP Jacobian at the current state (tests push the arm with a
    /// known TCP force `f` as `tau = J_vᵀ f`).
    pub fn tcp_jacobian_linear(&self) -> TcpLinearJacobian {
        self.tcp_jv(&self.q).1
    }
}

/// The 3×7 linear part of the TCP Jacobian.
pub type TcpLinearJacobian = SMatrix<f64, 3, DOF>;
