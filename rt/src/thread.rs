//! The two threads around the loop, started the same way by osifd and by the benchmarks that
//! measure it: the RT thread (OS setup first, then the cycle is built on it, then
//! [`run_loop`]) and the state publisher thread (drains the RT thread's state ring into
//! iceoryx2). Setup code: it allocates and may block; the loop it starts does neither.

use crate::channels::{RtEnd, RtShared, StateRx, StateTx};
use crate::cycle::Cycle;
use crate::os::{RtGranted, RtSettings, setup_current_thread};
use crate::run_loop::{LoopExit, LoopPacing, run_loop};
use osif_hal::Hal;
use osif_msgs::StateV3;
use osif_msgs::ipc::{self, IpcError, StatePublisher};
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::thread::JoinHandle;
use std::time::Duration;

/// How long [`spawn_rt_thread`] waits for the RT thread's setup and cycle before giving up.
pub const RT_START_TIMEOUT: Duration = Duration::from_secs(10);

/// Where the RT thread puts each cycle's state (called on the RT thread: must be RT-safe).
pub trait StateSink: Send + 'static {
    /// Hands one state sample on. RT-safe.
    fn publish(&mut self, s: &StateV3);
}

/// osifd's path: the SPSC ring to the publisher thread.
impl StateSink for StateTx {
    fn publish(&mut self, s: &StateV3) {
        self.write_from_rt(s);
    }
}

/// How the RT thread runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RtThreadConfig {
    pub settings: RtSettings,
    pub pacing: LoopPacing,
    /// Leave the loop after this many cycles (tests, benchmarks).
    pub max_cycles: Option<u64>,
}

/// What the RT thread had when its loop ended.
#[derive(Debug)]
pub struct RtOutcome<H: Hal, S> {
    pub cycle: Cycle<H>,
    pub end: RtEnd,
    pub sink: S,
    pub exit: LoopExit,
}

/// Why the RT thread did not start.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RtStartError {
    #[error("the RT thread could not be spawned: {0}")]
    Spawn(String),
    /// The OS setup failed under `realtime = "enforce"`, or the cycle could not be built.
    #[error("{0}")]
    Setup(String),
    #[error("the RT thread did not start within {0:?}")]
    Timeout(Duration),
}

/// Starts the RT thread: a thread named `osif-rt` with the settings' stack, the OS setup
/// ([`setup_current_thread`]) first, then `make` builds the cycle *on that thread* (a HAL that
/// must live on the loop's thread, franka-rs's control handle, is created there), then
/// [`run_loop`] with every state to `sink`. Returns once the thread is running, with what the
/// OS granted; the thread's result is `finish(outcome)` (`None` when the start failed).
pub fn spawn_rt_thread<H, S, F, R, G>(
    make: F,
    mut end: RtEnd,
    mut sink: S,
    config: RtThreadConfig,
    finish: G,
) -> Result<(RtGranted, JoinHandle<Option<R>>), RtStartError>
where
    H: Hal,
    S: StateSink,
    F: FnOnce() -> Result<Cycle<H>, String> + Send + 'static,
    R: Send + 'static,
    G: FnOnce(RtOutcome<H, S>) -> R + Send + 'static,
{
    let (ready_tx, ready_rx) = std::sync::mpsc::channel::<Result<RtGranted, String>>();
    let stack_bytes = config.settings.stack_kib.saturating_mul(1024);
    let join = std::thread::Builder::new()
        .name("osif-rt".into())
        .stack_size(stack_bytes)
        .spawn(move || {
            let fail = |end: &RtEnd, e: String| {
                let _ = ready_tx.send(Err(e));
                end.shared.stopped.store(true, Ordering::Release);
            };
            let granted = match setup_current_thread(&config.settings) {
                Ok(g) => g,
                Err(e) => {
                    fail(&end, e.to_string());
                    return None;
                }
            };
            let mut cycle = match make() {
                Ok(c) => c,
                Err(e) => {
                    fail(&end, e);
                    return None;
                }
            };
            let _ = ready_tx.send(Ok(granted));
            // The loop only borrows what was built above (architecture rule 2).
            let mut publish = |s: &StateV3| sink.publish(s);
            let exit = run_loop(
                &mut cycle,
                &mut end,
                config.pacing,
                config.max_cycles,
                &mut publish,
            );
            Some(finish(RtOutcome {
                cycle,
                end,
                sink,
                exit,
            }))
        })
        .map_err(|e| RtStartError::Spawn(e.to_string()))?;
    match ready_rx.recv_timeout(RT_START_TIMEOUT) {
        Ok(Ok(g)) => Ok((g, join)),
        Ok(Err(e)) => {
            let _ = join.join();
            Err(RtStartError::Setup(e))
        }
        Err(_) => Err(RtStartError::Timeout(RT_START_TIMEOUT)),
    }
}

/// How often the publisher thread looks at the state ring: at 1 kHz that delivers each sample
/// within ~0.2 ms without spinning a core.
pub const PUBLISHER_POLL: Duration = Duration::from_micros(200);

/// The publisher thread's loop (non-RT): drains the RT thread's state ring into `publish` every
/// [`PUBLISHER_POLL`] until the RT side has stopped and the ring is empty.
pub fn drain_states(rx: &mut StateRx, shared: &RtShared, mut publish: impl FnMut(&StateV3)) {
    loop {
        let mut any = false;
        while let Some(s) = rx.read_from_non_rt() {
            any = true;
            publish(&s);
        }
        if !any && shared.stopped.load(Ordering::Acquire) {
            return;
        }
        std::thread::sleep(PUBLISHER_POLL);
    }
}

/// Starts osifd's state publisher thread (`osif-pub`): its own iceoryx2 node
/// (`{node_name}-pub`, ports are `!Send` and live on the thread that uses them) and the state
/// publisher, then [`drain_states`].
pub fn spawn_publisher(
    mut rx: StateRx,
    shared: Arc<RtShared>,
    prefix: String,
    node_name: String,
) -> std::io::Result<JoinHandle<Result<(), IpcError>>> {
    std::thread::Builder::new()
        .name("osif-pub".into())
        .spawn(move || {
            let node = ipc::node(&format!("{node_name}-pub"))?;
            let publisher: StatePublisher = ipc::state_publisher(&node, &prefix)?;
            drain_states(&mut rx, &shared, |s| {
                let _ = ipc::publish_state(&publisher, s);
            });
            Ok(())
        })
}
