// The shipped Foxglove layout works on a springride recording: every panel's topic exists in
// the file, and every Plot series' message path resolves to a number in at least one message.
//
// usage: node check_layout.mjs LAYOUT.json FILE.mcap
import { readFileSync } from "node:fs";
import { forEachMessage } from "./mcap_read.mjs";
import { fail, check } from "./common.mjs";

const [layoutPath, file] = process.argv.slice(2);
if (!layoutPath || !file) fail("usage: node check_layout.mjs LAYOUT.json FILE.mcap");
const layout = JSON.parse(readFileSync(layoutPath, "utf8"));
check(layout.configById && layout.layout, "a layout has configById and layout");

/** `/topic.a[0].b` -> ["/topic", ["a", 0, "b"]] (the subset of message paths the layout uses). */
function parsePath(path) {
  const m = /^(\/[A-Za-z0-9_/]+?)\.(.+)$/.exec(path);
  check(m, `unsupported message path ${path}`);
  const steps = [];
  for (const part of m[2].split(".")) {
    const p = /^([A-Za-z0-9_]+)((?:\[\d+\])*)$/.exec(part);
    check(p, `unsupported message path step ${part} in ${path}`);
    steps.push(p[1]);
    for (const idx of p[2].matchAll(/\[(\d+)\]/g)) steps.push(Number(idx[1]));
  }
  return [m[1], steps];
}

const series = [];
const topics = new Set();
/** Map panels' topics: foxglove.LocationFix wherever the file has them (a drive without GPS has none). */
const mapTopics = [];
for (const [id, cfg] of Object.entries(layout.configById)) {
  if (id.startsWith("Plot!")) {
    check(cfg.paths?.length > 0, `${id} has no series`);
    for (const p of cfg.paths) {
      const [topic, steps] = parsePath(p.value);
      series.push({ id, path: p.value, topic, steps, resolved: false });
      topics.add(topic);
    }
  } else if (id.startsWith("RosOut!")) topics.add(cfg.topicToRender);
  else if (id.startsWith("RawMessages!")) topics.add(cfg.topicPath);
  else if (id.startsWith("map!")) mapTopics.push(cfg.followTopic);
}

const seen = new Set();
const schemaOf = new Map();
forEachMessage(file, (topic, m, decoded, ch) => {
  seen.add(topic);
  schemaOf.set(topic, ch.schema);
  for (const s of series) {
    if (s.resolved || s.topic !== topic) continue;
    let v = decoded;
    for (const step of s.steps) v = v?.[step];
    if (typeof v === "number" && Number.isFinite(v)) s.resolved = true;
  }
});
for (const t of topics) check(seen.has(t), `layout topic ${t} has no message in ${file}`);
check(schemaOf.get("/log") === "foxglove.Log", "the Log panel's topic is foxglove.Log");
for (const t of mapTopics) {
  check(t === "/gps", `the Map panel follows /gps, not ${t}`);
  if (seen.has(t)) check(schemaOf.get(t) === "foxglove.LocationFix", `${t} is foxglove.LocationFix`);
}
for (const s of series) check(s.resolved, `${s.id}: ${s.path} resolves to no number in ${file}`);
console.log(`OK layout: ${series.length} plot series on ${[...topics].join(", ")} resolve in ${file}`);
