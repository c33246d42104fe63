pub mod cyclictest;
pub mod math_check;
pub mod model_check;
pub mod probe_recording;
pub mod rt_run;
