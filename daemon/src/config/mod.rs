//! The daemon's typed configuration: one TOML file (`config/osifd.toml` is the reference, every
//! key with its default), loaded and validated before the RT thread starts (architecture rule 7).
//!
//! * Keys are kebab-case; every table refuses unknown keys; every key is optional and defaults
//!   to the spec's parameters (§2-§7). The controller's tables (`[controller]` and its
//!   sub-tables), `[safety]` and `[tasks]` are the control crate's own parameter types
//!   ([`ControllerConfig`], [`SafetyLimits`], `TaskLimits`): their keys, defaults and range
//!   checks are defined there, once. The RT thread, the HAL, the lease, the services and
//!   logging are the daemon's own tables ([`schema`]). [`DaemonConfig::default`] is what an
//!   empty file gives.
//! * Loading has two stages. Parsing (TOML syntax, unknown keys, wrong types, wrong array
//!   lengths) gives [`ConfigError::Syntax`] or [`ConfigError::Schema`]; then a semantic pass
//!   (`validate.rs`) runs the control crate's validators and the cross-key rules, giving
//!   [`ConfigError::Invalid`]. Every error names the file, the key path (`controller.joint.kp`,
//!   an array entry `controller.joint.kp[3]`) and, where the key is in the file, its line
//!   (`spans.rs`).
//! * Values the control crate needs twice come from one key, filled in by
//!   [`ControllerConfig::resolved`] and [`SafetyLimits::resolved`] (see
//!   [`DaemonConfig::controller_config`]): every block's `dt` is `rt.period-us`; the impact and
//!   force laws' M is `controller.impedance.mass-t`; the impact design's damping is
//!   `controller.adapt.d-min`; the EKF's PID gains are `controller.joint.kp/kd/ki`; the PID's
//!   torque saturation is `safety.tau-max`; the force law's initial reference is
//!   `tasks.default-f-ref`; the guard's deadline run is `rt.max-missed-run`.
//! * `hal.scenario` is a scenario file (a relative path is relative to the daemon's working
//!   directory) or the name of a built-in one (`probe-10n`, `osif builtin list`): an existing
//!   file first ([`osif_sim::builtin`]).
//! * [`REFERENCE_TOML`], the reference file, is built into osifd (`osifd --print-config`).
//! * No environment variable changes any of it.

pub mod schema;
mod spans;
mod validate;

pub use schema::{
    ClockKind, DaemonConfig, FrankaConfig, HalConfig, HalKind, IpcConfig, LeaseConfig, LogConfig,
    LogLevel, RealtimePolicy, RtConfig,
};

use osif_control::controller::ControllerConfig;
use osif_control::safety::SafetyLimits;
use spans::{Ctx, key_at, line_col};
use std::path::Path;
use toml::de::DeTable;

/// The reference configuration, `config/osifd.toml`, as built into the binaries: every key with
/// its default and a doc line (`osifd --print-config`, `osif builtin show osifd.toml`). It
/// parses to [`DaemonConfig::default`].
pub const REFERENCE_TOML: &str = include_str!("../../../config/osifd.toml");

/// Why a configuration was refused. Every variant names the file (`origin`); the key path is
/// dotted kebab-case (`controller.joint.kp`, an array entry `controller.joint.kp[3]`); lines
/// and columns are 1-based.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{file}: cannot read the configuration: {source}")]
    Io {
        file: String,
        #[source]
        source: std::io::Error,
    },
    /// The text is not TOML.
    #[error("{file}{}: not valid TOML: {message}", at(*.line, *.column))]
    Syntax {
        file: String,
        line: Option<usize>,
        column: Option<usize>,
        message: String,
    },
    /// The TOML is valid but does not fit the schema: an unknown key, a value of the wrong
    /// type (a string for a number, a float for an integer), an array of the wrong length or
    /// an unknown enum value. `message` says what was expected.
    #[error("{file}{}: {}{message}", at(*.line, *.column), key_prefix(.key.as_deref()))]
    Schema {
        file: String,
        key: Option<String>,
        line: Option<usize>,
        column: Option<usize>,
        message: String,
    },
    /// A value parsed but is out of range or inconsistent with another key.
    #[error("{file}{}: `{key}` = {value}: expected {expected}", at(*.line, None))]
    Invalid {
        file: String,
        key: String,
        line: Option<usize>,
        value: String,
        expected: String,
    },
}

fn at(line: Option<usize>, column: Option<usize>) -> String {
    match (line, column) {
        (Some(l), Some(c)) => format!(":{l}:{c}"),
        (Some(l), None) => format!(":{l}"),
        _ => String::new(),
    }
}

fn key_prefix(key: Option<&str>) -> String {
    key.map(|k| format!("`{k}`: ")).unwrap_or_default()
}

impl ConfigError {
    /// The file (or origin) the error is about.
    pub fn file(&self) -> &str {
        match self {
            Self::Io { file, .. }
            | Self::Syntax { file, .. }
            | Self::Schema { file, .. }
            | Self::Invalid { file, .. } => file,
        }
    }

    /// The dotted key path, where known.
    pub fn key(&self) -> Option<&str> {
        match self {
            Self::Schema { key, .. } => key.as_deref(),
            Self::Invalid { key, .. } => Some(key),
            Self::Io { .. } | Self::Syntax { .. } => None,
        }
    }

    /// The 1-based line, where known.
    pub fn line(&self) -> Option<usize> {
        match self {
            Self::Syntax { line, .. } | Self::Schema { line, .. } | Self::Invalid { line, .. } => {
                *line
            }
            Self::Io { .. } => None,
        }
    }
}

impl DaemonConfig {
    /// Reads, parses and validates a file (setup).
    pub fn from_file(path: impl AsRef<Path>) -> Result<Self, ConfigError> {
        let path = path.as_ref();
        let origin = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
            file: origin.clone(),
            source,
        })?;
        Self::from_toml_str(&text, &origin)
    }

    /// Parses and validates TOML text; `origin` names it in errors (a file name).
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, ConfigError> {
        let doc = match DeTable::parse(text) {
            Ok(doc) => doc,
            Err(e) => {
                let (line, column) = e.span().map(|s| line_col(text, s.start)).unzip();
                return Err(ConfigError::Syntax {
                    file: origin.to_owned(),
                    line,
                    column,
                    message: e.message().trim().to_owned(),
                });
            }
        };
        let cfg: Self = toml::from_str(text).map_err(|e| {
            let span = e.span();
            let (line, column) = span.clone().map(|s| line_col(text, s.start)).unzip();
            let key = span.and_then(|s| key_at(doc.get_ref(), &s));
            ConfigError::Schema {
                file: origin.to_owned(),
                key,
                line,
                column,
                message: e.message().trim().to_owned(),
            }
        })?;
        let ctx = Ctx {
            origin,
            text,
            doc: Some(doc.get_ref()),
        };
        cfg.check(&ctx)?;
        Ok(cfg)
    }

    /// Runs the semantic validation on a configuration built in code (`from_toml_str` and
    /// `from_file` already did).
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.check(&Ctx {
            origin: "<config>",
            text: "",
            doc: None,
        })
    }

    // ---- the configurations the blocks run --------------------------------------------

    /// `[motion]` with the speed guard's surface and margin filled in from `[controller.impact]`
    /// (`k-e-max`, `impact-margin`).
    pub fn motion_config(&self) -> osif_control::motion::MotionConfig {
        osif_control::motion::MotionConfig {
            guard_k_e_max: self.controller.impact.k_e_max,
            guard_margin: self.controller.impact.impact_margin,
            ..self.motion
        }
    }

    /// The controller's configuration: `[controller]` with every value that comes from another
    /// table filled in ([`ControllerConfig::resolved`]: the period, `safety.tau-max`,
    /// `tasks.default-f-ref`). Equal to `ControllerConfig::default()` for the default file.
    pub fn controller_config(&self) -> ControllerConfig {
        self.controller.resolved(
            self.rt.period(),
            &self.safety.tau_max,
            self.tasks.default_f_ref,
        )
    }

    /// The safety guard's limits: `[safety]` with the period and `rt.max-missed-run`
    /// ([`SafetyLimits::resolved`]; joint position limits: the Panda's).
    pub fn safety_limits(&self) -> SafetyLimits {
        self.safety
            .resolved(self.rt.period(), self.rt.max_missed_run)
    }
}
