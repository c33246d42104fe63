//! Impedance adaptation from the switching variable α (Sec. VIII, eqs. 52-53, corrected) and the
//! impact/force mode selection (eq. 20) with the hysteresis of spec §4 rule 2.
//!
//! Corrected eqs. (52)-(53): with `s = clamp((α - α_min)/(α_max - α_min), 0, 1)`,
//! `K_t = K_min + s (K_max - K_min)` and `D_t = D_min + s (D_max - D_min)`. The paper prints
//! `K_max +` in the middle branch of (52) (a jump at α_min) and `α_min` as the upper bound of the
//! middle branch of both laws.

// Runs on the RT thread: no heap types, allocating conversions or formatting (clippy.toml).
#![deny(
    clippy::disallowed_types,
    clippy::disallowed_methods,
    clippy::disallowed_macros
)]

use crate::param::{Field, ParamError, non_negative, ordered, positive, strictly_ordered, within};
use serde::Deserialize;
use std::fmt;

/// The controller acting on the task axis (eq. 20).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Mode {
    /// Optimal impact control (Sec. VI): `α <= α_min`.
    Impact,
    /// Optimal force control (Sec. VII): `α > α_min`.
    Force,
}

impl Mode {
    /// The lowercase name used by the golden file (`"impact"`, `"force"`).
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Impact => "impact",
            Self::Force => "force",
        }
    }
}

impl fmt::Display for Mode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Parameters of eqs. (20), (52), (53), the config's `[controller.adapt]` (spec §7 defaults).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct AdaptParams {
    /// α_min: force mode above it (eq. 20).
    pub alpha_min: f64,
    /// α_max: full stiffness and damping above it.
    pub alpha_max: f64,
    /// Task-axis stiffness in impact mode K_min, N/m.
    pub k_min: f64,
    /// Stiffness in full contact K_max (x, y always), N/m.
    pub k_max: f64,
    /// Damping D_min, N s/m (also the impact design's D, spec §4 rule 5).
    pub d_min: f64,
    /// Damping in full contact D_max (x, y always), N s/m.
    pub d_max: f64,
}

impl Default for AdaptParams {
    fn default() -> Self {
        Self {
            alpha_min: 0.3,
            alpha_max: 0.8,
            k_min: 0.0,
            k_max: 2000.0,
            d_min: 200.0,
            d_max: 2000.0,
        }
    }
}

/// Why a mode switch was refused (its parameters are [`AdaptParams::validate`]'s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AdaptError {
    /// α_min is NaN or infinite.
    NonFinite(&'static str),
    /// The hysteresis is negative or not finite.
    BadHysteresis(f64),
}

impl fmt::Display for AdaptError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::NonFinite(p) => write!(f, "NonFinite: parameter `{p}` is not finite"),
            Self::BadHysteresis(h) => {
                write!(f, "BadHysteresis: {h} must be finite and >= 0")
            }
        }
    }
}

impl std::error::Error for AdaptError {}

/// The impedance on the task axis for one α.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Impedance {
    pub mode: Mode,
    /// `s = clamp((α - α_min)/(α_max - α_min), 0, 1)`.
    pub s: f64,
    /// N/m, eq. (52) corrected.
    pub k_t: f64,
    /// N s/m, eq. (53) corrected.
    pub d_t: f64,
}

impl AdaptParams {
    /// `0 <= α_min < α_max <= 1`, `0 <= K_min <= K_max`, `0 < D_min <= D_max` (setup).
    pub fn validate(&self) -> Result<(), ParamError> {
        let f = Field::new;
        within(f("alpha_min"), self.alpha_min, 0.0, 1.0)?;
        within(f("alpha_max"), self.alpha_max, 0.0, 1.0)?;
        strictly_ordered(
            (f("alpha_min"), self.alpha_min),
            (f("alpha_max"), self.alpha_max),
        )?;
        non_negative(f("k_min"), self.k_min)?;
        non_negative(f("k_max"), self.k_max)?;
        ordered((f("k_min"), self.k_min), (f("k_max"), self.k_max))?;
        positive(f("d_min"), self.d_min)?;
        positive(f("d_max"), self.d_max)?;
        ordered((f("d_min"), self.d_min), (f("d_max"), self.d_max))
    }

    /// Eq. (20): impact control if `α <= α_min`, force control otherwise. A NaN α selects
    /// impact control (the conservative mode: K_t = K_min). RT-safe.
    pub fn mode(&self, alpha: f64) -> Mode {
        if alpha > self.alpha_min {
            Mode::Force
        } else {
            Mode::Impact
        }
    }

    /// `s = clamp((α - α_min)/(α_max - α_min), 0, 1)`; NaN α gives 0. RT-safe.
    pub fn blend(&self, alpha: f64) -> f64 {
        let s = (alpha - self.alpha_min) / (self.alpha_max - self.alpha_min);
        if s.is_nan() { 0.0 } else { s.clamp(0.0, 1.0) }
    }

    /// Eqs. (52)-(53) corrected and eq. (20), without hysteresis. RT-safe.
    pub fn impedance(&self, alpha: f64) -> Impedance {
        let s = self.blend(alpha);
        Impedance {
            mode: self.mode(alpha),
            s,
            // Eq. (52) corrected: K_min + s (K_max - K_min) (the paper prints K_max +).
            k_t: self.k_min + s * (self.k_max - self.k_min),
            // Eq. (53) corrected.
            d_t: self.d_min + s * (self.d_max - self.d_min),
        }
    }
}

/// Eq. (20) with hysteresis (spec §4 rule 2): force mode is entered when `α > α_min` and left
/// only when `α <= α_min - hysteresis`. Small state, no allocation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModeSwitch {
    alpha_min: f64,
    hysteresis: f64,
    mode: Mode,
}

impl ModeSwitch {
    /// The spec's hysteresis on α_min for leaving force mode.
    pub const DEFAULT_HYSTERESIS: f64 = 0.02;

    /// Starts in impact mode (task start).
    pub fn new(alpha_min: f64, hysteresis: f64) -> Result<Self, AdaptError> {
        if !alpha_min.is_finite() {
            return Err(AdaptError::NonFinite("alpha_min"));
        }
        if !(hysteresis.is_finite() && hysteresis >= 0.0) {
            return Err(AdaptError::BadHysteresis(hysteresis));
        }
        Ok(Self {
            alpha_min,
            hysteresis,
            mode: Mode::Impact,
        })
    }

    /// Back to impact mode (task start).
    pub fn reset(&mut self) {
        self.mode = Mode::Impact;
    }

    /// The current mode.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// Updates and returns the mode for this cycle's α. A NaN α keeps the current mode (the
    /// caller faults on a NaN input; holding avoids a spurious switch). RT-safe.
    pub fn update(&mut self, alpha: f64) -> Mode {
        if alpha.is_nan() {
            return self.mode;
        }
        self.mode = match self.mode {
            Mode::Impact if alpha > self.alpha_min => Mode::Force,
            Mode::Force if alpha <= self.alpha_min - self.hysteresis => Mode::Impact,
            m => m,
        };
        self.mode
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn the_paper_defaults_give_the_golden_chain() {
        let p = AdaptParams::default();
        let i = p.impedance(0.4);
        assert_eq!(i.mode, Mode::Force);
        assert!((i.k_t - 400.0).abs() < 1e-9 && (i.d_t - 560.0).abs() < 1e-9);
        assert_eq!(p.impedance(0.3).mode, Mode::Impact);
        assert_eq!(p.impedance(0.9).k_t, 2000.0);
    }

    #[test]
    fn hysteresis_keeps_force_mode_until_alpha_falls_past_the_band() {
        let mut m = ModeSwitch::new(0.3, ModeSwitch::DEFAULT_HYSTERESIS).unwrap();
        assert_eq!(m.update(0.31), Mode::Force);
        assert_eq!(m.update(0.29), Mode::Force);
        assert_eq!(m.update(0.279), Mode::Impact);
        assert_eq!(m.update(0.3), Mode::Impact);
    }
}
