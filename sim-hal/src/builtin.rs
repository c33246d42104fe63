//! The shipped scenarios (`config/scenarios/*.toml`) built into the binary, and how a scenario
//! argument (`osifd --scenario X`, `hal.scenario = X`, `osif experiment --scenario X`) is found:
//! an existing file first, else a built-in name (`probe-10n` or `probe-10n.toml`), else an
//! error naming both. Installed binaries (`cargo install`, the Debian package) so need no
//! checkout beside them.

use crate::scenario::{Scenario, ScenarioError};
use std::path::{Path, PathBuf};

/// The built-in scenarios: (name, text), the files of `config/scenarios` by stem, sorted.
pub const SCENARIOS: [(&str, &str); 7] = [
    (
        "assemble-aligned",
        include_str!("../../config/scenarios/assemble-aligned.toml"),
    ),
    (
        "assemble-precollision",
        include_str!("../../config/scenarios/assemble-precollision.toml"),
    ),
    ("free", include_str!("../../config/scenarios/free.toml")),
    (
        "probe-10n",
        include_str!("../../config/scenarios/probe-10n.toml"),
    ),
    (
        "probe-20n",
        include_str!("../../config/scenarios/probe-20n.toml"),
    ),
    (
        "probe-soft",
        include_str!("../../config/scenarios/probe-soft.toml"),
    ),
    (
        "probe-stiff",
        include_str!("../../config/scenarios/probe-stiff.toml"),
    ),
];

/// The built-in scenario called `name` (`probe-10n` or `probe-10n.toml`).
pub fn scenario_text(name: &str) -> Option<&'static str> {
    let stem = name.strip_suffix(".toml").unwrap_or(name);
    SCENARIOS
        .iter()
        .find(|(n, _)| *n == stem)
        .map(|(_, text)| *text)
}

/// The built-in scenarios' names, comma-separated (for messages).
pub fn scenario_names() -> String {
    SCENARIOS.map(|(n, _)| n).join(", ")
}

/// What a scenario is: the first sentence of its leading comment, e.g. "Probe a 10 kN/m
/// surface 3 cm below the TCP (...)."
pub fn summary(text: &str) -> String {
    let comment: Vec<&str> = text
        .lines()
        .map_while(|l| l.strip_prefix('#'))
        .map(str::trim)
        .collect();
    let joined = comment.join(" ");
    match joined.find(". ") {
        Some(end) => joined[..=end].to_owned(),
        None => joined,
    }
}

/// Where a scenario's text came from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Origin {
    /// A file on disk (the path as given).
    File(PathBuf),
    /// A built-in scenario.
    Builtin,
}

/// A scenario argument found: its text, its name and the directory a relative `robot.urdf`
/// is resolved against.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ScenarioSource {
    /// The file's stem or the built-in name, e.g. `probe-10n`.
    pub name: String,
    /// The TOML text.
    pub text: String,
    /// The file's directory (built-ins: `.`; they name no URDF file).
    pub base_dir: PathBuf,
    pub origin: Origin,
}

impl ScenarioSource {
    /// Finds `spec`: an existing file first, else a built-in name, else
    /// [`ScenarioError::NotFound`] naming what was tried and the built-in names.
    pub fn locate(spec: impl AsRef<Path>) -> Result<Self, ScenarioError> {
        let path = spec.as_ref();
        let given = path.display().to_string();
        if path.exists() {
            let text = std::fs::read_to_string(path).map_err(|e| ScenarioError::Io {
                path: given.clone(),
                reason: e.to_string(),
            })?;
            let name = path
                .file_stem()
                .map_or_else(|| given.clone(), |s| s.to_string_lossy().into_owned());
            let base_dir = path
                .parent()
                .filter(|p| !p.as_os_str().is_empty())
                .map_or_else(|| PathBuf::from("."), Path::to_path_buf);
            return Ok(Self {
                name,
                text,
                base_dir,
                origin: Origin::File(path.to_path_buf()),
            });
        }
        // Only a bare name can be a built-in: a path with directories names a file.
        let bare = path.components().count() == 1;
        match scenario_text(&given).filter(|_| bare) {
            Some(text) => Ok(Self {
                name: given.strip_suffix(".toml").unwrap_or(&given).to_owned(),
                text: text.to_owned(),
                base_dir: PathBuf::from("."),
                origin: Origin::Builtin,
            }),
            None => Err(ScenarioError::NotFound {
                given,
                cwd: std::env::current_dir()
                    .map_or_else(|_| "?".to_owned(), |d| d.display().to_string()),
                builtins: scenario_names(),
            }),
        }
    }

    /// Parses and validates the scenario.
    pub fn scenario(&self) -> Result<Scenario, ScenarioError> {
        Scenario::from_toml_str(&self.text, &self.base_dir)
    }
}

impl Scenario {
    /// Loads a scenario named by a file path or a built-in name ([`ScenarioSource::locate`]).
    pub fn load(spec: impl AsRef<Path>) -> Result<Self, ScenarioError> {
        ScenarioSource::locate(spec)?.scenario()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::UrdfSource;

    fn shipped_dir() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/scenarios")
    }

    #[test]
    fn every_shipped_scenario_file_is_built_in_and_nothing_else() {
        let mut on_disk: Vec<String> = std::fs::read_dir(shipped_dir())
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|x| x == "toml"))
            .map(|p| p.file_stem().unwrap().to_string_lossy().into_owned())
            .collect();
        on_disk.sort();
        assert_eq!(on_disk, SCENARIOS.map(|(n, _)| n.to_owned()).to_vec());
    }

    #[test]
    fn a_built_in_scenario_is_the_file_it_was_built_from_and_simulates_the_built_in_panda() {
        for (name, _) in SCENARIOS {
            let builtin = Scenario::load(name).unwrap();
            let file = Scenario::from_file(shipped_dir().join(format!("{name}.toml"))).unwrap();
            assert_eq!(builtin, file, "{name}");
            assert_eq!(builtin.urdf, UrdfSource::BuiltinPanda, "{name}");
            assert!(!summary(scenario_text(name).unwrap()).is_empty(), "{name}");
        }
        assert_eq!(
            Scenario::load("probe-10n.toml").unwrap(),
            Scenario::load("probe-10n").unwrap()
        );
    }

    #[test]
    fn an_existing_file_wins_over_a_built_in_name() {
        let dir = std::env::temp_dir().join(format!("osif-builtin-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("probe-10n");
        std::fs::write(&file, "[sim]\nseed = 99\n").unwrap();
        let s = ScenarioSource::locate(&file).unwrap();
        assert_eq!(s.origin, Origin::File(file.clone()));
        assert_eq!(s.base_dir, dir);
        assert_eq!(s.scenario().unwrap().seed, 99);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn an_unknown_scenario_names_the_path_tried_and_the_built_in_names() {
        let msg = Scenario::load("no-such-world").unwrap_err().to_string();
        for part in [
            "no-such-world",
            "probe-10n",
            "assemble-aligned",
            "osif builtin",
        ] {
            assert!(msg.contains(part), "`{part}` not in: {msg}");
        }
        // A path with directories is never taken for a built-in name.
        let e = Scenario::load("elsewhere/probe-10n.toml").unwrap_err();
        assert!(matches!(e, ScenarioError::NotFound { .. }), "{e}");
    }
}
