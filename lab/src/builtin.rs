//! The files built into the binaries, as `osif builtin list|show` prints them: the reference
//! configuration (`config/osifd.toml`), the Panda model (`models/panda.urdf`) and the shipped
//! scenarios (`config/scenarios/*.toml`), so that a user of installed binaries can copy and
//! edit them.

/// One built-in file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BuiltinFile {
    /// The name `osif builtin show` takes (a scenario's also with `.toml`).
    pub name: &'static str,
    /// One line: what it is and where it is used.
    pub what: String,
    /// The file's text.
    pub text: &'static str,
    /// A scenario (`osifd --scenario NAME`), not the config or the model.
    pub scenario: bool,
}

/// Every built-in file: the configuration, the model, then the scenarios by name.
pub fn files() -> Vec<BuiltinFile> {
    let mut v = vec![
        BuiltinFile {
            name: "osifd.toml",
            what: "the reference configuration, every key with its default (osifd --config FILE)"
                .to_owned(),
            text: osif_daemon::config::REFERENCE_TOML,
            scenario: false,
        },
        BuiltinFile {
            name: "panda.urdf",
            what: "the Franka Panda model a scenario without robot.urdf simulates".to_owned(),
            text: osif_hal::panda::URDF,
            scenario: false,
        },
    ];
    v.extend(
        osif_sim::builtin::SCENARIOS
            .iter()
            .map(|&(name, text)| BuiltinFile {
                name,
                what: osif_sim::builtin::summary(text),
                text,
                scenario: true,
            }),
    );
    v
}

/// The built-in file `name` (a scenario also as `NAME.toml`).
pub fn find(name: &str) -> Option<BuiltinFile> {
    files()
        .into_iter()
        .find(|f| f.name == name || (f.scenario && name.strip_suffix(".toml") == Some(f.name)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_listed_files_are_the_ones_osifd_runs() {
        let cfg = find("osifd.toml").unwrap();
        assert_eq!(
            osif_daemon::config::DaemonConfig::from_toml_str(cfg.text, "builtin").unwrap(),
            osif_daemon::config::DaemonConfig::default()
        );
        for f in files().iter().filter(|f| f.scenario) {
            assert_eq!(find(&format!("{}.toml", f.name)).as_ref(), Some(f));
            osif_sim::Scenario::load(f.name).unwrap();
        }
        assert_eq!(files().iter().filter(|f| f.scenario).count(), 7);
        assert!(find("panda.urdf").unwrap().text.contains("<robot"));
        assert_eq!(find("osifd"), None);
    }
}
