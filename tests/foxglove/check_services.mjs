// The live view's control services (`[live] allow_control = true`) with a real Foxglove
// WebSocket client (@foxglove/ws-protocol's FoxgloveClient over `ws`), against `springride run`
// on a replay of a fixture at real time with a `[live] token_file` and an alarm trigger.
//
// usage: node check_services.mjs SPRINGRIDE_BIN FIXTURE.mcap OUT_DIR
//
// Checks: the six services are advertised with JSON request/response encodings; a call without
// the token, with a malformed or invalid request, or an unknown key fails (a service call
// failure with the reason) and the daemon goes on; `status` answers the socket's JSON;
// `mark` then `end` answer like `springride ctl` and the recording's /markers has both markers
// at the replied time; `note` is recorded on /notes; the alarm is live (a WARNING foxglove.Log
// on /log, a foxglove.Event of kind "alarm" on /events, a warning status `alarm/rough` that
// is removed when it clears); the daemon exits 0 at --duration.
import { spawn } from "node:child_process";
import { mkdirSync, readdirSync, writeFileSync } from "node:fs";
import net from "node:net";
import WebSocket from "ws";
import wsproto from "@foxglove/ws-protocol";
import { protobufDecoder, fail, check } from "./common.mjs";
import { forEachMessage } from "./mcap_read.mjs";

const { FoxgloveClient } = wsproto;
const [bin, fixture, outDir] = process.argv.slice(2);
if (!outDir) fail("usage: node check_services.mjs SPRINGRIDE_BIN FIXTURE.mcap OUT_DIR");
const DURATION_S = 10;
const TOKEN = "live-view-test-token-0123456789";
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

async function freePort() {
  const srv = net.createServer();
  await new Promise((r) => srv.listen(0, "127.0.0.1", r));
  const { port } = srv.address();
  await new Promise((r) => srv.close(r));
  return port;
}

mkdirSync(outDir, { recursive: true });
const port = await freePort();
const tokenFile = `${outDir}/live.token`;
writeFileSync(tokenFile, `${TOKEN}\n`, { mode: 0o600 });
const config = `${outDir}/services.toml`;
writeFileSync(
  config,
  `[vehicle]
name = "svc"
[source]
kind = "replay"
[source.replay]
files = [${JSON.stringify(fixture)}]
speed = 1.0
[analysis]
segment = "markers"
stiffness_n_per_mm = [20.0]
[live]
bind = "127.0.0.1:${port}"
allow_control = true
token_file = ${JSON.stringify(tokenFile)}
[[trigger]]
name = "rough"
signal = "abs_accel_mps2"
above = 7.0
pre_s = 0.5
post_s = 0.2
holdoff_s = 1.0
alarm = true
`,
);
const rec = `${outDir}/rec`;
mkdirSync(rec, { recursive: true });
const daemon = spawn(bin, ["run", "--config", config, "--output-dir", rec, "--duration", String(DURATION_S)], {
  stdio: ["ignore", "inherit", "pipe"],
  env: { ...process.env, SPRINGRIDE_LOG: "info" },
});
let stderr = "";
daemon.stderr.on("data", (d) => (stderr += d));
process.on("exit", () => {
  if (daemon.exitCode === null && daemon.signalCode === null) daemon.kill("SIGKILL");
});
const exited = new Promise((resolve) => daemon.on("exit", (code, signal) => resolve({ code, signal })));

// --- the client: services, /log, /events, statuses
const services = new Map(); // name -> service
const pending = new Map(); // callId -> resolve
const statuses = [];
const removed = [];
const logs = [];
const events = [];
const decoders = new Map(); // subscription id -> {topic, decode}
let advertised;
const servicesSeen = new Promise((r) => (advertised = r));

function setup(client) {
  client.on("error", () => {});
  client.on("advertise", (chs) => {
    for (const ch of chs) {
      if (ch.topic !== "/log" && ch.topic !== "/events") continue;
      const id = client.subscribe(ch.id);
      decoders.set(id, { topic: ch.topic, decode: protobufDecoder(Buffer.from(ch.schema, "base64"), ch.schemaName) });
    }
  });
  client.on("advertiseServices", (list) => {
    for (const s of list) services.set(s.name, s);
    advertised();
  });
  client.on("status", (s) => statuses.push(s));
  client.on("removeStatus", (m) => removed.push(...m.statusIds));
  client.on("message", ({ subscriptionId, data }) => {
    const d = decoders.get(subscriptionId);
    if (!d) return;
    const msg = d.decode(new Uint8Array(data.buffer, data.byteOffset, data.byteLength));
    (d.topic === "/log" ? logs : events).push(msg);
  });
  client.on("serviceCallResponse", (r) => {
    const text = new TextDecoder().decode(new Uint8Array(r.data.buffer, r.data.byteOffset, r.data.byteLength));
    pending.get(r.callId)?.({ ok: JSON.parse(text), encoding: r.encoding });
    pending.delete(r.callId);
  });
  client.on("serviceCallFailure", (f) => {
    pending.get(f.callId)?.({ error: f.message });
    pending.delete(f.callId);
  });
}

async function connect(url) {
  for (let i = 0; ; i++) {
    try {
      return await new Promise((resolve, reject) => {
        const ws = new WebSocket(url, ["foxglove.sdk.v1"]);
        ws.binaryType = "arraybuffer";
        const client = new FoxgloveClient({ ws });
        setup(client);
        ws.once("open", () => resolve(client));
        ws.once("error", reject);
      });
    } catch (e) {
      if (i > 150) throw e;
      await sleep(100);
    }
  }
}

const client = await connect(`ws://127.0.0.1:${port}`);
await Promise.race([servicesSeen, sleep(15000).then(() => fail(`no services advertised\n${stderr}`))]);
const NAMES = ["status", "mark", "end", "note", "split", "snapshot"].map((c) => `/springride/${c}`);
for (const name of NAMES) {
  const s = services.get(name);
  check(s, `${name} not advertised: ${[...services.keys()]}`);
  check(s.request?.encoding === "json" && s.response?.encoding === "json", `${name}: ${JSON.stringify(s)}`);
  check(s.request.schemaEncoding === "jsonschema", `${name}: request schema ${s.request.schemaEncoding}`);
  JSON.parse(s.request.schema);
}

let nextCall = 1;
/** Call `name` with `body` (an object, or raw text): {ok: reply} or {error: message}. */
function call(name, body) {
  const s = services.get(name);
  const callId = nextCall++;
  const text = typeof body === "string" ? body : JSON.stringify(body);
  const p = new Promise((resolve) => {
    const timer = setTimeout(() => fail(`${name}: no answer within 5 s\n${stderr}`), 5000);
    pending.set(callId, (r) => {
      clearTimeout(timer);
      resolve(r);
    });
  });
  client.sendServiceCallRequest({ serviceId: s.id, callId, encoding: "json", data: new TextEncoder().encode(text) });
  return p;
}
const withToken = (o) => ({ ...o, token: TOKEN });

// Refusals: no token, wrong token, malformed, invalid, unknown key.
for (const [name, body, says] of [
  ["/springride/status", {}, "token required"],
  ["/springride/status", { token: "not-the-token-at-all" }, "wrong token"],
  ["/springride/mark", "{not json", "not a JSON request"],
  ["/springride/mark", withToken({}), 'non-empty "label"'],
  ["/springride/note", withToken({ txt: "typo" }), "unknown field"],
  ["/springride/status", withToken({ cmd: "split" }), "does not go in a service call"],
]) {
  const r = await call(name, body);
  check(r.error?.includes(says), `${name} ${JSON.stringify(body)}: want a failure with "${says}", got ${JSON.stringify(r)}`);
}

// Wait for samples, then status, mark, end, note.
let status;
for (let i = 0; i < 100; i++) {
  status = (await call("/springride/status", withToken({}))).ok;
  if (status?.samples > 500) break;
  await sleep(100);
}
check(status?.ok === true && status.samples > 500, `status: ${JSON.stringify(status)}`);
for (const key of ["source", "samples", "file", "segment", "free_disk_bytes", "queue_drops", "live_drops", "alarms", "data_time_s"]) {
  check(key in status, `status lacks ${key}: ${JSON.stringify(status)}`);
}
const mark = (await call("/springride/mark", withToken({ label: "pave" }))).ok;
check(mark?.ok === true && mark.label === "pave" && typeof mark.time_s === "number", `mark: ${JSON.stringify(mark)}`);
await sleep(1500);
const end = (await call("/springride/end", withToken({}))).ok;
check(end?.ok === true && end.closed === "pave", `end: ${JSON.stringify(end)}`);
const note = (await call("/springride/note", withToken({ text: "from foxglove" }))).ok;
check(note?.ok === true && typeof note.time_ns === "number", `note: ${JSON.stringify(note)}`);

const { code, signal } = await Promise.race([
  exited,
  sleep((DURATION_S + 30) * 1000).then(() => fail("daemon did not exit at --duration")),
]);
check(code === 0, `daemon exit code ${code} signal ${signal}\n${stderr}`);

// The alarm, live.
check(
  logs.some((l) => l.level === "WARNING" && /^ALARM rough: abs_accel_mps2 = /.test(l.message)),
  `no WARNING alarm on /log: ${JSON.stringify(logs.map((l) => [l.level, l.message]))}`,
);
check(
  events.some((e) => e.metadata?.some((kv) => kv.key === "kind" && kv.value === "alarm")),
  `no alarm event on /events: ${JSON.stringify(events)}\n${stderr}`,
);
const alarmStatus = statuses.find((s) => s.id === "alarm/rough");
check(alarmStatus && alarmStatus.level === 1 && /^ALARM rough/.test(alarmStatus.message), `no warning status alarm/rough: ${JSON.stringify(statuses)}`);
check(removed.includes("alarm/rough"), `the alarm's status was never removed: ${JSON.stringify(removed)}`);

// The recording: both markers at the replied time, the note.
const files = readdirSync(rec).filter((f) => f.endsWith(".mcap")).map((f) => `${rec}/${f}`);
check(files.length >= 1, `no recording in ${rec}`);
const markers = [];
const notes = [];
for (const f of files) {
  forEachMessage(f, (topic, _m, d) => {
    if (topic === "/markers") markers.push({ label: d.label ?? "", time_s: d.time_s });
    if (topic === "/notes") notes.push(d.message);
  });
}
check(markers.length === 2, `want 2 markers, got ${JSON.stringify(markers)}`);
check(markers[0].label === "pave" && markers[0].time_s === mark.time_s, `marker ${JSON.stringify(markers[0])} vs ${JSON.stringify(mark)}`);
check(markers[1].label === "" && markers[1].time_s === end.time_s, `end marker ${JSON.stringify(markers[1])} vs ${JSON.stringify(end)}`);
check(notes.includes("from foxglove"), `notes: ${JSON.stringify(notes)}`);
console.log(
  `OK services: ${NAMES.length} advertised, refusals answered, mark/end at ${mark.time_s}/${end.time_s} s recorded, ` +
    `alarm live (${logs.filter((l) => l.level === "WARNING").length} warnings, ${statuses.length} statuses)`,
);
process.exit(0);
