//! The semantic pass: the control crate's own validators (their [`ParamError`] names the field,
//! [`key`] turns it into the TOML key), the design backstop, the daemon's own tables, and the
//! rules that span tables (the task forces against the switching force and the guard's abort,
//! the lockstep clock against the HAL, the event rate against the period).

use super::spans::Ctx;
use super::{ClockKind, ConfigError, DaemonConfig, HalKind};
use osif_control::controller::{Blame, ControllerConfigError, SWITCHING_FORCE_INPUTS};
use osif_control::param::{Expected, Field, ParamError};
use osif_control::safety::Guard;
use std::error::Error as _;
use std::fmt;

/// Limits of the daemon's own integer keys (documented on the fields).
const PERIOD_US: (u32, u32) = (100, 10_000);
const STACK_KIB: (usize, usize) = (256, 1 << 20);
const LEASE_MS: (u32, u32) = (10, 10_000);
/// `CPU_SETSIZE`.
const MAX_CPU: usize = 1024;

/// The config key of a control-crate field under `root` (`controller`, `safety`, `tasks`):
/// the Rust names in kebab case, as serde's `rename_all = "kebab-case"` spells the keys.
fn key(root: &str, f: &Field) -> String {
    let mut k = root.to_owned();
    for part in [f.table, f.name] {
        if !part.is_empty() {
            k.push('.');
            k.push_str(&part.replace('_', "-"));
        }
    }
    if let Some(i) = f.index {
        k.push_str(&format!("[{i}]"));
    }
    k
}

/// The first of `fields` the file sets, as its key.
fn first_present(cx: &Ctx<'_>, fields: &[Field]) -> Option<String> {
    fields
        .iter()
        .map(|f| key("controller", f))
        .find(|k| cx.present(k))
}

impl Ctx<'_> {
    /// A control-crate check's refusal, at its key under `root`.
    fn param(&self, root: &str, e: ParamError) -> ConfigError {
        match e {
            ParamError::Value {
                field,
                value,
                expected,
            } => {
                let expected = match expected {
                    // The range is another key of the table: say which, in full.
                    Expected::InRangeOf {
                        name,
                        range: [lo, hi],
                    } => {
                        let range = Field { name, ..field };
                        format!("a number within {} = [{lo}, {hi}]", key(root, &range))
                    }
                    other => other.to_string(),
                };
                self.invalid(&key(root, &field), value, expected)
            }
            ParamError::Order {
                lo,
                lo_value,
                hi,
                hi_value,
                strict,
            } => {
                // Blames the upper key of a violated order, unless only the lower one is set.
                let (lo_key, hi_key) = (key(root, &lo), key(root, &hi));
                let short = |f: &Field| f.name.replace('_', "-");
                let (op, op_rev) = if strict { (">", "<") } else { (">=", "<=") };
                if self.present(&lo_key) && !self.present(&hi_key) {
                    let expected = format!("a finite number {op_rev} {} = {hi_value}", short(&hi));
                    self.invalid(&lo_key, lo_value, expected)
                } else {
                    let expected = format!("a finite number {op} {} = {lo_value}", short(&lo));
                    self.invalid(&hi_key, hi_value, expected)
                }
            }
        }
    }

    /// A block's refusal of a configuration whose keys passed: blamed on the first input the
    /// file sets, else on the table; it says what the block said.
    fn design(&self, e: &ControllerConfigError) -> ConfigError {
        let key = match e.blame() {
            Blame::Inputs(inputs, table) => first_present(self, inputs)
                .unwrap_or_else(|| key("controller", &Field::new("").in_table(table))),
            Blame::Field(f) => key("controller", &f),
        };
        // The block's own error, without the controller's prefix for it.
        let what = e.source().map_or_else(|| e.to_string(), |s| s.to_string());
        let value = self.value_text(&key);
        self.invalid(
            &key,
            value,
            format!("a value the controller accepts ({what})"),
        )
    }

    fn non_negative(&self, key: &str, v: f64) -> Result<(), ConfigError> {
        if v.is_finite() && v >= 0.0 {
            Ok(())
        } else {
            Err(self.invalid(key, v, "a finite number >= 0"))
        }
    }

    fn range(&self, key: &str, v: f64, lo: f64, hi: f64) -> Result<(), ConfigError> {
        if v.is_finite() && v >= lo && v <= hi {
            Ok(())
        } else {
            Err(self.invalid(key, v, format!("a number in [{lo}, {hi}]")))
        }
    }

    fn int<T: PartialOrd + fmt::Display>(
        &self,
        key: &str,
        v: T,
        lo: T,
        hi: T,
    ) -> Result<(), ConfigError> {
        if v >= lo && v <= hi {
            Ok(())
        } else {
            Err(self.invalid(key, &v, format!("an integer in [{lo}, {hi}]")))
        }
    }
}

impl DaemonConfig {
    /// The semantic pass, in the order its errors take precedence.
    pub(super) fn check(&self, cx: &Ctx<'_>) -> Result<(), ConfigError> {
        self.check_rt(cx)?;
        self.check_hal(cx)?;
        let controller = self.controller_config();
        controller
            .validate()
            .map_err(|e| cx.param("controller", e))?;
        self.check_safety(cx)?;
        self.tasks.validate().map_err(|e| cx.param("tasks", e))?;
        self.check_motion(cx)?;
        let f_switch = controller.check_design().map_err(|e| cx.design(&e))?;
        self.check_task_forces(cx, f_switch)?;
        self.check_service(cx)?;
        Ok(())
    }

    fn check_rt(&self, cx: &Ctx<'_>) -> Result<(), ConfigError> {
        let rt = &self.rt;
        if let Some(cpu) = rt.cpu {
            cx.int("rt.cpu", cpu, 0, MAX_CPU - 1)?;
        }
        cx.int("rt.priority", rt.priority, 1, 99)?;
        cx.int("rt.service-priority", rt.service_priority, 0, 98)?;
        cx.int("rt.stack-kib", rt.stack_kib, STACK_KIB.0, STACK_KIB.1)?;
        cx.int("rt.period-us", rt.period_us, PERIOD_US.0, PERIOD_US.1)?;
        cx.int("rt.max-missed-run", rt.max_missed_run, 1, u32::MAX)?;
        let period_ns = u64::from(rt.period_us) * 1000;
        if !(1..period_ns).contains(&rt.timer_slack_ns) {
            return Err(cx.invalid(
                "rt.timer-slack-ns",
                rt.timer_slack_ns,
                format!("an integer in [1, {period_ns}) ns (below the period)"),
            ));
        }
        // Not tied to the period: a shorter period must not make the default margin an error;
        // the loop uses at most half the period.
        cx.int("rt.spin-us", rt.spin_us, 0, 1000)?;
        if let Some(v) = rt.cpu_dma_latency_us {
            cx.int("rt.cpu-dma-latency-us", v, 0, 1_000_000)?;
        }
        if rt.clock == ClockKind::Lockstep && self.hal.kind != HalKind::Sim {
            return Err(cx.invalid(
                "rt.clock",
                "\"lockstep\"",
                "\"auto\" or \"nanosleep\": lockstep (simulated time) needs hal.kind = \"sim\"",
            ));
        }
        Ok(())
    }

    fn check_hal(&self, cx: &Ctx<'_>) -> Result<(), ConfigError> {
        let hal = &self.hal;
        match hal.kind {
            HalKind::Sim => {
                if hal.scenario.as_os_str().is_empty() {
                    return Err(cx.invalid(
                        "hal.scenario",
                        "\"\"",
                        "a scenario file or a built-in scenario name, e.g. \"probe-10n\" \
                         (hal.kind = \"sim\")",
                    ));
                }
            }
            HalKind::Franka => {
                let host = hal.franka.host.trim();
                if host.is_empty() || host.chars().any(|c| c.is_whitespace() || c.is_control()) {
                    return Err(cx.invalid(
                        "hal.franka.host",
                        format!("{:?}", hal.franka.host),
                        "the robot's host name or IP address (required for hal.kind = \"franka\")",
                    ));
                }
                let f = &hal.franka;
                if !["auto", "5", "10"].contains(&f.fci_version.as_str()) {
                    return Err(cx.invalid(
                        "hal.franka.fci-version",
                        format!("{:?}", f.fci_version),
                        "\"auto\", \"5\" or \"10\"",
                    ));
                }
                if f.model.trim().is_empty() {
                    return Err(cx.invalid(
                        "hal.franka.model",
                        "\"\"",
                        "\"robot\" or the path of a URDF file",
                    ));
                }
                for (i, v) in f.tcp_offset.iter().enumerate() {
                    cx.range(&format!("hal.franka.tcp-offset[{i}]"), *v, -1.0, 1.0)?;
                }
                let set = [
                    f.lower_torque_thresholds.is_some(),
                    f.upper_torque_thresholds.is_some(),
                    f.lower_force_thresholds.is_some(),
                    f.upper_force_thresholds.is_some(),
                ];
                if set.iter().any(|&b| b) && !set.iter().all(|&b| b) {
                    return Err(cx.invalid(
                        "hal.franka.lower-torque-thresholds",
                        "(some thresholds set)",
                        "all four threshold keys (lower/upper torque and force) or none",
                    ));
                }
                let pairs: [(&str, &[f64], &[f64]); 2] = [
                    (
                        "torque",
                        f.lower_torque_thresholds
                            .as_ref()
                            .map_or(&[][..], |a| &a[..]),
                        f.upper_torque_thresholds
                            .as_ref()
                            .map_or(&[][..], |a| &a[..]),
                    ),
                    (
                        "force",
                        f.lower_force_thresholds
                            .as_ref()
                            .map_or(&[][..], |a| &a[..]),
                        f.upper_force_thresholds
                            .as_ref()
                            .map_or(&[][..], |a| &a[..]),
                    ),
                ];
                for (what, lo, up) in pairs {
                    for (i, (l, u)) in lo.iter().zip(up.iter()).enumerate() {
                        let key = format!("hal.franka.lower-{what}-thresholds[{i}]");
                        cx.non_negative(&key, *l)?;
                        if !(u.is_finite() && u >= l) {
                            return Err(cx.invalid(
                                &format!("hal.franka.upper-{what}-thresholds[{i}]"),
                                u,
                                format!("a finite value >= the lower threshold {l}"),
                            ));
                        }
                    }
                }
                cx.range("hal.franka.load-mass", f.load_mass, 0.0, 10.0)?;
                for (i, v) in f.load_com.iter().enumerate() {
                    cx.range(&format!("hal.franka.load-com[{i}]"), *v, -1.0, 1.0)?;
                }
                for (i, v) in f.load_inertia.iter().enumerate() {
                    if !v.is_finite() {
                        return Err(cx.invalid(
                            &format!("hal.franka.load-inertia[{i}]"),
                            v,
                            "a finite number",
                        ));
                    }
                }
            }
        }
        Ok(())
    }

    /// `[motion]`: its own ranges (the Panda's ceilings), and its speeds below the guard's
    /// TCP speed limit (a move at the guard's limit trips it).
    fn check_motion(&self, cx: &Ctx<'_>) -> Result<(), ConfigError> {
        self.motion.validate().map_err(|e| cx.param("motion", e))?;
        let cap = self.safety.tcp_speed_max;
        for (key, v) in [
            ("motion.linear-velocity", self.motion.linear_velocity),
            ("motion.max-tcp-speed-m-s", self.motion.max_tcp_speed_m_s),
        ] {
            if v >= cap {
                return Err(cx.invalid(
                    key,
                    v,
                    format!("a speed below safety.tcp-speed-max ({cap} m/s)"),
                ));
            }
        }
        Ok(())
    }

    fn check_safety(&self, cx: &Ctx<'_>) -> Result<(), ConfigError> {
        self.safety.validate().map_err(|e| cx.param("safety", e))?;
        // What is left for the guard is the margin against the Panda's joint ranges.
        Guard::new(self.safety_limits()).map_err(|e| {
            cx.invalid(
                "safety.q-margin",
                self.safety.q_margin,
                format!("limits the guard accepts: {e}"),
            )
        })?;
        Ok(())
    }

    /// The force ranges against the switching force and the abort limit.
    fn check_task_forces(&self, cx: &Ctx<'_>, f_switch: f64) -> Result<(), ConfigError> {
        let t = &self.tasks;
        let abort = self.safety.force_abort_n;
        if t.f_ref[0] <= f_switch {
            // Blame a key of the file: the range, else what moved the switching force.
            let moved = first_present(cx, &SWITCHING_FORCE_INPUTS);
            return Err(match moved {
                Some(key) if !cx.present("tasks.f-ref") => cx.invalid(
                    &key,
                    cx.value_text(&key),
                    format!(
                        "a value whose switching force ({f_switch:.4} N) is below the minimum \
                         of tasks.f-ref = {} N",
                        t.f_ref[0]
                    ),
                ),
                _ => cx.invalid(
                    "tasks.f-ref",
                    format!("[{}, {}]", t.f_ref[0], t.f_ref[1]),
                    format!(
                        "a minimum above the switching force {f_switch:.4} N (else force mode \
                         is never entered)"
                    ),
                ),
            });
        }
        // The impact limit must leave room for the switch (a decision, issue 16): force mode
        // is entered when the estimate reaches the switching force, and the impact law's
        // blocked push (Bumpless) presses up to the switching force plus the handoff margin to
        // get there, so a smaller limit cannot be met. Refused here rather than lowering the
        // switching thresholds with the limit: those are the fuzzy tuning's, and below ~5 N
        // the estimate's noise (0.35 N RMS) makes the switch unreliable.
        let bumpless = self.controller.force.handoff == osif_control::osif::Handoff::Bumpless;
        let need = f_switch
            + if bumpless {
                self.controller.force.handoff_margin_n
            } else {
                0.0
            };
        if t.f_imp_max[0] < need {
            return Err(cx.invalid(
                "tasks.f-imp-max",
                format!("[{}, {}]", t.f_imp_max[0], t.f_imp_max[1]),
                format!(
                    "a minimum >= {need:.2} N: the switching force {f_switch:.2} N{} (a smaller \
                     limit cannot be met)",
                    if bumpless {
                        " plus controller.force.handoff-margin-n, the blocked push that reaches it"
                    } else {
                        ""
                    }
                ),
            ));
        }
        for (k, hi) in [("f-ref", t.f_ref[1]), ("f-imp-max", t.f_imp_max[1])] {
            if hi > abort {
                let key = format!("tasks.{k}");
                if !cx.present(&key) && cx.present("safety.force-abort-n") {
                    return Err(cx.invalid(
                        "safety.force-abort-n",
                        abort,
                        format!("a limit >= the maximum of {key} = {hi} N"),
                    ));
                }
                return Err(cx.invalid(
                    &key,
                    format!("[.., {hi}]"),
                    format!("a maximum <= safety.force-abort-n = {abort} N"),
                ));
            }
        }
        Ok(())
    }

    fn check_service(&self, cx: &Ctx<'_>) -> Result<(), ConfigError> {
        cx.int(
            "lease.timeout-ms",
            self.lease.timeout_ms,
            LEASE_MS.0,
            LEASE_MS.1,
        )?;
        let rate = 1_000_000 / self.rt.period_us.max(1);
        cx.int("ipc.state-event-hz", self.ipc.state_event_hz, 1, rate)?;
        let name = &self.ipc.node_name;
        let max = iceoryx2::prelude::NodeName::max_len();
        let printable = name.chars().all(|c| c.is_ascii_graphic());
        if name.is_empty()
            || name.len() > max
            || !printable
            || iceoryx2::prelude::NodeName::new(name).is_err()
        {
            return Err(cx.invalid(
                "ipc.node-name",
                format!("{name:?}"),
                format!("a non-empty name of printable ASCII, at most {max} bytes"),
            ));
        }
        Ok(())
    }
}
