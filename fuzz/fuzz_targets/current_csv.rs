//! Fuzz target `current_csv`: its body is `shared::run::fuzz::current_csv`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| shared::run::fuzz::current_csv(data));
