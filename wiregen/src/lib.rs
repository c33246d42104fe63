//! # osif-wiregen: osif's wire bindings for other languages, generated from the Rust types
//!
//! The layouts ([`layout::layouts`]: sizes, alignments and every field's offset from
//! `offset_of!`, element types from the fields' Rust types, iceoryx2 type names from
//! `ZeroCopySend`), the code tables and the protocol constants ([`tables`], from osif-msgs'
//! `ALL`/`as_str`/`describe` and constants) are rendered as
//!
//! * [`PYTHON_PATH`] `python/osif/_wire.py`: ctypes `Structure`s, `IntEnum`s, constants;
//! * [`C_HEADER_PATH`] `include/osif.h`: C structs with `static_assert`s on every size and
//!   offset, macros for the codes and constants (C11 and C++11).
//!
//! `cargo run -p osif-wiregen` rewrites both files; `--check` only compares. The crate's tests
//! fail when a committed file differs from what the Rust types give, and compile the header
//! (gcc) and import the Python module (python3) to check both against the Rust layout.

#![deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

pub mod c;
pub mod layout;
pub mod python;
pub mod tables;

use std::path::{Path, PathBuf};

pub use layout::LayoutError;

/// The generated Python module, relative to the repository root.
pub const PYTHON_PATH: &str = "python/osif/_wire.py";
/// The generated C header, relative to the repository root.
pub const C_HEADER_PATH: &str = "include/osif.h";

/// One generated file: where it goes (relative to the repository root) and its text.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Generated {
    /// Path relative to the repository root.
    pub path: &'static str,
    /// The full text.
    pub text: String,
}

/// Renders every generated file from the Rust types (fails if a field list is out of date).
pub fn generate() -> Result<Vec<Generated>, LayoutError> {
    let layouts = layout::layouts()?;
    let tables = tables::tables();
    let consts = tables::constants();
    Ok(vec![
        Generated {
            path: PYTHON_PATH,
            text: python::render(&layouts, &tables, &consts),
        },
        Generated {
            path: C_HEADER_PATH,
            text: c::render(&layouts, &tables, &consts),
        },
    ])
}

/// The repository root (this crate lives one level below it).
#[must_use]
pub fn repo_root() -> PathBuf {
    let here = Path::new(env!("CARGO_MANIFEST_DIR"));
    here.parent().unwrap_or(here).to_path_buf()
}

/// The generated files whose committed copy under `root` differs from `files` (or is missing).
#[must_use]
pub fn stale<'a>(root: &Path, files: &'a [Generated]) -> Vec<&'a Generated> {
    files
        .iter()
        .filter(|g| std::fs::read_to_string(root.join(g.path)).ok().as_deref() != Some(&g.text))
        .collect()
}
