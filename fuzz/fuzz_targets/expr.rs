#![no_main]
//! cargo fuzz target `expr`: see `horizon_fuzz::check_expr`.

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    horizon_fuzz::check_expr(data);
});
