//! Fuzzes the protocol decoder: no input may panic, allocate without bound, or decode to a
//! message that does not re-encode to the same bytes.
#![no_main]

use harrier_runtime::protocol;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(Some((m, used))) = protocol::decode_framed(data) {
        assert_eq!(protocol::encode(&m), &data[..used]);
    }
    if let Ok(m) = protocol::decode_body(data) {
        assert_eq!(protocol::encode_body(&m), data);
    }
});
