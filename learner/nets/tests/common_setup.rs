// Shared by the test binaries: one libtorch thread (2 shared cores) and config loading.
#![allow(dead_code)]

pub fn init() {
    std::env::set_var("OMP_NUM_THREADS", "1");
    tch::set_num_threads(1);
    tch::manual_seed(0);
}

pub fn config(preset: &str, overrides: &[&str]) -> common::config::Config {
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    common::config::Config::load(Some(preset), None, &o).expect("preset loads")
}

pub fn scalar(t: &tch::Tensor) -> f64 {
    t.double_value(&[])
}
