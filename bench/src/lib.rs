// The RT path and every library never panic: errors are typed values (architecture rule 4).
// Tests, benches and tool binaries may unwrap (clippy.toml allows it in unit tests).
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
pub mod cyclictest;
pub mod fll;
pub mod isolate;
pub mod math_check;
pub mod model_check;
pub mod osifd_process;
pub mod probe_recording;
pub mod rt_run;
