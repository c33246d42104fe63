//! cargo-fuzz target `setpoint`: every input through the oracle's checks (msgs/tests/oracle).
#![no_main]

#[path = "../../msgs/tests/oracle/mod.rs"]
mod oracle;

libfuzzer_sys::fuzz_target!(|data: &[u8]| oracle::fuzz_setpoint(data));
