//! What crosses the RT boundary, named by the side that calls it (architecture.md).
//!
//! * non-RT → RT: [`RtCommand`]s in a bounded wait-free SPSC queue (`rtrb`: a well-kept
//!   real-time ring buffer; `push` and `pop` never block, lock or allocate). The RT thread
//!   drains it once per cycle ([`CommandRx::read_from_rt`]).
//! * RT → non-RT: one [`RtAck`] per command (the verdict the service thread replies with), and
//!   [`RtEvent`]s for logging, in two more SPSC queues; the non-RT side drains them and logs with
//!   `tracing` (the RT thread never logs).
//! * RT → publisher thread: every cycle's [`StateV3`] in an SPSC ring ([`StateTx`] /
//!   [`StateRx`]). The RT thread does not call iceoryx2 itself: iceoryx2 0.10 allocates a
//!   reference-counted cell per loaned sample (measured: one allocation per publish), and a
//!   subscriber joining makes `send` update connections; both stay off the RT thread. A full
//!   ring drops the sample and counts it.
//! * RT → non-RT: [`RtShared`], a few atomics (robot state, cycle counter, …) that the service
//!   thread reads to pre-check commands and to feed the systemd watchdog.

use osif_control::task::TaskParams;
use osif_msgs::{RefusalReason, StateV3};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};

/// Queue capacities: commands arrive at human rates (plus 20 Hz lease renewals that never
/// reach the RT thread); events are a few per task. A full event queue drops the event and
/// counts it, it never blocks the RT thread.
pub const COMMAND_QUEUE: usize = 64;
pub const EVENT_QUEUE: usize = 1024;
/// State samples buffered for the publisher thread (64 ms at 1 kHz).
pub const STATE_QUEUE: usize = 64;

/// A command for the RT thread (validated on the non-RT side first).
#[derive(Debug, Clone, Copy, PartialEq)]
#[allow(
    clippy::large_enum_variant,
    reason = "the queue's slots are preallocated; boxing a move would make the RT thread free it"
)]
pub enum RtCommandKind {
    StartTask(TaskParams),
    /// Stop the task (in contact it retracts first).
    Stop,
    /// Hold the current pose (compliant: a pressed force is released).
    Hold,
    /// Clear a latched fault and re-initialise the controller at the measured state.
    Recover,
    /// Live references for the running task (the `SetSetpoint` command: both fields).
    SetReferences {
        f_imp_max: f64,
        f_ref: f64,
    },
    /// A setpoint sample from the setpoint service, validated by the service thread: `None`
    /// keeps the running task's current value. Not acknowledged: its verdict goes into
    /// [`RtShared::setpoints`] (the service thread never waits for it). At most one is in the
    /// queue at a time ([`SetpointStats::rt_has_taken`]), so a flood can neither crowd the
    /// queue nor make the RT thread apply more than one per cycle.
    Setpoint {
        /// The publisher's `seq` (for the refusal record).
        seq: u64,
        f_ref_imp: Option<f64>,
        f_ref: Option<f64>,
    },
    /// Set the payload the model carries at the flange (a point mass; mass 0 removes it), not
    /// while a task runs; forgets the remembered free-space tare (the next one is judged
    /// afresh).
    SetPayload {
        mass_kg: f64,
        com_m: [f64; 3],
    },
    /// Start a move (checked for reachability by the service thread, which built the
    /// request: `osif_control::reach::plan_move`).
    Move(osif_control::moving::MoveRequest),
    /// The lease holder vanished: safe hold at the current pose.
    LeaseLost,
    /// Hold, then leave the loop.
    Shutdown,
}

/// A command with the id its acknowledgement carries.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RtCommand {
    pub id: u64,
    pub kind: RtCommandKind,
}

/// The RT thread's verdict on a command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RtAck {
    pub id: u64,
    /// `Accepted` or the refusal.
    pub reason: RefusalReason,
    /// Robot state code after the command (`osif_msgs::RobotStateCode` as u32).
    pub robot_state: u32,
}

/// Something the non-RT side should log.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RtEvent {
    /// The loop started (whether real-time scheduling is in effect is logged at setup).
    Started {
        cycle_s: f64,
    },
    TaskStarted {
        cycle: u64,
        task: u32,
    },
    PhaseChanged {
        cycle: u64,
        phase: u32,
    },
    TaskFinished {
        cycle: u64,
        outcome: u32,
    },
    ModeSwitched {
        cycle: u64,
        force_mode: bool,
        f_hat: f64,
    },
    /// A rejected tare measured an undeclared payload (`osif_control::wrench::PayloadCheck`):
    /// its mass, kg, the COM's horizontal offset from the TCP (base frame), m, and whether
    /// the controller applied it (`tare-payload = "apply"`) or the task refused.
    PayloadDetected {
        cycle: u64,
        mass_kg: f64,
        com_offset_m: [f64; 3],
        applied: bool,
    },
    Fault {
        cycle: u64,
        code: u32,
    },
    Recovered {
        cycle: u64,
    },
    /// A run of missed deadlines ended (or is still growing at `run`).
    DeadlineMissed {
        cycle: u64,
        run: u32,
    },
    ControllerFault {
        cycle: u64,
        code: u32,
    },
    HalError {
        cycle: u64,
    },
    Stopped {
        cycle: u64,
    },
}

/// Counters and state the RT thread publishes for the non-RT side.
#[derive(Debug, Default)]
pub struct RtShared {
    pub robot_state: AtomicU32,
    pub cycles: AtomicU64,
    pub fault_code: AtomicU32,
    pub task_running: AtomicBool,
    /// Events dropped because the event queue was full.
    pub events_dropped: AtomicU64,
    /// The loop has ended.
    pub stopped: AtomicBool,
    /// Client id of the lease holder (0: none), written by the service thread.
    pub lease_holder: AtomicU64,
    /// State samples dropped because the publisher thread fell behind.
    pub states_dropped: AtomicU64,
    /// Setpoint accounting, written by both sides.
    pub setpoints: SetpointStats,
    /// The measured joint positions of the last cycle (a seqlock: the service thread plans a
    /// move from them).
    pub joints: JointSeqlock,
}

/// Seven `f64` written by the RT thread each cycle, read consistently by another thread (a
/// seqlock: the sequence is odd while a write is under way). Writing is wait-free.
#[derive(Debug, Default)]
pub struct JointSeqlock {
    seq: AtomicU64,
    q: [AtomicU64; 7],
}

impl JointSeqlock {
    /// RT-safe.
    pub fn write(&self, q: &[f64; 7]) {
        let s = self.seq.load(Ordering::Relaxed);
        self.seq.store(s.wrapping_add(1), Ordering::Relaxed);
        std::sync::atomic::fence(Ordering::Release);
        for (a, v) in self.q.iter().zip(q) {
            a.store(v.to_bits(), Ordering::Relaxed);
        }
        self.seq.store(s.wrapping_add(2), Ordering::Release);
    }

    /// A consistent copy (`None` before the first write or when every try met a write).
    pub fn read(&self) -> Option<[f64; 7]> {
        for _ in 0..1000 {
            let s1 = self.seq.load(Ordering::Acquire);
            if s1 == 0 || s1 % 2 == 1 {
                std::hint::spin_loop();
                continue;
            }
            let mut q = [0.0; 7];
            for (v, a) in q.iter_mut().zip(&self.q) {
                *v = f64::from_bits(a.load(Ordering::Relaxed));
            }
            std::sync::atomic::fence(Ordering::Acquire);
            if self.seq.load(Ordering::Relaxed) == s1 {
                return Some(q);
            }
        }
        None
    }
}

/// What happened to the setpoint samples (`StateV3`'s setpoint fields). Counters wrap.
#[derive(Debug, Default)]
pub struct SetpointStats {
    received: AtomicU32,
    applied: AtomicU32,
    refused: AtomicU32,
    /// The latest refusal: reason code << 56 | field code << 48 | low 48 bits of the seq.
    last_refusal: AtomicU64,
    /// Id of the last `Setpoint` command the RT thread took from the queue.
    taken_id: AtomicU64,
}

/// A snapshot of [`SetpointStats`] for the state message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SetpointCounts {
    pub received: u32,
    pub applied: u32,
    pub refused: u32,
    /// (reason, field, seq) of the latest refusal; reason `Accepted` (0) while none.
    pub last_refusal: (u32, u32, u64),
}

const SEQ_BITS: u64 = (1 << 48) - 1;

impl SetpointStats {
    /// A sample arrived (service thread).
    pub fn received_from_non_rt(&self) {
        self.received.fetch_add(1, Ordering::Relaxed);
    }

    /// A sample was refused, by either side. RT-safe (two atomic operations).
    pub fn refused(&self, seq: u64, reason: RefusalReason, field: osif_msgs::FieldId) {
        self.refused.fetch_add(1, Ordering::Relaxed);
        let packed = (u64::from(reason.as_u32() & 0xff) << 56)
            | (u64::from(field.as_u32() & 0xff) << 48)
            | (seq & SEQ_BITS);
        self.last_refusal.store(packed, Ordering::Relaxed);
    }

    /// The RT thread took the `Setpoint` command `id` and applied it (or not). RT-safe.
    pub fn taken_from_rt(&self, id: u64, applied: bool) {
        if applied {
            self.applied.fetch_add(1, Ordering::Relaxed);
        }
        self.taken_id.store(id, Ordering::Release);
    }

    /// Whether the RT thread has taken the `Setpoint` command `id` (service thread).
    pub fn rt_has_taken(&self, id: u64) -> bool {
        self.taken_id.load(Ordering::Acquire) >= id
    }

    /// The counters now. RT-safe (four relaxed loads).
    pub fn counts(&self) -> SetpointCounts {
        let last = self.last_refusal.load(Ordering::Relaxed);
        SetpointCounts {
            received: self.received.load(Ordering::Relaxed),
            applied: self.applied.load(Ordering::Relaxed),
            refused: self.refused.load(Ordering::Relaxed),
            last_refusal: (
                (last >> 56) as u32,
                ((last >> 48) & 0xff) as u32,
                last & SEQ_BITS,
            ),
        }
    }
}

impl RtShared {
    pub fn new() -> Arc<Self> {
        Arc::new(Self::default())
    }

    /// Written by the RT thread each cycle. RT-safe.
    pub fn write_from_rt(&self, robot_state: u32, cycles: u64, fault_code: u32, running: bool) {
        self.robot_state.store(robot_state, Ordering::Relaxed);
        self.fault_code.store(fault_code, Ordering::Relaxed);
        self.task_running.store(running, Ordering::Relaxed);
        self.cycles.store(cycles, Ordering::Release);
    }

    /// Read by the service thread.
    pub fn robot_state_from_non_rt(&self) -> u32 {
        self.robot_state.load(Ordering::Relaxed)
    }

    pub fn cycles_from_non_rt(&self) -> u64 {
        self.cycles.load(Ordering::Acquire)
    }
}

/// The RT side of the queues.
#[derive(Debug)]
pub struct RtEnd {
    commands: rtrb::Consumer<RtCommand>,
    acks: rtrb::Producer<RtAck>,
    events: rtrb::Producer<RtEvent>,
    pub shared: Arc<RtShared>,
}

/// The non-RT side of the queues.
#[derive(Debug)]
pub struct NonRtEnd {
    commands: rtrb::Producer<RtCommand>,
    acks: rtrb::Consumer<RtAck>,
    events: rtrb::Consumer<RtEvent>,
    pub shared: Arc<RtShared>,
}

/// The RT side of the state ring.
#[derive(Debug)]
pub struct StateTx {
    tx: rtrb::Producer<StateV3>,
    shared: Arc<RtShared>,
}

/// The publisher thread's side of the state ring.
#[derive(Debug)]
pub struct StateRx {
    rx: rtrb::Consumer<StateV3>,
}

impl StateTx {
    /// Hands one sample to the publisher thread. RT-safe (wait-free); a full ring drops it.
    pub fn write_from_rt(&mut self, s: &StateV3) {
        if self.tx.push(*s).is_err() {
            self.shared.states_dropped.fetch_add(1, Ordering::Relaxed);
        }
    }
}

impl StateRx {
    /// The next sample, oldest first.
    pub fn read_from_non_rt(&mut self) -> Option<StateV3> {
        self.rx.pop().ok()
    }
}

/// The state ring for `shared`'s RT thread (setup; allocates the ring).
pub fn state_channel(shared: Arc<RtShared>) -> (StateTx, StateRx) {
    let (tx, rx) = rtrb::RingBuffer::new(STATE_QUEUE);
    (StateTx { tx, shared }, StateRx { rx })
}

/// Both ends (setup; allocates the rings).
pub fn channels() -> (NonRtEnd, RtEnd) {
    let (cp, cc) = rtrb::RingBuffer::new(COMMAND_QUEUE);
    let (ap, ac) = rtrb::RingBuffer::new(COMMAND_QUEUE);
    let (ep, ec) = rtrb::RingBuffer::new(EVENT_QUEUE);
    let shared = RtShared::new();
    (
        NonRtEnd {
            commands: cp,
            acks: ac,
            events: ec,
            shared: shared.clone(),
        },
        RtEnd {
            commands: cc,
            acks: ap,
            events: ep,
            shared,
        },
    )
}

impl RtEnd {
    /// Next command, if any. RT-safe (wait-free).
    pub fn read_from_rt(&mut self) -> Option<RtCommand> {
        self.commands.pop().ok()
    }

    /// The verdict on a command. RT-safe; a full queue drops it (the waiting side times out).
    pub fn ack_from_rt(&mut self, ack: RtAck) {
        let _ = self.acks.push(ack);
    }

    /// An event for the log. RT-safe; a full queue counts a drop.
    pub fn event_from_rt(&mut self, event: RtEvent) {
        if self.events.push(event).is_err() {
            self.shared.events_dropped.fetch_add(1, Ordering::Relaxed);
        }
    }
}

impl NonRtEnd {
    /// Queues a command; `false` when the queue is full (the RT thread is not draining).
    pub fn write_from_non_rt(&mut self, cmd: RtCommand) -> bool {
        self.commands.push(cmd).is_ok()
    }

    /// Next acknowledgement, if any.
    pub fn ack_from_rt(&mut self) -> Option<RtAck> {
        self.acks.pop().ok()
    }

    /// Next event, if any.
    pub fn event_from_rt(&mut self) -> Option<RtEvent> {
        self.events.pop().ok()
    }
}
