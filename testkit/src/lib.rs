//! # osif-testkit: what osif's tests share (dev only, never a dependency of a shipped crate)
//!
//! * [`watchdog`]: [`Watchdog::arm`] aborts a hung test process, naming the test, after killing
//!   the child processes registered with [`watchdog::kill_on_abort`].
//! * [`unique_prefix`]: an iceoryx2 service prefix no other test or process uses.
//! * [`paths`]: the repository, the shipped model, configuration and scenarios.
//! * [`alloc`]: a counting global allocator (architecture rule 10: no allocation on the RT path).
//! * [`closed_loop`]: the daemon's cycle (`osif_rt::Cycle`) in-process and in lockstep on the
//!   simulated Panda, stepped one cycle at a time, with the simulator's ground truth.
//! * [`franka_sim`]: a franka-sim server on 127.0.0.1 for the Franka HAL's end-to-end tests.
//! * [`conformance`]: the HAL conformance suite (rule 8), written once for every `Hal`.
//! * [`states`]: state streams with a known shape (a synthetic probe).
//!
//! Test code: it panics on a failed expectation, as a test should.

pub mod alloc;
pub mod closed_loop;
pub mod conformance;
pub mod franka_sim;
pub mod paths;
pub mod states;
pub mod watchdog;

pub use watchdog::Watchdog;

use std::sync::atomic::{AtomicU64, Ordering};

static PREFIXES: AtomicU64 = AtomicU64::new(0);

/// An iceoryx2 service prefix unique to this process, `test` and call:
/// `osif-test/<pid>/<test>/<n>/`. Tests running at the same time, in this process or another,
/// never share a service.
pub fn unique_prefix(test: &str) -> String {
    format!(
        "osif-test/{}/{test}/{}/",
        std::process::id(),
        PREFIXES.fetch_add(1, Ordering::Relaxed)
    )
}

#[cfg(test)]
mod tests {
    #[test]
    fn every_prefix_is_unique_and_names_its_test() {
        let (a, b) = (super::unique_prefix("probe"), super::unique_prefix("probe"));
        assert_ne!(a, b);
        assert!(a.contains("/probe/") && a.ends_with('/'), "{a}");
        assert!(a.contains(&std::process::id().to_string()));
    }
}
