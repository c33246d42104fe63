//! `osif-wiregen [--check] [ROOT]`: writes `python/osif/_wire.py` and `include/osif.h` under
//! ROOT (default: this repository) from the Rust types of osif-msgs; with `--check`, writes
//! nothing and exits 1 if a file is out of date.

use std::path::PathBuf;
use std::process::ExitCode;

fn main() -> ExitCode {
    let mut check = false;
    let mut root = osif_wiregen::repo_root();
    for arg in std::env::args().skip(1) {
        match arg.as_str() {
            "--check" => check = true,
            "-h" | "--help" => {
                println!("usage: osif-wiregen [--check] [ROOT]");
                return ExitCode::SUCCESS;
            }
            other => root = PathBuf::from(other),
        }
    }
    let files = match osif_wiregen::generate() {
        Ok(f) => f,
        Err(e) => {
            eprintln!("osif-wiregen: {e}");
            return ExitCode::FAILURE;
        }
    };
    let stale = osif_wiregen::stale(&root, &files);
    if check {
        for g in &stale {
            eprintln!(
                "osif-wiregen: {} is out of date with the Rust types; run `cargo run -p osif-wiregen`",
                root.join(g.path).display()
            );
        }
        return if stale.is_empty() {
            ExitCode::SUCCESS
        } else {
            ExitCode::FAILURE
        };
    }
    for g in stale {
        let path = root.join(g.path);
        let written = path
            .parent()
            .map_or(Ok(()), std::fs::create_dir_all)
            .and_then(|()| std::fs::write(&path, &g.text));
        match written {
            Ok(()) => println!("wrote {}", path.display()),
            Err(e) => {
                eprintln!("osif-wiregen: write {}: {e}", path.display());
                return ExitCode::FAILURE;
            }
        }
    }
    ExitCode::SUCCESS
}
