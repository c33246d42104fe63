//! Architecture rule 4, kept from regressing: every library crate of the workspace (and osifd's
//! `main`) denies unwrap, expect and panic at its root. The lints are not workspace-wide because
//! tests and tool binaries may unwrap, so a new crate that forgets the line would silently
//! allow panics in library code.

use osif_testkit::paths::repo;

const NO_PANIC: &str = "#![deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)]";

/// The dev-only test kit may panic: it is test code.
const EXEMPT: &[&str] = &["testkit"];

fn workspace_members() -> Vec<String> {
    let manifest = std::fs::read_to_string(repo().join("Cargo.toml")).unwrap();
    let start = manifest.find("members = [").expect("a members list");
    let end = start
        + manifest[start..]
            .find(']')
            .expect("the end of the members list");
    manifest[start..end]
        .split('"')
        .skip(1)
        .step_by(2)
        .map(str::to_owned)
        .collect()
}

#[test]
fn every_library_root_and_osifd_deny_unwrap_expect_and_panic() {
    let members = workspace_members();
    assert!(members.len() >= 10, "members: {members:?}");
    let mut roots = vec![repo().join("daemon/src/bin/osifd.rs")];
    for m in members.iter().filter(|m| !EXEMPT.contains(&m.as_str())) {
        let lib = repo().join(m).join("src/lib.rs");
        if lib.exists() {
            roots.push(lib);
        }
    }
    let missing: Vec<_> = roots
        .iter()
        .filter(|p| !std::fs::read_to_string(p).unwrap().contains(NO_PANIC))
        .collect();
    assert!(missing.is_empty(), "no `{NO_PANIC}` in {missing:?}");
}
