#![no_main]
//! cargo fuzz target `engine`: see `horizon_fuzz::check_engine`.

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    horizon_fuzz::check_engine(data);
});
