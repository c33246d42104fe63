//! The typed connection to `osifd`: commands with bounded reply waits, the lease, the state
//! stream.
//!
//! Everything here is single-threaded: iceoryx2 `ipc` ports are `!Send`, so a [`Client`], its
//! [`StateStream`]s and its [`LeaseKeeper`] live on the thread that created them, and the lease is
//! renewed from the caller's own polling loop ([`LeaseKeeper::tick`] between state polls).

use std::hash::{BuildHasher, Hasher};
use std::time::{Duration, Instant};

use iceoryx2::node::NodeWaitFailure;
use iceoryx2::pending_response::PendingResponse;
use iceoryx2::port::client::Client as IoxClient;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;
use osif_msgs::{
    COMMAND_REPLY_TIMEOUT_MS, COMMAND_SERVICE, CommandKind, CommandV2, FieldId, PayloadV1,
    RefusalReason, ReplyV1, SETPOINT_SERVICE, STATE_EVENT_SERVICE, STATE_SERVICE, StateV3,
    TaskParamsV2,
};

use crate::error::Error;

/// How long without a state sample means the daemon is lost (exit code 8).
pub const STATE_SILENCE_LIMIT: Duration = Duration::from_secs(1);
/// The poll interval of every client loop (drain the state subscriber, poll replies).
pub const POLL_INTERVAL: Duration = Duration::from_millis(1);
/// The longest one [`StateStream::drain`] runs: well inside the lease's 250 ms, so a loop that
/// drains and then renews (every 50 ms) keeps its lease however fast the daemon publishes.
pub const DRAIN_BUDGET: Duration = Duration::from_millis(20);
/// [`COMMAND_REPLY_TIMEOUT_MS`] as a `Duration`.
pub const COMMAND_REPLY_TIMEOUT: Duration = Duration::from_millis(COMMAND_REPLY_TIMEOUT_MS);

type CommandPort = IoxClient<ipc::Service, CommandV2, (), ReplyV1, ()>;
type Pending = PendingResponse<ipc::Service, CommandV2, (), ReplyV1, ()>;

/// The iceoryx2 service names the client uses: the `osif-msgs` names behind an optional prefix
/// (tests use `"test-<pid>-<n>/"` so they never meet a real daemon or each other).
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct ServiceNames {
    prefix: String,
}

impl ServiceNames {
    /// The names with `prefix` in front (`""` = the daemon's names).
    #[must_use]
    pub fn with_prefix(prefix: &str) -> Self {
        Self {
            prefix: prefix.to_owned(),
        }
    }

    /// The prefix.
    #[must_use]
    pub fn prefix(&self) -> &str {
        &self.prefix
    }

    /// The state service name.
    #[must_use]
    pub fn state(&self) -> String {
        format!("{}{STATE_SERVICE}", self.prefix)
    }

    /// The command service name.
    #[must_use]
    pub fn command(&self) -> String {
        format!("{}{COMMAND_SERVICE}", self.prefix)
    }

    /// The setpoint service name.
    #[must_use]
    pub fn setpoint(&self) -> String {
        format!("{}{SETPOINT_SERVICE}", self.prefix)
    }

    /// The state-event service name.
    #[must_use]
    pub fn state_event(&self) -> String {
        format!("{}{STATE_EVENT_SERVICE}", self.prefix)
    }
}

/// Parses a service name.
pub fn service_name(name: &str) -> Result<ServiceName, Error> {
    ServiceName::new(name).map_err(Error::ipc("service name"))
}

/// A held lease.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Lease {
    /// The token every lease-bound command carries.
    pub token: u64,
    /// Lifetime left when the daemon replied, ms.
    pub expires_in_ms: u64,
}

/// One client process's connection to the daemon.
pub struct Client {
    node: Node<ipc::Service>,
    names: ServiceNames,
    command: CommandPort,
    wake: Option<osif_msgs::ipc::WakeNotifier>,
    state: PubSubFactory<ipc::Service, StateV3, ()>,
    client_id: u64,
    next_seq: u64,
    lease: Option<Lease>,
    interrupted: bool,
}

impl std::fmt::Debug for Client {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Client")
            .field("names", &self.names)
            .field("client_id", &self.client_id)
            .field("lease", &self.lease)
            .finish_non_exhaustive()
    }
}

/// A random, non-zero client id (SipHash with the std's random keys over pid and time).
fn random_id() -> u64 {
    let mut h = std::collections::hash_map::RandomState::new().build_hasher();
    h.write_u32(std::process::id());
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos())
        .unwrap_or_default();
    h.write_u128(now);
    h.finish().max(1)
}

impl Client {
    /// Connects to the daemon under the `osif-msgs` service names. Fails with
    /// [`Error::NoDaemon`] at once when the command service does not exist.
    pub fn connect() -> Result<Self, Error> {
        Self::connect_with(ServiceNames::default())
    }

    /// Connects with `prefix` in front of every service name.
    pub fn connect_with_prefix(prefix: &str) -> Result<Self, Error> {
        Self::connect_with(ServiceNames::with_prefix(prefix))
    }

    /// Connects with the given service names.
    pub fn connect_with(names: ServiceNames) -> Result<Self, Error> {
        let node = NodeBuilder::new()
            .create::<ipc::Service>()
            .map_err(Error::ipc("create node"))?;
        // iceoryx2 installs its SIGINT/SIGTERM handler lazily, on the first termination check:
        // do it now, so a Ctrl-C from here on is noticed by `Client::sleep` instead of killing
        // the process while it holds the lease.
        let _ = node.wait(Duration::ZERO);
        // A crashed daemon (or client) leaves stale resources; removing them is cheap and makes
        // the checks below answer for the living.
        let _ = node.try_cleanup_dead_nodes();
        let command_name = service_name(&names.command())?;
        let exists = ipc::Service::does_exist(
            &command_name,
            node.config(),
            MessagingPattern::RequestResponse,
        )
        .map_err(Error::ipc("look up the command service"))?;
        if !exists {
            return Err(Error::NoDaemon(format!(
                "the command service {} does not exist (is osifd running?)",
                names.command()
            )));
        }
        // The daemon's own opener: the same QoS on both sides by construction.
        let command_service = osif_msgs::ipc::command_service(&node, names.prefix())
            .map_err(Error::ipc("open the command service"))?;
        let command = command_service
            .client_builder()
            .create()
            .map_err(Error::ipc("create the command client"))?;
        let state = open_state_service(&node, &names)?;
        // The daemon's wake event: notified after each command so its service thread handles
        // it at once instead of at its next poll. Optional: an older daemon without it still
        // answers within its poll interval.
        let wake = osif_msgs::ipc::wake_notifier(&node, names.prefix()).ok();
        Ok(Self {
            node,
            names,
            command,
            wake,
            state,
            client_id: random_id(),
            next_seq: 1,
            lease: None,
            interrupted: false,
        })
    }

    /// This client's id (what the daemon reports as `lease_holder_id`).
    #[must_use]
    pub fn client_id(&self) -> u64 {
        self.client_id
    }

    /// The service names in use.
    #[must_use]
    pub fn names(&self) -> &ServiceNames {
        &self.names
    }

    /// The lease this client holds (as far as it knows).
    #[must_use]
    pub fn lease(&self) -> Option<Lease> {
        self.lease
    }

    /// A new state subscriber. It receives the latest sample at once (history) and every sample
    /// after that, as long as it is drained at least every 4 ms.
    pub fn state_stream(&self) -> Result<StateStream, Error> {
        let subscriber = self
            .state
            .subscriber_builder()
            .create()
            .map_err(Error::ipc("create the state subscriber"))?;
        Ok(StateStream::new(subscriber))
    }

    /// Sleeps `d` and notes a termination request (SIGINT/SIGTERM, caught by iceoryx2's signal
    /// handler, which the node installs). Check it with [`Client::interrupted`].
    pub fn sleep(&mut self, d: Duration) {
        match self.node.wait(d) {
            Ok(()) => {}
            Err(NodeWaitFailure::Interrupt | NodeWaitFailure::TerminationRequest) => {
                self.interrupted = true;
            }
        }
    }

    /// Whether Ctrl-C / SIGTERM arrived during a [`Client::sleep`] (sticky).
    #[must_use]
    pub fn interrupted(&self) -> bool {
        self.interrupted
    }

    /// Sends `kind` with `params` and returns the pending response (not waiting).
    fn send(&mut self, kind: CommandKind, params: TaskParamsV2) -> Result<Pending, Error> {
        self.send_with(kind, |c| c.with_params(params))
    }

    /// Sends a command of `kind` whose blocks `body` fills in (id, lease token and sequence
    /// number are this client's).
    fn send_with(
        &mut self,
        kind: CommandKind,
        body: impl FnOnce(CommandV2) -> CommandV2,
    ) -> Result<Pending, Error> {
        let seq = self.next_seq;
        self.next_seq += 1;
        let token = self.lease.map_or(0, |l| l.token);
        let cmd = body(CommandV2::new(kind, self.client_id, token, seq));
        let pending = self
            .command
            .send_copy(cmd)
            .map_err(Error::ipc("send a command"))?;
        if pending.number_of_server_connections() == 0 {
            return Err(Error::NoDaemon(format!(
                "no server on {} (osifd is not running)",
                self.names.command()
            )));
        }
        if let Some(w) = &self.wake {
            // A failed notify only costs the daemon's poll interval: not an error.
            let _ = w.notify();
        }
        Ok(pending)
    }

    /// Polls `pending` once: the reply, if it arrived.
    fn poll(pending: &Pending) -> Result<Option<ReplyV1>, Error> {
        let reply = pending
            .receive()
            .map_err(Error::ipc("receive a reply"))?
            .map(|r| *r.payload());
        if let Some(r) = &reply {
            r.check_version()?;
        }
        Ok(reply)
    }

    /// Sends `kind` and waits (bounded by [`COMMAND_REPLY_TIMEOUT`], 1 ms polls) for the reply.
    /// A refusal is returned as a reply, not an error.
    pub fn request(&mut self, kind: CommandKind, params: TaskParamsV2) -> Result<ReplyV1, Error> {
        self.request_with(kind, |c| c.with_params(params))
    }

    /// As [`Client::request`], with the command's blocks filled in by `body` (the move of
    /// `Move`, the payload of `SetPayload`).
    pub fn request_with(
        &mut self,
        kind: CommandKind,
        body: impl FnOnce(CommandV2) -> CommandV2,
    ) -> Result<ReplyV1, Error> {
        let pending = self.send_with(kind, body)?;
        let start = Instant::now();
        loop {
            if let Some(reply) = Self::poll(&pending)? {
                return Ok(reply);
            }
            if start.elapsed() >= COMMAND_REPLY_TIMEOUT {
                return Err(Error::NoDaemon(format!(
                    "no reply to {} within {COMMAND_REPLY_TIMEOUT_MS} ms",
                    kind.as_str()
                )));
            }
            // Not `node.wait`: a Ctrl-C must not cut the reply wait of the clean-up commands.
            std::thread::sleep(POLL_INTERVAL);
        }
    }

    /// As [`Client::request`], but a refusal becomes [`Error::Refused`].
    pub fn command(&mut self, kind: CommandKind, params: TaskParamsV2) -> Result<ReplyV1, Error> {
        self.command_with(kind, |c| c.with_params(params))
    }

    /// As [`Client::request_with`], but a refusal becomes [`Error::Refused`].
    pub fn command_with(
        &mut self,
        kind: CommandKind,
        body: impl FnOnce(CommandV2) -> CommandV2,
    ) -> Result<ReplyV1, Error> {
        let reply = self.request_with(kind, body)?;
        check_accepted(kind, &reply)?;
        Ok(reply)
    }

    /// Sets the payload the daemon's model carries at the flange: `mass_kg` at `com_m` (flange
    /// frame), a point mass; 0 kg removes it. Needs the lease, refused while a task runs. The
    /// next tare is judged afresh (the payload changed the free-space wrench).
    pub fn set_payload(&mut self, mass_kg: f64, com_m: [f64; 3]) -> Result<ReplyV1, Error> {
        self.command_with(CommandKind::SetPayload, |c| {
            c.with_payload(PayloadV1 { mass_kg, com_m })
        })
    }

    /// Starts a move (needs the lease); a refusal becomes [`Error::Refused`].
    pub fn start_move(&mut self, motion: osif_msgs::MoveParamsV1) -> Result<ReplyV1, Error> {
        self.command_with(CommandKind::Move, |c| c.with_motion(motion))
    }

    /// Asks for the lease; on success every later command carries its token.
    pub fn acquire_lease(&mut self) -> Result<Lease, Error> {
        let reply = self.command(CommandKind::AcquireLease, TaskParamsV2::zeroed())?;
        Ok(self.acquire_from_reply(&reply))
    }

    /// Takes the lease granted by an accepted `AcquireLease` reply.
    pub(crate) fn acquire_from_reply(&mut self, reply: &ReplyV1) -> Lease {
        let lease = Lease {
            token: reply.lease_token,
            expires_in_ms: reply.lease_expires_in_ms,
        };
        self.lease = Some(lease);
        lease
    }

    /// Renews the lease now (blocking; in a loop prefer [`LeaseKeeper`]).
    pub fn renew_lease(&mut self) -> Result<Lease, Error> {
        let reply = self.request(CommandKind::RenewLease, TaskParamsV2::zeroed())?;
        self.apply_renewal(&reply)
    }

    fn apply_renewal(&mut self, reply: &ReplyV1) -> Result<Lease, Error> {
        let reason = reply.reason()?;
        if !reply.accepted || !reason.is_accepted() {
            self.lease = None;
            return Err(Error::LeaseLost(reason));
        }
        let lease = Lease {
            token: reply.lease_token,
            expires_in_ms: reply.lease_expires_in_ms,
        };
        self.lease = Some(lease);
        Ok(lease)
    }

    /// Gives the lease back (no-op when none is held). The token is forgotten even if the
    /// daemon does not answer.
    pub fn release_lease(&mut self) -> Result<(), Error> {
        if self.lease.is_none() {
            return Ok(());
        }
        let result = self.command(CommandKind::ReleaseLease, TaskParamsV2::zeroed());
        self.lease = None;
        result.map(|_| ())
    }

    /// Starts the probe task (needs the lease).
    pub fn start_probe(&mut self, params: TaskParamsV2) -> Result<ReplyV1, Error> {
        self.command(CommandKind::StartProbe, params)
    }

    /// Starts the assemble task (needs the lease).
    pub fn start_assemble(&mut self, params: TaskParamsV2) -> Result<ReplyV1, Error> {
        self.command(CommandKind::StartAssemble, params)
    }

    /// Stops the running task (any client may).
    pub fn stop(&mut self) -> Result<ReplyV1, Error> {
        self.command(CommandKind::Stop, TaskParamsV2::zeroed())
    }

    /// Holds the current pose (any client may).
    pub fn hold(&mut self) -> Result<ReplyV1, Error> {
        self.command(CommandKind::Hold, TaskParamsV2::zeroed())
    }

    /// Clears a latched fault (needs the lease: acquire it first).
    pub fn recover(&mut self) -> Result<ReplyV1, Error> {
        self.command(CommandKind::Recover, TaskParamsV2::zeroed())
    }

    /// Changes the running task's f_ref_imp and f_ref (needs the lease).
    pub fn set_setpoint(&mut self, f_ref_imp: f64, f_ref: f64) -> Result<ReplyV1, Error> {
        let params = TaskParamsV2 {
            f_imp_max: f_ref_imp,
            f_ref,
            ..TaskParamsV2::zeroed()
        };
        self.command(CommandKind::SetSetpoint, params)
    }

    /// The daemon's `Status` reply (robot state, instance id).
    pub fn status(&mut self) -> Result<ReplyV1, Error> {
        self.command(CommandKind::Status, TaskParamsV2::zeroed())
    }

    /// A status reply and one state sample (waits at most [`STATE_SILENCE_LIMIT`] for it).
    pub fn snapshot(&mut self) -> Result<(ReplyV1, StateV3), Error> {
        let reply = self.status()?;
        let mut stream = self.state_stream()?;
        let state = stream.wait_for_sample(self, STATE_SILENCE_LIMIT)?;
        Ok((reply, state))
    }
}

/// `Err(Refused)` unless the reply accepts `kind`.
pub fn check_accepted(kind: CommandKind, reply: &ReplyV1) -> Result<(), Error> {
    let reason = reply.reason()?;
    if reply.accepted && reason.is_accepted() {
        return Ok(());
    }
    let field = reply.field()?;
    Err(Error::Refused {
        command: kind,
        // `accepted == false` with reason 0 is not a valid reply; report it as unknown.
        reason: if reason.is_accepted() {
            RefusalReason::UnknownCommand
        } else {
            reason
        },
        field: if reason.is_accepted() {
            FieldId::None
        } else {
            field
        },
    })
}

fn open_state_service(
    node: &Node<ipc::Service>,
    names: &ServiceNames,
) -> Result<PubSubFactory<ipc::Service, StateV3, ()>, Error> {
    osif_msgs::ipc::state_service(node, names.prefix())
        .map_err(Error::ipc("open the state service"))
}

/// Renews the client's lease at [`LeaseKeeper::DEFAULT_PERIOD`] (20 Hz) from the caller's loop,
/// without blocking it: the renewal is sent, and its reply collected on a later
/// [`LeaseKeeper::tick`].
pub struct LeaseKeeper {
    period: Duration,
    last_sent: Instant,
    pending: Option<(Pending, Instant)>,
    renewals: u64,
}

impl std::fmt::Debug for LeaseKeeper {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LeaseKeeper")
            .field("period", &self.period)
            .field("renewals", &self.renewals)
            .field("pending", &self.pending.is_some())
            .finish()
    }
}

impl LeaseKeeper {
    /// 20 Hz: the daemon requires >= 10 Hz (its lease lasts 250 ms by default).
    pub const DEFAULT_PERIOD: Duration = Duration::from_millis(50);

    /// A keeper that renews every `period`, starting one period from now.
    #[must_use]
    pub fn new(period: Duration) -> Self {
        Self {
            period,
            last_sent: Instant::now(),
            pending: None,
            renewals: 0,
        }
    }

    /// Renewals confirmed so far.
    #[must_use]
    pub fn renewals(&self) -> u64 {
        self.renewals
    }

    /// Collects a renewal reply if one arrived, and sends the next renewal when due. Errors:
    /// [`Error::LeaseLost`] when the daemon refuses the renewal, [`Error::DaemonLost`] when its
    /// reply does not come within [`COMMAND_REPLY_TIMEOUT`] or its server is gone.
    pub fn tick(&mut self, client: &mut Client) -> Result<(), Error> {
        if client.lease.is_none() {
            return Ok(());
        }
        if let Some((pending, sent)) = &self.pending {
            match Client::poll(pending)? {
                Some(reply) => {
                    self.pending = None;
                    client.apply_renewal(&reply)?;
                    self.renewals += 1;
                }
                None if sent.elapsed() >= COMMAND_REPLY_TIMEOUT => {
                    self.pending = None;
                    return Err(Error::DaemonLost(format!(
                        "no reply to renew-lease within {COMMAND_REPLY_TIMEOUT_MS} ms"
                    )));
                }
                None => return Ok(()),
            }
        }
        if self.last_sent.elapsed() >= self.period {
            // The daemon that granted the lease is gone (killed, restarting): it was there, so
            // this is a lost daemon (exit 8), not a missing one.
            let pending = client
                .send(CommandKind::RenewLease, TaskParamsV2::zeroed())
                .map_err(|e| match e {
                    Error::NoDaemon(detail) => Error::DaemonLost(detail),
                    e => e,
                })?;
            let now = Instant::now();
            self.last_sent = now;
            self.pending = Some((pending, now));
        }
        Ok(())
    }

    /// Drops an outstanding renewal (before releasing the lease).
    pub fn cancel(&mut self) {
        self.pending = None;
    }
}

/// A state subscriber that keeps count: samples received, gaps in `seq` (samples overwritten
/// before they were read), daemon restarts (instance id changes), time since the last sample.
pub struct StateStream {
    subscriber: Subscriber<ipc::Service, StateV3, ()>,
    last_seq: Option<u64>,
    instance_id: Option<u64>,
    received: u64,
    gaps: u64,
    lost: u64,
    restarts: u64,
    last_arrival: Instant,
}

impl std::fmt::Debug for StateStream {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("StateStream")
            .field("last_seq", &self.last_seq)
            .field("instance_id", &self.instance_id)
            .field("received", &self.received)
            .field("gaps", &self.gaps)
            .field("lost", &self.lost)
            .finish_non_exhaustive()
    }
}

impl StateStream {
    fn new(subscriber: Subscriber<ipc::Service, StateV3, ()>) -> Self {
        Self {
            subscriber,
            last_seq: None,
            instance_id: None,
            received: 0,
            gaps: 0,
            lost: 0,
            restarts: 0,
            last_arrival: Instant::now(),
        }
    }

    /// The next sample, if one is waiting (never blocks). Checks the wire version.
    pub fn try_next(&mut self) -> Result<Option<StateV3>, Error> {
        let Some(sample) = self
            .subscriber
            .receive()
            .map_err(Error::ipc("receive state"))?
        else {
            return Ok(None);
        };
        let s = *sample.payload();
        drop(sample);
        s.check_version()?;
        self.account(&s);
        Ok(Some(s))
    }

    fn account(&mut self, s: &StateV3) {
        self.received += 1;
        self.last_arrival = Instant::now();
        if self
            .instance_id
            .is_some_and(|id| id != s.daemon_instance_id)
        {
            self.restarts += 1;
            self.last_seq = None;
        }
        self.instance_id = Some(s.daemon_instance_id);
        if let Some(last) = self.last_seq
            && s.seq > last + 1
        {
            self.gaps += 1;
            self.lost += s.seq - last - 1;
        }
        self.last_seq = Some(s.seq);
    }

    /// Hands the waiting samples to `f` in order; returns how many. Stops at the first error
    /// of `f`, and after [`DRAIN_BUDGET`] of wall time even if samples are still waiting: a
    /// consumer slower than the daemon (a debug build following a lockstep daemon at full
    /// speed) would otherwise never return to its loop, and a lease renewed there would
    /// expire mid-task. The samples left wait for the next call (or are overwritten: counted
    /// as gaps).
    pub fn drain(
        &mut self,
        mut f: impl FnMut(&StateV3) -> Result<(), Error>,
    ) -> Result<usize, Error> {
        let start = Instant::now();
        let mut n = 0;
        while let Some(s) = self.try_next()? {
            n += 1;
            f(&s)?;
            if start.elapsed() >= DRAIN_BUDGET {
                break;
            }
        }
        Ok(n)
    }

    /// Waits (1 ms polls, at most `timeout`) for one sample. No sample → [`Error::DaemonLost`].
    /// A termination request → [`Error::Interrupted`].
    pub fn wait_for_sample(
        &mut self,
        client: &mut Client,
        timeout: Duration,
    ) -> Result<StateV3, Error> {
        let start = Instant::now();
        loop {
            if let Some(s) = self.try_next()? {
                return Ok(s);
            }
            if start.elapsed() >= timeout {
                return Err(Error::DaemonLost(format!(
                    "no state sample on {} within {:.1} s",
                    client.names.state(),
                    timeout.as_secs_f64()
                )));
            }
            client.sleep(POLL_INTERVAL);
            if client.interrupted() {
                return Err(Error::Interrupted);
            }
        }
    }

    /// Samples received.
    #[must_use]
    pub fn received(&self) -> u64 {
        self.received
    }

    /// Gaps in `seq` seen (runs of overwritten samples).
    #[must_use]
    pub fn gaps(&self) -> u64 {
        self.gaps
    }

    /// Samples lost in those gaps.
    #[must_use]
    pub fn lost(&self) -> u64 {
        self.lost
    }

    /// Instance id changes seen.
    #[must_use]
    pub fn restarts(&self) -> u64 {
        self.restarts
    }

    /// The instance id of the last sample.
    #[must_use]
    pub fn instance_id(&self) -> Option<u64> {
        self.instance_id
    }

    /// Wall time since the last sample arrived (or since the stream was created).
    #[must_use]
    pub fn silent_for(&self) -> Duration {
        self.last_arrival.elapsed()
    }

    /// `Err(DaemonLost)` when no sample arrived for [`STATE_SILENCE_LIMIT`].
    pub fn check_alive(&self) -> Result<(), Error> {
        let silent = self.silent_for();
        if silent >= STATE_SILENCE_LIMIT {
            return Err(Error::DaemonLost(format!(
                "no state sample for {:.1} s",
                silent.as_secs_f64()
            )));
        }
        Ok(())
    }
}
