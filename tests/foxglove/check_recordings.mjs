// Read springride recordings with @mcap/core (the reader Foxglove uses) and check their times
// and schemas.
//
// usage: node check_recordings.mjs MODE FILE... where MODE is one of
//   synth:START_NS          log_time of sample = START_NS + daq_time_us·1000 (= host_time_ns)
//   replay:ORIGINAL.mcap    log_time of sample = the original file's host_time_ns for that seq
//   live:FROM_NS:TO_NS      log_time of sample = host_time_ns, within the run's wall-clock span
//
// Every file: all messages read in file order (McapStreamReader, CRCs validated) and in
// log-time order (McapIndexedReader, through the summary); every message's log_time non-zero
// and non-decreasing in file order; samples decodable with the file's protobuf schema; every
// message on a json channel with a jsonschema schema (/results, /live/metrics) valid against
// it (ajv); /log decodable as foxglove.Log and /events as foxglove.Event.
import { readFileSync } from "node:fs";
import { McapIndexedReader } from "@mcap/core";
import { decompressHandlers, forEachMessage } from "./mcap_read.mjs";
import { fail, check } from "./common.mjs";

async function indexedCount(path) {
  const bytes = readFileSync(path);
  const readable = {
    size: async () => BigInt(bytes.length),
    read: async (offset, length) => bytes.subarray(Number(offset), Number(offset + length)),
  };
  const reader = await McapIndexedReader.Initialize({ readable, decompressHandlers });
  let n = 0;
  let prev = 0n;
  for await (const m of reader.readMessages()) {
    check(m.logTime >= prev, `${path}: indexed read out of log-time order`);
    prev = m.logTime;
    n++;
  }
  return n;
}

/** seq -> host_time_ns of the samples of a file. */
function sampleTimes(path) {
  const map = new Map();
  forEachMessage(path, (topic, m, decoded) => {
    if (topic === "/accel/raw") map.set(decoded.seq, decoded.host_time_ns);
  });
  return map;
}

const [mode, ...files] = process.argv.slice(2);
if (!mode || files.length === 0) fail("usage: node check_recordings.mjs MODE FILE...");
const [kind, ...args] = mode.split(":");
let expectTime;
if (kind === "synth") {
  const start = BigInt(args[0]);
  check(start > 0n, "synth start must be non-zero");
  expectTime = (s) => start + BigInt(s.daq_time_us) * 1000n;
} else if (kind === "replay") {
  const original = sampleTimes(args.join(":"));
  check(original.size > 0, "original has no samples");
  expectTime = (s) => BigInt(original.get(s.seq) ?? -1);
} else if (kind === "live") {
  const [from, to] = args.map(BigInt);
  expectTime = (s) => {
    const t = BigInt(s.host_time_ns);
    check(t >= from && t <= to, `live sample time ${t} outside the run [${from}, ${to}]`);
    return t;
  };
} else fail(`unknown mode ${mode}`);

for (const path of files) {
  const counts = {};
  let prev = 0n;
  let messages = 0;
  let firstSample = null;
  const early = [];
  forEachMessage(path, (topic, m, decoded, ch) => {
    messages++;
    counts[topic] = (counts[topic] ?? 0) + 1;
    check(m.logTime > 0n, `${path}: ${topic} message with log_time 0`);
    check(m.logTime >= prev, `${path}: ${topic} log_time ${m.logTime} before the previous ${prev}`);
    prev = m.logTime;
    if (topic === "/accel/raw") {
      check(ch.schema === "springride.AccelSample", `${path}: sample schema ${ch.schema}`);
      check(m.logTime === BigInt(decoded.host_time_ns), `${path}: seq ${decoded.seq}: log_time ${m.logTime} != host_time_ns ${decoded.host_time_ns}`);
      const want = expectTime(decoded);
      check(m.logTime === want, `${path}: seq ${decoded.seq}: log_time ${m.logTime} != data time ${want}`);
      firstSample ??= m.logTime;
    } else if (firstSample === null) {
      early.push([topic, m.logTime]);
    }
    if (firstSample !== null && early.length > 0) {
      // Events before the first sample are written at its data time (module doc of the recorder).
      for (const [t, lt] of early) check(lt === firstSample, `${path}: ${t} before the first sample at ${lt}, not its time ${firstSample}`);
      early.length = 0;
    }
    if (topic === "/log") check(ch.schema === "foxglove.Log" && typeof decoded.message === "string", `${path}: /log ${JSON.stringify(decoded)}`);
    if (topic === "/events") check(ch.schema === "foxglove.Event" && decoded.metadata?.length >= 1, `${path}: /events ${JSON.stringify(decoded)}`);
  });
  check((counts["/accel/raw"] ?? 0) > 0, `${path}: no samples`);
  const indexed = await indexedCount(path);
  check(indexed === messages, `${path}: ${indexed} messages by the index, ${messages} in the file`);
  console.log(`OK ${path} (${kind}): ${JSON.stringify(counts)}`);
}
