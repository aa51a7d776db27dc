//! `/gps` of the bundled fixtures through an independent reader: the Python `mcap` reader with
//! mcap-protobuf-support decodes `foxglove.LocationFix` from the descriptor in the file
//! (tests/python/check_gps.py); `@mcap/core` does the same in tests/foxglove/check_gps.mjs.

use std::process::Command;

use crate::common::{ensure_python_mcap, repo};

#[test]
fn python_reads_the_fixtures_gps_as_foxglove_location_fix() {
    ensure_python_mcap();
    for (road, kmh) in [("residential", "30"), ("rural", "70")] {
        let out = Command::new("python3")
            .arg(repo("tests/python/check_gps.py"))
            .arg(repo(&format!("fixtures/{road}.mcap")))
            .arg(repo("fixtures/route/track.geojson"))
            .args([road, kmh, "600"])
            .output()
            .expect("python3");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(
            out.status.code() != Some(3),
            "Python modules missing: run `bash .ci/test setup`\n{stderr}"
        );
        assert!(out.status.success(), "check_gps.py on {road}: {stderr}");
    }
}
