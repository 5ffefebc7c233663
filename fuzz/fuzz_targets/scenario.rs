//! Fuzz target `scenario`: its body is `shared::run::fuzz::scenario`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| shared::run::fuzz::scenario(data));
