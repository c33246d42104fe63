//! The iceoryx2 service openers (feature `ipc`): every osif service opened with the QoS numbers
//! of this crate, the one place osifd, its clients, the benches and the tests open them (both
//! sides use the same constants, so start-up order does not matter). A name prefix lets tests
//! run isolated daemons side by side. Setup only: nothing here is RT-safe.

pub mod access;

use crate::*;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::prelude::{
    BackpressureStrategy, Config, EventId, Node, NodeBuilder, NodeName, ServiceName,
};

/// The iceoryx2 service variant osif uses (inter-process, shared memory).
pub type Ipc = iceoryx2::service::ipc::Service;

/// Why an iceoryx2 step failed (setup only).
#[derive(Debug, thiserror::Error)]
#[error("iceoryx2: {what}: {detail}")]
pub struct IpcError {
    /// The step that failed ("node", "state service", ...).
    pub what: &'static str,
    /// iceoryx2's error, as it prints it.
    pub detail: String,
}

fn err(what: &'static str) -> impl Fn(&dyn std::fmt::Debug) -> IpcError {
    move |e| IpcError {
        what,
        detail: format!("{e:?}"),
    }
}

/// `prefix + base` as a service name.
pub fn service_name(prefix: &str, base: &str) -> Result<ServiceName, IpcError> {
    let name = format!("{prefix}{base}");
    ServiceName::new(&name).map_err(|e| err("service name")(&e))
}

/// A node without the "no config file" warning.
pub fn node(name: &str) -> Result<Node<Ipc>, IpcError> {
    let node_name = NodeName::new(name).map_err(|e| err("node name")(&e))?;
    NodeBuilder::new()
        .name(&node_name)
        .config(&Config::default())
        .create::<Ipc>()
        .map_err(|e| err("node")(&e))
}

/// Removes what dead nodes left behind (a daemon killed with SIGKILL), so a restart comes up.
/// Returns (cleaned, failed).
pub fn cleanup_dead_nodes(node: &Node<Ipc>) -> (u64, u64) {
    let s = node.try_cleanup_dead_nodes();
    (s.cleanups, s.failed_cleanups)
}

/// The daemon's state publisher.
pub type StatePublisher = Publisher<Ipc, StateV3, ()>;
/// The opened `osif/state` service.
pub type StateService =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, StateV3, ()>;

/// The state service with the msgs QoS (both sides of it open it this way).
pub fn state_service(node: &Node<Ipc>, prefix: &str) -> Result<StateService, IpcError> {
    node.service_builder(&service_name(prefix, STATE_SERVICE)?)
        .publish_subscribe::<StateV3>()
        .max_publishers(STATE_MAX_PUBLISHERS)
        .max_subscribers(STATE_MAX_SUBSCRIBERS)
        .history_size(STATE_HISTORY_SIZE)
        .subscriber_max_buffer_size(STATE_SUBSCRIBER_BUFFER_SIZE)
        .subscriber_max_borrowed_samples(STATE_SUBSCRIBER_MAX_BORROWED_SAMPLES)
        .enable_safe_overflow(STATE_SAFE_OVERFLOW)
        .max_nodes(MAX_NODES)
        .open_or_create()
        .map_err(|e| err("state service")(&e))
}

/// The state publisher (created on the publisher thread: ports are `!Send`).
pub fn state_publisher(node: &Node<Ipc>, prefix: &str) -> Result<StatePublisher, IpcError> {
    state_service(node, prefix)?
        .publisher_builder()
        .max_loaned_samples(STATE_PUBLISHER_MAX_LOANED_SAMPLES)
        .backpressure_strategy(BackpressureStrategy::DiscardData)
        .create()
        .map_err(|e| err("state publisher")(&e))
}

/// Publishes one state sample in place. RT-safe (iceoryx2 `loan_uninit` + `send`: no
/// allocation, no syscall on the hot path); a failure is counted by the caller.
pub fn publish_state(publisher: &StatePublisher, state: &StateV3) -> bool {
    match publisher.loan_uninit() {
        Ok(sample) => sample.write_payload(*state).send().is_ok(),
        Err(_) => false,
    }
}

/// A client's state subscriber.
pub type StateSubscriber = iceoryx2::port::subscriber::Subscriber<Ipc, StateV3, ()>;

/// A state subscriber (a client's): the latest sample at once (history), then every sample,
/// [`STATE_SUBSCRIBER_BUFFER_SIZE`] deep.
pub fn state_subscriber(node: &Node<Ipc>, prefix: &str) -> Result<StateSubscriber, IpcError> {
    state_service(node, prefix)?
        .subscriber_builder()
        .create()
        .map_err(|e| err("state subscriber")(&e))
}

/// The daemon's command server.
pub type CommandServer = iceoryx2::port::server::Server<Ipc, CommandV2, (), ReplyV1, ()>;
/// The opened `osif/command` service.
pub type CommandService =
    iceoryx2::service::port_factory::request_response::PortFactory<Ipc, CommandV2, (), ReplyV1, ()>;

/// The command service with the msgs QoS (both sides of it open it this way).
pub fn command_service(node: &Node<Ipc>, prefix: &str) -> Result<CommandService, IpcError> {
    node.service_builder(&service_name(prefix, COMMAND_SERVICE)?)
        .request_response::<CommandV2, ReplyV1>()
        .max_servers(COMMAND_MAX_SERVERS)
        .max_clients(COMMAND_MAX_CLIENTS)
        .max_active_requests_per_client(COMMAND_MAX_ACTIVE_REQUESTS_PER_CLIENT)
        .max_loaned_requests(COMMAND_MAX_LOANED_REQUESTS)
        .max_response_buffer_size(COMMAND_MAX_RESPONSE_BUFFER_SIZE)
        .max_borrowed_responses_per_pending_response(
            COMMAND_MAX_BORROWED_RESPONSES_PER_PENDING_RESPONSE,
        )
        .enable_safe_overflow_for_requests(COMMAND_SAFE_OVERFLOW_FOR_REQUESTS)
        .enable_safe_overflow_for_responses(COMMAND_SAFE_OVERFLOW_FOR_RESPONSES)
        .enable_fire_and_forget_requests(COMMAND_FIRE_AND_FORGET)
        .max_nodes(MAX_NODES)
        .open_or_create()
        .map_err(|e| err("command service")(&e))
}

/// The command server.
pub fn command_server(node: &Node<Ipc>, prefix: &str) -> Result<CommandServer, IpcError> {
    command_service(node, prefix)?
        .server_builder()
        .backpressure_strategy(BackpressureStrategy::DiscardData)
        .create()
        .map_err(|e| err("command server")(&e))
}

/// A client's command client.
pub type CommandClient = iceoryx2::port::client::Client<Ipc, CommandV2, (), ReplyV1, ()>;

/// A command client. Only send once the server exists (a request sent before reaches nobody).
pub fn command_client(node: &Node<Ipc>, prefix: &str) -> Result<CommandClient, IpcError> {
    command_service(node, prefix)?
        .client_builder()
        .create()
        .map_err(|e| err("command client")(&e))
}

/// The daemon's setpoint subscriber.
pub type SetpointSubscriber = iceoryx2::port::subscriber::Subscriber<Ipc, SetpointV1, ()>;

/// A client's setpoint publisher.
pub type SetpointPublisher = Publisher<Ipc, SetpointV1, ()>;

/// The setpoint service with the msgs QoS (the daemon's subscriber and every client's
/// publisher open it this way).
fn setpoint_service(
    node: &Node<Ipc>,
    prefix: &str,
) -> Result<
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, SetpointV1, ()>,
    IpcError,
> {
    node.service_builder(&service_name(prefix, SETPOINT_SERVICE)?)
        .publish_subscribe::<SetpointV1>()
        .max_publishers(SETPOINT_MAX_PUBLISHERS)
        .max_subscribers(SETPOINT_MAX_SUBSCRIBERS)
        .history_size(SETPOINT_HISTORY_SIZE)
        .subscriber_max_buffer_size(SETPOINT_SUBSCRIBER_BUFFER_SIZE)
        .subscriber_max_borrowed_samples(SETPOINT_SUBSCRIBER_MAX_BORROWED_SAMPLES)
        .enable_safe_overflow(SETPOINT_SAFE_OVERFLOW)
        .max_nodes(MAX_NODES)
        .open_or_create()
        .map_err(|e| err("setpoint service")(&e))
}

/// The setpoint subscriber (the daemon's service thread).
pub fn setpoint_subscriber(node: &Node<Ipc>, prefix: &str) -> Result<SetpointSubscriber, IpcError> {
    setpoint_service(node, prefix)?
        .subscriber_builder()
        .create()
        .map_err(|e| err("setpoint subscriber")(&e))
}

/// A client's setpoint publisher (only the lease holder's samples are applied). After each
/// `send`, notify the [`wake_notifier`] so the daemon forwards the setpoint at once.
pub fn setpoint_publisher(node: &Node<Ipc>, prefix: &str) -> Result<SetpointPublisher, IpcError> {
    setpoint_service(node, prefix)?
        .publisher_builder()
        .create()
        .map_err(|e| err("setpoint publisher")(&e))
}

/// The daemon's state-event notifier.
pub type StateNotifier = iceoryx2::port::notifier::Notifier<Ipc>;

/// A client's state-event listener.
pub type StateListener = iceoryx2::port::listener::Listener<Ipc>;

/// The state-event service with the msgs QoS (both sides of it open it this way).
fn state_event_service(
    node: &Node<Ipc>,
    prefix: &str,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<Ipc>, IpcError> {
    node.service_builder(&service_name(prefix, STATE_EVENT_SERVICE)?)
        .event()
        .max_notifiers(STATE_EVENT_MAX_NOTIFIERS)
        .max_listeners(STATE_EVENT_MAX_LISTENERS)
        .event_id_max_value(STATE_EVENT_ID_MAX_VALUE)
        .notifier_dead_event(EventId::new(STATE_EVENT_NOTIFIER_DEAD))
        .max_nodes(MAX_NODES)
        .open_or_create()
        .map_err(|e| err("state-event service")(&e))
}

/// The state-event notifier (the daemon's; its default event is [`STATE_EVENT_NEW_STATE`]).
pub fn state_notifier(node: &Node<Ipc>, prefix: &str) -> Result<StateNotifier, IpcError> {
    state_event_service(node, prefix)?
        .notifier_builder()
        .default_event_id(EventId::new(STATE_EVENT_NEW_STATE))
        .create()
        .map_err(|e| err("state-event notifier")(&e))
}

/// A state-event listener (a client waiting for new state without polling).
pub fn state_listener(node: &Node<Ipc>, prefix: &str) -> Result<StateListener, IpcError> {
    state_event_service(node, prefix)?
        .listener_builder()
        .create()
        .map_err(|e| err("state-event listener")(&e))
}

/// The daemon's wake listener.
pub type WakeListener = iceoryx2::port::listener::Listener<Ipc>;
/// A client's wake notifier.
pub type WakeNotifier = iceoryx2::port::notifier::Notifier<Ipc>;

fn wake_service(
    node: &Node<Ipc>,
    prefix: &str,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<Ipc>, IpcError> {
    node.service_builder(&service_name(prefix, WAKE_SERVICE)?)
        .event()
        .max_notifiers(WAKE_MAX_NOTIFIERS)
        .max_listeners(WAKE_MAX_LISTENERS)
        .event_id_max_value(WAKE_EVENT_ID_MAX_VALUE)
        .max_nodes(MAX_NODES)
        .open_or_create()
        .map_err(|e| err("wake service")(&e))
}

/// The daemon's side of the wake service: its service thread waits on it.
pub fn wake_listener(node: &Node<Ipc>, prefix: &str) -> Result<WakeListener, IpcError> {
    wake_service(node, prefix)?
        .listener_builder()
        .create()
        .map_err(|e| err("wake listener")(&e))
}

/// A client's side of the wake service: `notify()` after publishing a setpoint or sending a
/// command, so the daemon forwards it at once.
pub fn wake_notifier(node: &Node<Ipc>, prefix: &str) -> Result<WakeNotifier, IpcError> {
    wake_service(node, prefix)?
        .notifier_builder()
        .default_event_id(EventId::new(WAKE_EVENT_INPUT))
        .create()
        .map_err(|e| err("wake notifier")(&e))
}
