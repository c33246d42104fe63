//! Where the tests find the repository's files: found from this crate's manifest directory at
//! compile time, so a test finds them from any working directory.

use osif_sim::Scenario;
use std::path::PathBuf;

/// The repository root.
pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("the test kit lives one level below the repository root")
        .to_path_buf()
}

/// The shipped robot model, `models/panda.urdf`.
pub fn panda_urdf() -> PathBuf {
    repo().join("models").join("panda.urdf")
}

/// The reference configuration, `config/osifd.toml`.
pub fn reference_config() -> PathBuf {
    repo().join("config").join("osifd.toml")
}

/// The directory of the shipped scenarios, `config/scenarios`.
pub fn scenario_dir() -> PathBuf {
    repo().join("config").join("scenarios")
}

/// The shipped scenario file `name` (without `.toml`), e.g. `probe-10n`.
pub fn scenario_path(name: &str) -> PathBuf {
    scenario_dir().join(format!("{name}.toml"))
}

/// The shipped scenario `name` (without `.toml`), loaded and validated.
pub fn scenario(name: &str) -> Scenario {
    let path = scenario_path(name);
    Scenario::from_file(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// A scenario from TOML text; its URDF path resolves against the repository root.
pub fn scenario_from_toml(toml: &str) -> Scenario {
    Scenario::from_toml_str(toml, &repo()).unwrap_or_else(|e| panic!("{e}\n{toml}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_paths_point_at_the_shipped_files() {
        assert!(repo().join("Cargo.toml").is_file());
        assert!(panda_urdf().is_file());
        assert!(reference_config().is_file());
        assert!(scenario_path("probe-10n").is_file());
        assert_eq!(scenario("free").q0, scenario_from_toml("").q0);
    }
}
