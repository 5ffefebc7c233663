//! Fuzz target `fault_command`: its body is `shared::run::fuzz::fault_command`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| shared::run::fuzz::fault_command(data));
