// /gps of a springride recording read with @mcap/core as foxglove.LocationFix (decoded from the
// embedded descriptor): every fix has a finite WGS 84 position, frame "gps", and the first
// one's lat/lon are the expected ones.
//
// usage: node check_gps.mjs FILE.mcap LAT LON COUNT
import { forEachMessage } from "./mcap_read.mjs";
import { fail, check } from "./common.mjs";

const [file, lat, lon, count] = process.argv.slice(2);
if (!count) fail("usage: node check_gps.mjs FILE.mcap LAT LON COUNT");
const fixes = [];
forEachMessage(file, (topic, m, decoded, ch) => {
  if (topic !== "/gps") return;
  check(ch.schema === "foxglove.LocationFix", `/gps schema is ${ch.schema}`);
  fixes.push(decoded);
});
check(fixes.length === Number(count), `${fixes.length} fixes, expected ${count}`);
for (const f of fixes) {
  check(Number.isFinite(f.latitude) && Math.abs(f.latitude) <= 90, `latitude ${f.latitude}`);
  check(Number.isFinite(f.longitude) && Math.abs(f.longitude) <= 180, `longitude ${f.longitude}`);
  check(f.frame_id === "gps" || f.frameId === "gps", "frame_id gps");
}
check(fixes[0].latitude === Number(lat) && fixes[0].longitude === Number(lon),
  `first fix ${fixes[0].latitude}, ${fixes[0].longitude} != ${lat}, ${lon}`);
console.log(`OK gps: ${fixes.length} foxglove.LocationFix on /gps in ${file}`);
