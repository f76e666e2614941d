#![no_main]
//! Fuzz target `index_json`: see `tests/fuzz/harness.rs`.

#[path = "../harness.rs"]
#[allow(dead_code)]
mod harness;

libfuzzer_sys::fuzz_target!(|data: &[u8]| harness::index_json(data));
