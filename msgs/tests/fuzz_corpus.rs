//! The committed cargo-fuzz corpus (`fuzz/corpus/<target>/`), replayed on stable through the
//! same checks as the fuzz targets: every input a fuzzing run kept (it reached new code) or
//! crashed on (copied in after the fix) stays a regression test without a nightly toolchain.

mod oracle;

use std::path::Path;

#[test]
fn every_committed_fuzz_input_passes_its_check() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz/corpus");
    for (name, check) in oracle::FUZZ_TARGETS {
        let dir = root.join(name);
        let mut inputs: Vec<_> = std::fs::read_dir(&dir)
            .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
            .map(|e| e.unwrap().path())
            .collect();
        inputs.sort();
        // A corpus that lost its files would pass vacuously.
        assert!(inputs.len() >= 10, "{name}: only {} inputs", inputs.len());
        for path in inputs {
            let data = std::fs::read(&path).unwrap();
            if std::panic::catch_unwind(|| check(&data)).is_err() {
                panic!("{name}: {} fails its check", path.display());
            }
        }
    }
}
