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
let n = 0;
for (let i = 0; ; i++) {
  try {
    await new Promise((resolve, reject) => {
      const ws = new WebSocket(`ws://127.0.0.1:${port}`, ["foxglove.sdk.v1"]);
      ws.binaryType = "arraybuffer";
      // Handlers first: the server's first messages can come with the handshake.
      const client = new FoxgloveClient({ ws });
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
      ws.once("open", resolve);
      ws.once("error", reject);
    });
    break;
  } catch (e) {
    if (i > 150) throw e;
    await sleep(100);
  }
}
