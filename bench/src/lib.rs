pub mod math_check;
pub mod model_check;
