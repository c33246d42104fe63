pub mod math_check;
pub mod model_check;
pub mod probe_recording;
