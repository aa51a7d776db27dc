// /gps of a springride recording read with @mcap/core, decoded as foxglove.LocationFix from the
// embedded descriptor: one JSON line per fix, in file order, `{"log_time": ns, "latitude": °,
// "longitude": °}` (the comparison is the caller's: tests/formats/gps_sources.rs).
//
// usage: node dump_gps.mjs FILE.mcap...
import { forEachMessage } from "./mcap_read.mjs";
import { fail, check } from "./common.mjs";

const files = process.argv.slice(2);
if (files.length === 0) fail("usage: node dump_gps.mjs FILE.mcap...");
for (const file of files) {
  forEachMessage(file, (topic, m, decoded, ch) => {
    if (topic !== "/gps") return;
    check(ch.schema === "foxglove.LocationFix", `/gps schema is ${ch.schema}`);
    console.log(JSON.stringify({
      log_time: m.logTime.toString(),
      latitude: decoded.latitude,
      longitude: decoded.longitude,
    }));
  });
}
