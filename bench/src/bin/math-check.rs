//! `math-check FILE.json`: compares osif's high-level controller maths (impact LQR, SDRE force
//! control, fuzzy switching, impedance adaptation) with golden values of schema `osif_math/1`.
//!
//! Prints, per quantity and per section (impact, sdre, fuzzy, adaptation), the max error and
//! the worst case id. Exit status: 0 all within the file's recommended tolerances, 1 any beyond,
//! 2 the file is unreadable or malformed (the message names the key path or the FLL line).

use clap::Parser;
use osif_bench::math_check::{self, LoadError};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(about = "Check osif's OSIF controller maths against golden values (osif_math/1)")]
struct Args {
    /// Golden file (schema osif_math/1).
    file: PathBuf,
}

fn run(args: &Args) -> Result<bool, LoadError> {
    let file = args.file.display().to_string();
    let setup = math_check::load(&file)?;
    println!("reference: {file}");
    let report = math_check::check(&setup);
    println!("{report}");
    Ok(report.passed())
}

fn main() -> ExitCode {
    let args = Args::parse();
    match run(&args) {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::from(1),
        Err(e) => {
            eprintln!("math-check: {e}");
            ExitCode::from(2)
        }
    }
}
