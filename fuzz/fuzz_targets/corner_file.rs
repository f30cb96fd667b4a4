//! Fuzzes the corner-file reader (`harrier run --format bin`): no input may panic or
//! allocate without bound; every record read is a Frame that re-encodes within the limit.
#![no_main]

use harrier_runtime::{output, protocol};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(records) = output::read_corner_file(data) {
        for (_, f) in records {
            let body = protocol::encode_body(&protocol::Message::Frame(f));
            assert!(body.len() <= data.len());
        }
    }
});
