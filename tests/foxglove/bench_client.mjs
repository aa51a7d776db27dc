// Benchmark helper (not part of CI): a Foxglove client that subscribes to every channel of
// ws://127.0.0.1:PORT and reads everything (`read`) or stops reading after subscribing
// (`stall`); prints the messages it received when the server closes the connection.
//
// usage: node bench_client.mjs PORT read|stall
import WebSocket from "ws";
import wsproto from "@foxglove/ws-protocol";

const { FoxgloveClient } = wsproto;
const [port, mode] = process.argv.slice(2);
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
let ws;
for (let i = 0; ; i++) {
  try {
    ws = await new Promise((resolve, reject) => {
      const w = new WebSocket(`ws://127.0.0.1:${port}`, ["foxglove.sdk.v1"]);
      w.binaryType = "arraybuffer";
      w.once("open", () => resolve(w));
      w.once("error", reject);
    });
    break;
  } catch (e) {
    if (i > 150) throw e;
    await sleep(100);
  }
}
const client = new FoxgloveClient({ ws });
let n = 0;
client.on("error", () => {});
client.on("advertise", (chs) => {
  for (const ch of chs) client.subscribe(ch.id);
  if (mode === "stall") setTimeout(() => ws._socket.pause(), 200);
});
client.on("message", () => n++);
client.on("close", () => {
  console.log(`bench client (${mode}): ${n} messages`);
  process.exit(0);
});
