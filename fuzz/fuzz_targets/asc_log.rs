#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| sideslip::fuzzing::asc_log(data));
