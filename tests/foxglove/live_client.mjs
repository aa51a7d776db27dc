// A real Foxglove WebSocket client against `springride run --live` on the synthetic source.
//
// usage: node live_client.mjs SPRINGRIDE_BIN OUT_DIR [DURATION_S]
//
// Starts the daemon on a free loopback port with --duration, connects two clients with
// @foxglove/ws-protocol's FoxgloveClient over `ws` (subprotocol foxglove.sdk.v1): one reads
// everything, one subscribes to everything and then stalls (its socket is paused). Checks:
// the advertisements (topics, encodings, schema names); /accel/raw at ~1 kHz, every message
// decodable with the advertised protobuf schema, consecutive sequence numbers, the message
// timestamp equal to the sample's data time (host_time_ns); a foxglove.Log message; /live/metrics
// at >= 1 Hz, each valid against its advertised JSON Schema; the final /results message valid
// against its JSON Schema; and the daemon exiting with status 0 at --duration with both clients
// still connected (the stalled client does not hold it up).
import { spawn } from "node:child_process";
import net from "node:net";
import WebSocket from "ws";
import wsproto from "@foxglove/ws-protocol";
import { protobufDecoder, jsonValidator, fail, check } from "./common.mjs";

const { FoxgloveClient } = wsproto;
const [bin, outDir, durationArg] = process.argv.slice(2);
if (!bin || !outDir) fail("usage: node live_client.mjs SPRINGRIDE_BIN OUT_DIR [DURATION_S]");
const DURATION_S = Number(durationArg ?? 12);
const SUBPROTOCOL = "foxglove.sdk.v1";

const EXPECTED = {
  "/accel/raw": ["protobuf", "springride.AccelSample"],
  "/diagnostics": ["protobuf", "springride.Diagnostic"],
  "/log": ["protobuf", "foxglove.Log"],
  "/markers": ["protobuf", "springride.SegmentMarker"],
  "/events": ["protobuf", "foxglove.Event"],
  "/results": ["json", "springride.SegmentResult"],
  "/live/metrics": ["json", "springride.LiveMetrics"],
};

async function freePort() {
  const srv = net.createServer();
  await new Promise((r) => srv.listen(0, "127.0.0.1", r));
  const { port } = srv.address();
  await new Promise((r) => srv.close(r));
  return port;
}

const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

/** Open a socket and its FoxgloveClient; `setup(client, ws)` registers the handlers at once
 * (the server's first messages can arrive in the same read as the handshake). */
function connect(url, setup) {
  return new Promise((resolve, reject) => {
    const ws = new WebSocket(url, [SUBPROTOCOL]);
    ws.binaryType = "arraybuffer";
    const client = new FoxgloveClient({ ws });
    setup(client, ws);
    ws.once("open", () => resolve({ ws, client }));
    ws.once("error", reject);
  });
}

async function connectWithRetry(url, deadlineMs, setup) {
  for (;;) {
    try {
      return await connect(url, setup);
    } catch (e) {
      if (Date.now() > deadlineMs) throw e;
      await sleep(100);
    }
  }
}

/** Decoder of a channel advertisement: protobuf from the base64 FileDescriptorSet, or JSON. */
function decoderOf(ch) {
  if (ch.encoding === "protobuf") {
    return protobufDecoder(Buffer.from(ch.schema, "base64"), ch.schemaName);
  }
  const text = new TextDecoder();
  return (bytes) => JSON.parse(text.decode(bytes));
}

const port = await freePort();
const url = `ws://127.0.0.1:${port}`;
const daemon = spawn(
  bin,
  ["run", "--live", `127.0.0.1:${port}`, "--duration", String(DURATION_S), "--output-dir", outDir],
  { stdio: ["ignore", "inherit", "pipe"], env: { ...process.env, SPRINGRIDE_LOG: "info" } },
);
let stderr = "";
daemon.stderr.on("data", (d) => (stderr += d));
process.on("exit", () => {
  if (daemon.exitCode === null && daemon.signalCode === null) daemon.kill("SIGKILL");
});
const exited = new Promise((resolve) => daemon.on("exit", (code, signal) => resolve({ code, signal })));
const startMs = Date.now();

// --- client A: subscribes to everything and reads it all
const channels = new Map(); // subscription id -> {topic, decode, validate}
const got = Object.fromEntries(Object.keys(EXPECTED).map((t) => [t, []]));
let closedA = false;
const { ws: wsA } = await connectWithRetry(url, startMs + 15000, setupA);
check(wsA.protocol === SUBPROTOCOL, `negotiated subprotocol ${wsA.protocol}`);

function setupA(clientA) {
clientA.on("close", () => (closedA = true));
clientA.on("error", (e) => {
  if (clientA.opened) fail(`client error: ${e}`);
});
clientA.on("open", () => (clientA.opened = true));
clientA.on("advertise", (advertised) => {
  for (const ch of advertised) {
    const want = EXPECTED[ch.topic];
    if (!want) continue;
    check(
      ch.encoding === want[0] && ch.schemaName === want[1],
      `${ch.topic}: advertised ${ch.encoding}/${ch.schemaName}, want ${want.join("/")}`,
    );
    const validate = ch.encoding === "json" ? jsonValidator(ch.schema) : null;
    const id = clientA.subscribe(ch.id);
    channels.set(id, { topic: ch.topic, decode: decoderOf(ch), validate });
  }
});
clientA.on("message", ({ subscriptionId, timestamp, data }) => {
  const ch = channels.get(subscriptionId);
  if (!ch) return;
  const bytes = new Uint8Array(data.buffer, data.byteOffset, data.byteLength);
  let msg;
  try {
    msg = ch.decode(bytes);
  } catch (e) {
    fail(`${ch.topic}: message not decodable with the advertised schema: ${e}`);
  }
  if (ch.validate) {
    const err = ch.validate(msg);
    if (err) fail(`${ch.topic}: message does not validate against its JSON Schema: ${err}`);
  }
  got[ch.topic].push({ atMs: Date.now(), timestamp: BigInt(timestamp), msg });
});
}

// --- client B: subscribes to everything, then stops reading (a stalled client)
await connectWithRetry(url, startMs + 15000, (clientB, wsB) => {
  clientB.on("error", () => {});
  clientB.on("advertise", (advertised) => {
    for (const ch of advertised) clientB.subscribe(ch.id);
    setTimeout(() => wsB._socket.pause(), 200);
  });
});

const { code, signal } = await Promise.race([
  exited,
  sleep((DURATION_S + 30) * 1000).then(() => fail("daemon did not exit at --duration")),
]);
const wallS = (Date.now() - startMs) / 1000;
check(code === 0, `daemon exit code ${code} signal ${signal}\n${stderr}`);
check(wallS < DURATION_S + 15, `daemon took ${wallS} s for --duration ${DURATION_S}`);
await sleep(500);
check(closedA, "client A's connection was not closed when the daemon stopped");

for (const topic of Object.keys(EXPECTED)) {
  check(
    [...channels.values()].some((c) => c.topic === topic),
    `${topic} was not advertised`,
  );
}

// /accel/raw: ~1 kHz, decodable, consecutive, timestamp = data time
const accel = got["/accel/raw"];
check(accel.length > 1000, `only ${accel.length} /accel/raw messages`);
const spanS = (accel.at(-1).atMs - accel[0].atMs) / 1000;
const rateHz = (accel.length - 1) / spanS;
check(rateHz > 850 && rateHz < 1150, `/accel/raw at ${rateHz.toFixed(1)} Hz, want ~1000`);
const dataSpanS = Number(BigInt(accel.at(-1).msg.host_time_ns) - BigInt(accel[0].msg.host_time_ns)) / 1e9;
check(Math.abs(dataSpanS - spanS) < 1.0, `data span ${dataSpanS} s vs wall span ${spanS} s`);
for (let i = 0; i < accel.length; i++) {
  const { msg, timestamp } = accel[i];
  check(typeof msg.az_mps2 === "number" && Number.isFinite(msg.az_mps2), `az_mps2 ${msg.az_mps2}`);
  check(timestamp === BigInt(msg.host_time_ns), `log time ${timestamp} != host_time_ns ${msg.host_time_ns}`);
  if (i > 0) {
    const d = BigInt(msg.seq) - BigInt(accel[i - 1].msg.seq);
    check(d === 1n, `seq ${msg.seq} after ${accel[i - 1].msg.seq}: the reading client lost samples`);
  }
}

// foxglove.Log
const logs = got["/log"];
check(logs.length >= 1, "no foxglove.Log message on /log");
check(
  logs.some((l) => l.msg.level === "INFO" && /^connected: /.test(l.msg.message) && l.msg.name === "springride"),
  `no 'connected' log entry: ${JSON.stringify(logs.map((l) => l.msg))}`,
);

// /live/metrics at >= 1 Hz, every variant with numbers
const metrics = got["/live/metrics"];
const mSpanS = (metrics.at(-1)?.atMs - metrics[0]?.atMs) / 1000;
const mRate = (metrics.length - 1) / mSpanS;
check(metrics.length >= 3 && mRate >= 1.0, `/live/metrics: ${metrics.length} messages, ${mRate} Hz`);
for (const { msg } of metrics) {
  check(msg.variants.length >= 1, "metrics without variants");
  for (const v of msg.variants) {
    check(v.segment_aw_mps2 === null || v.segment_aw_mps2 >= 0, `segment_aw_mps2 ${v.segment_aw_mps2}`);
    check(v.drive_damage >= 0 && v.drive_cycles >= 0, `drive ${JSON.stringify(v)}`);
  }
}
const last = metrics.at(-1).msg;
check(last.variants.some((v) => v.segment_aw_mps2 > 0), `running a_w never positive: ${JSON.stringify(last)}`);
check(last.variants.some((v) => v.drive_cycles > 0), `no drive cycles counted: ${JSON.stringify(last)}`);

// the final segment's result, published as the daemon stops
const results = got["/results"];
check(results.length >= 1, "no /results message (the final segment is published before the server stops)");

console.log(
  `OK live: ${accel.length} samples at ${rateHz.toFixed(1)} Hz, ${logs.length} log, ` +
    `${metrics.length} metrics at ${mRate.toFixed(2)} Hz, ${results.length} result(s); ` +
    `daemon exited 0 after ${wallS.toFixed(1)} s with a stalled client connected`,
);
process.exit(0);
