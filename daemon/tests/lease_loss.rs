//! Process faults: the lease holder dies (stops renewing: what the daemon sees of a
//! client killed with SIGKILL; the CLI's own SIGKILL is `cli_end_to_end`) mid-impact and
//! mid-force-hold. osifd (a real process, simulated Panda at real-time speed) expires the
//! lease 250 ms after the last renewal and puts the arm into a compliant hold within 10 cycles
//! (10 ms) of the expiry, and the true contact force never rises more than 10 % (at least
//! 0.5 N, the force estimate's noise) above its value at the expiry.

mod common;

use common::*;
use osif_msgs::*;
use osif_testkit::{Watchdog, unique_prefix};
use std::time::{Duration, Instant};

/// When the client dies.
#[derive(Debug, Clone, Copy)]
enum DiesAt {
    /// The first state with a true contact force (the impact, impact mode).
    Impact,
    /// 0.5 s into the force hold.
    ForceHold,
}

struct Observed {
    /// Cycles from the expiry (lease holder 0) to the robot state Holding.
    hold_after_cycles: u64,
    force_at_expiry: f64,
    peak_after_expiry: f64,
}

fn die_and_watch(prefix: &str, id: u64, dies: DiesAt) -> Observed {
    let mut d = Daemon::start(prefix, "probe-10n", 1.0);
    let mut c = RawClient::connect(prefix, id);
    assert!(c.wait_for_state(Duration::from_secs(30)).is_some());
    assert!(c.simple(CommandKind::AcquireLease).unwrap().accepted);
    let mut params = probe_params(10.0, 30.0);
    params.hold_s = 10.0;
    assert!(c.command(CommandKind::StartProbe, params).unwrap().accepted);
    // Renew every 50 ms until the moment of death.
    let start = Instant::now();
    let mut last_renew = Instant::now();
    let mut hold_since: Option<Instant> = None;
    let mut dead = false;
    while !dead {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "{dies:?} never reached"
        );
        if last_renew.elapsed() >= Duration::from_millis(50) {
            c.simple(CommandKind::RenewLease);
            last_renew = Instant::now();
        }
        c.drain(|s| match dies {
            DiesAt::Impact => dead |= s.f_ext_true_o[2] > 0.0,
            DiesAt::ForceHold => {
                if s.task_phase == TaskPhaseCode::Hold as u32 {
                    hold_since.get_or_insert_with(Instant::now);
                }
            }
        });
        if hold_since.is_some_and(|t| t.elapsed() >= Duration::from_millis(500)) {
            dead = true;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    // Dead: no more renewals. Watch every state for 1.5 s.
    let mut states: Vec<StateV3> = Vec::new();
    let watch = Instant::now();
    while watch.elapsed() < Duration::from_millis(1500) {
        c.drain(|s| states.push(*s));
        std::thread::sleep(Duration::from_millis(2));
    }
    assert_eq!(d.terminate(), Some(0));
    let expiry = states
        .iter()
        .position(|s| s.lease_holder_id == 0)
        .unwrap_or_else(|| panic!("{dies:?}: the lease never expired"));
    let hold = states[expiry..]
        .iter()
        .position(|s| s.robot_state == RobotStateCode::Holding as u32)
        .map(|i| i + expiry)
        .unwrap_or_else(|| panic!("{dies:?}: no hold after the expiry"));
    // The expiry is seen as a transition (a sample with the lease just before it), and no
    // sample is missing between it and the hold (the subscriber keeps 64 ms).
    assert!(
        expiry > 0,
        "{dies:?}: the lease had expired before the client died"
    );
    let gaps = states[expiry - 1..=hold]
        .windows(2)
        .filter(|w| w[1].cycles != w[0].cycles + 1)
        .count();
    assert_eq!(gaps, 0, "{dies:?}: state samples lost around the expiry");
    Observed {
        hold_after_cycles: states[hold].cycles - states[expiry].cycles,
        force_at_expiry: states[expiry].f_ext_true_o[2],
        peak_after_expiry: states[expiry..]
            .iter()
            .map(|s| s.f_ext_true_o[2])
            .fold(0.0, f64::max),
    }
}

#[test]
fn a_dead_lease_holder_leaves_the_arm_in_a_safe_hold_within_10_ms() {
    let _w = Watchdog::arm(
        "a_dead_lease_holder_leaves_the_arm_in_a_safe_hold_within_10_ms",
        Duration::from_secs(240),
    );
    for (i, dies) in [DiesAt::Impact, DiesAt::ForceHold].into_iter().enumerate() {
        let prefix = unique_prefix(&format!("lease-loss-{i}"));
        let o = die_and_watch(&prefix, 61 + i as u64, dies);
        eprintln!(
            "{dies:?}: hold {} cycles after the expiry; true force {:.2} N at the expiry, peak after {:.2} N",
            o.hold_after_cycles, o.force_at_expiry, o.peak_after_expiry
        );
        assert!(
            o.hold_after_cycles <= 10,
            "{dies:?}: hold {} cycles after the lease expired",
            o.hold_after_cycles
        );
        let bound = o.force_at_expiry + (0.1 * o.force_at_expiry).max(0.5);
        assert!(
            o.peak_after_expiry <= bound,
            "{dies:?}: the force rose to {:.2} N after the expiry (at the expiry {:.2} N)",
            o.peak_after_expiry,
            o.force_at_expiry
        );
    }
}
