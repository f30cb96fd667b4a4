//! Fuzzes the protocol decoder: no input may panic, allocate without bound, or decode to a
//! message that does not re-encode to the same bytes.
#![no_main]

use harrier_runtime::protocol;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = protocol::decode_framed(data);
    if let Ok(m) = protocol::decode_body(data) {
        assert_eq!(protocol::encode_body(&m), data);
    }
    let _ = harrier_runtime::output::read_corner_file(data);
});
