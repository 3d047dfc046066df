#![no_main]
//! cargo fuzz target `plot`: see `horizon_fuzz::check_plot`.

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    horizon_fuzz::check_plot(data);
});
