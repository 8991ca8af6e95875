//! Any byte string must import or fail with an error: never a panic, never
//! a huge allocation, never a graph that fails the IR verifier.
#![no_main]

use gapc_onnx::{import, ImportError, NoExternalData};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Err(ImportError::Internal(msg)) = import(data, &NoExternalData) {
        panic!("importer produced an invalid graph: {msg}");
    }
});
