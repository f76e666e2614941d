//! The integration tests: one binary that runs the real `coldforge` executable in scratch folders.

#[macro_use]
mod util;

mod architecture;
mod cli_calibrate_real;
mod cli_classify;
mod cli_demo;
mod cli_device;
mod cli_effects;
mod cli_experiment;
mod cli_general;
mod cli_ingest;
mod cli_localize;
mod cli_materialize;
mod cli_pairs;
mod cli_sets;
mod cli_synth;
mod cli_train;
mod cli_trust;
mod cli_unwrap;
mod fuzz_corpus;
mod golden;
mod jpeg_pillow;
mod pretrained;
mod reliability;
