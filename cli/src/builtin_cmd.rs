//! `osif builtin list|show NAME`: the files built into the binaries (the reference
//! configuration, the Panda URDF, the shipped scenarios), printed so they can be copied and
//! edited: `osif builtin show probe-10n > my-world.toml`.

use clap::Subcommand;
use osif_client::exit;
use osif_lab::builtin::{self, BuiltinFile};

#[derive(Debug, Subcommand)]
pub enum BuiltinCmd {
    /// The built-in files: the configuration, the model and the scenarios, one line each.
    List,
    /// Print one built-in file to stdout (e.g. `osif builtin show probe-10n > mine.toml`).
    Show {
        /// osifd.toml, panda.urdf or a scenario name (probe-10n or probe-10n.toml).
        name: String,
    },
}

pub fn run(cmd: &BuiltinCmd) -> i32 {
    match cmd {
        BuiltinCmd::List => {
            let (scenarios, others): (Vec<BuiltinFile>, Vec<BuiltinFile>) =
                builtin::files().into_iter().partition(|f| f.scenario);
            for f in others {
                println!("{:<24}{}", f.name, f.what);
            }
            println!("scenarios (osifd --scenario NAME, osif experiment --scenario NAME):");
            for f in scenarios {
                println!("  {:<22}{}", f.name, f.what);
            }
            exit::OK
        }
        BuiltinCmd::Show { name } => match builtin::find(name) {
            Some(f) => {
                print!("{}", f.text);
                exit::OK
            }
            None => {
                let names: Vec<&str> = builtin::files().iter().map(|f| f.name).collect();
                eprintln!(
                    "osif: builtin show: no built-in file {name:?}; the built-in files are: {}",
                    names.join(", ")
                );
                exit::USAGE
            }
        },
    }
}
