pub mod model_check;
