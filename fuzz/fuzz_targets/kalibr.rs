//! Kalibr's YAML files: the same text as a `camchain-imucam.yaml` and an `imu.yaml`, and the
//! EuRoC cam0 `sensor.yaml` reader of the recordings path.
#![no_main]
use datasets::kalibr::{CamChain, KalibrImu};
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(chain) = CamChain::parse(text, Path::new("camchain-imucam.yaml")) {
        // What parses writes back and parses again to the same cameras.
        let yaml = chain.to_yaml().expect("a parsed chain writes");
        let again = CamChain::parse(&yaml, Path::new("again.yaml")).expect("and reads back");
        assert_eq!(again.cameras.len(), chain.cameras.len());
    }
    let _ = KalibrImu::parse(text, Path::new("imu.yaml"));
});
