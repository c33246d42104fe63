//! `model-check FILE.json [--urdf PATH]`: compares osif's robot model with golden values of
//! schema `panda-dynamics-reference/1`.
//!
//! Prints, per quantity, the max absolute and relative error and the worst configuration.
//! Exit status: 0 all within the reference README's tolerances, 1 any beyond, 2 the file (or
//! the URDF) is unreadable or malformed.

use clap::Parser;
use osif_bench::model_check::{self, LoadError};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(about = "Check osif's robot model against golden kinematics/dynamics values")]
struct Args {
    /// Reference file (schema panda-dynamics-reference/1).
    file: PathBuf,
    /// URDF the values were computed from. Default: models/panda.urdf of this repository.
    #[arg(long)]
    urdf: Option<PathBuf>,
}

fn default_urdf() -> PathBuf {
    let local = PathBuf::from("models/panda.urdf");
    if local.exists() {
        local
    } else {
        PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../models/panda.urdf"))
    }
}

fn run(args: &Args) -> Result<bool, LoadError> {
    let file = args.file.display().to_string();
    let reference = model_check::load_reference(&file)?;
    let urdf_path = args.urdf.clone().unwrap_or_else(default_urdf);
    let urdf =
        std::fs::read(&urdf_path).map_err(|e| LoadError::Io(urdf_path.display().to_string(), e))?;
    let sha = model_check::sha256_hex(&urdf);
    match &reference.model.urdf_sha256 {
        Some(expected) if *expected == sha => {
            println!(
                "model: {} (sha256 matches the reference)",
                urdf_path.display()
            )
        }
        Some(expected) => println!(
            "model: {} WARNING: sha256 {sha} differs from the reference's {expected}",
            urdf_path.display()
        ),
        None => println!("model: {} (reference gives no sha256)", urdf_path.display()),
    }
    let text = String::from_utf8_lossy(&urdf);
    let model = model_check::model_for(&reference, &text)?;
    println!("reference: {file}");
    let report = model_check::check(&model, &reference);
    println!("{report}");
    Ok(report.passed())
}

fn main() -> ExitCode {
    let args = Args::parse();
    match run(&args) {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::from(1),
        Err(e) => {
            eprintln!("model-check: {e}");
            ExitCode::from(2)
        }
    }
}
