//! YOLO-seg label lines and data.yaml on arbitrary bytes.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    ksi_dataset::fuzzing::yolo(data);
});
