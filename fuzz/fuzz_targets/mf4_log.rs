#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| sideslip::fuzzing::mf4_log(data));
