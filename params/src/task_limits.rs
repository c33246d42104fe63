//! The accepted task parameters.

use crate::error::{Expected, Field, ParamError, Value};

/// The closed ranges `[min, max]` task parameters and setpoints must lie in, and the defaults
/// inside them: the `[tasks]` table of `osifd.toml`. The controller validates a task with it
/// (`osif_control::task::TaskParams::validate`), and the daemon validates every command and
/// setpoint with osif-msgs' validators and the same value, so a client that validates with
/// the daemon's limits before sending gets the daemon's verdict. [`TaskLimits::DEFAULT`] is
/// the daemon's default config.
///
/// It lives in this crate, below both, because the controller may not depend on the wire
/// crate (iceoryx2) nor the wire crate on the controller (std, nalgebra): one type, no copy.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Deserialize),
    serde(rename_all = "kebab-case", deny_unknown_fields, default)
)]
pub struct TaskLimits {
    /// Impact force limit f_imp_max / f_ref_imp, N. Default [7, 30]: the paper uses 10 or 20 N;
    /// below the switching force plus the handoff margin (6.92 N with the defaults) the limit
    /// cannot be met (the daemon refuses a lower minimum); 30 N stays under the contact-force
    /// abort.
    #[cfg_attr(feature = "serde", serde(deserialize_with = "crate::exact"))]
    pub f_imp_max: [f64; 2],
    /// Force-control reference f_ref, N. Default [6, 60]: the fuzzy switch hands over to force
    /// control at about 5 N (α crosses α_min at 4.92 N with the default tuning), a reference
    /// below that would chatter back into impact mode; 60 N is twice the paper's 30 N.
    #[cfg_attr(feature = "serde", serde(deserialize_with = "crate::exact"))]
    pub f_ref: [f64; 2],
    /// Hold time hold_s, s. Default [0, 60].
    #[cfg_attr(feature = "serde", serde(deserialize_with = "crate::exact"))]
    pub hold_s: [f64; 2],
    /// Travel without contact max_travel_m, m. Default [0.001, 0.5]: more than any approach
    /// from the ready pose to the table needs, well inside the Panda's reach.
    #[cfg_attr(feature = "serde", serde(deserialize_with = "crate::exact"))]
    pub max_travel_m: [f64; 2],
    /// Task timeout timeout_s, s. Default [0.1, 600].
    #[cfg_attr(feature = "serde", serde(deserialize_with = "crate::exact"))]
    pub timeout_s: [f64; 2],
    /// Assemble insertion depth depth_m, m (a probe requires exactly 0). Default [0.0005, 0.2].
    #[cfg_attr(feature = "serde", serde(deserialize_with = "crate::exact"))]
    pub depth_m: [f64; 2],
    /// Default impact-force limit, N (the paper's 10 N). The defaults are what the daemon
    /// reports; a client applies its own for absent flags.
    pub default_f_imp_max: f64,
    /// Default contact-force reference, N (the paper's 30 N; also the force law's initial
    /// reference).
    pub default_f_ref: f64,
    /// Default hold time once the force settled, s.
    pub default_hold_s: f64,
    /// Default travel without contact before giving up, m.
    pub default_max_travel_m: f64,
    /// Default whole-task timeout, s.
    pub default_timeout_s: f64,
    /// Default assembly insertion depth below the task's start, m.
    pub default_depth_m: f64,
}

impl TaskLimits {
    /// The daemon's default limits (see each field).
    pub const DEFAULT: Self = Self {
        f_imp_max: [7.0, 30.0],
        f_ref: [6.0, 60.0],
        hold_s: [0.0, 60.0],
        max_travel_m: [0.001, 0.5],
        timeout_s: [0.1, 600.0],
        depth_m: [0.0005, 0.2],
        default_f_imp_max: 10.0,
        default_f_ref: 30.0,
        default_hold_s: 2.0,
        default_max_travel_m: 0.1,
        default_timeout_s: 60.0,
        default_depth_m: 0.05,
    };

    /// Every range `[min, max]` with `0 <= min <= max`, both finite, each default inside its
    /// range, and a minimum above 0 where a zero would be no task (the impact limit, the
    /// travel, the timeout, the depth). Setup.
    pub fn validate(&self) -> Result<(), ParamError> {
        let ranges = [
            (
                "f_imp_max",
                self.f_imp_max,
                "default_f_imp_max",
                self.default_f_imp_max,
            ),
            ("f_ref", self.f_ref, "default_f_ref", self.default_f_ref),
            ("hold_s", self.hold_s, "default_hold_s", self.default_hold_s),
            (
                "max_travel_m",
                self.max_travel_m,
                "default_max_travel_m",
                self.default_max_travel_m,
            ),
            (
                "timeout_s",
                self.timeout_s,
                "default_timeout_s",
                self.default_timeout_s,
            ),
            (
                "depth_m",
                self.depth_m,
                "default_depth_m",
                self.default_depth_m,
            ),
        ];
        for (name, [lo, hi], default_name, default) in ranges {
            if !(lo.is_finite() && hi.is_finite() && lo >= 0.0 && lo <= hi) {
                return Err(ParamError::Value {
                    field: Field::new(name),
                    value: Value::Range([lo, hi]),
                    expected: Expected::Text("[min, max] with 0 <= min <= max, both finite"),
                });
            }
            if !(default.is_finite() && default >= lo && default <= hi) {
                return Err(ParamError::number(
                    Field::new(default_name),
                    default,
                    Expected::InRangeOf {
                        name,
                        range: [lo, hi],
                    },
                ));
            }
        }
        for (name, [lo, _]) in [
            ("f_imp_max", self.f_imp_max),
            ("max_travel_m", self.max_travel_m),
            ("timeout_s", self.timeout_s),
            ("depth_m", self.depth_m),
        ] {
            if lo <= 0.0 {
                return Err(ParamError::number(
                    Field::new(name),
                    lo,
                    Expected::Text("a minimum > 0"),
                ));
            }
        }
        Ok(())
    }
}

impl Default for TaskLimits {
    /// [`TaskLimits::DEFAULT`].
    fn default() -> Self {
        Self::DEFAULT
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_defaults_are_valid() {
        assert_eq!(TaskLimits::DEFAULT.validate(), Ok(()));
    }

    #[test]
    fn a_default_outside_its_range_is_named() {
        let l = TaskLimits {
            default_f_ref: 70.0,
            ..TaskLimits::DEFAULT
        };
        match l.validate() {
            Err(ParamError::Value {
                field, expected, ..
            }) => {
                assert_eq!(field, Field::new("default_f_ref"));
                assert_eq!(
                    expected,
                    Expected::InRangeOf {
                        name: "f_ref",
                        range: [6.0, 60.0]
                    }
                );
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn a_zero_minimum_travel_is_refused() {
        let l = TaskLimits {
            max_travel_m: [0.0, 0.5],
            ..TaskLimits::DEFAULT
        };
        assert!(matches!(
            l.validate(),
            Err(ParamError::Value { field, .. }) if field.name == "max_travel_m"
        ));
    }
}
