// Read a springride MCAP file with @mcap/core, the TypeScript library Foxglove uses.
//
// usage: node check_mcap.mjs indexed|stream FILE...
//
// indexed: McapIndexedReader.Initialize (footer, summary, chunk indexes, message indexes),
//          then readMessages() in log-time order.
// stream:  McapStreamReader fed the whole file in 64 KiB pieces (as a download would be).
//
// Prints one JSON line per file: {"file", "ok", "error", "messages", "accel", "accel_seq_first",
// "accel_seq_last", "accel_seq_consecutive", "has_footer"}. The accel `seq` is protobuf field 1
// (a varint), read by hand so no schema compiler is needed. Exit 0 whether or not the reader
// failed: the Rust test decides what is expected.
import { readFile } from "node:fs/promises";
import { McapIndexedReader, McapStreamReader } from "@mcap/core";
import { loadDecompressHandlers } from "@mcap/support";

function seqOf(data) {
  if (data.length < 2 || data[0] !== 0x08) return null;
  let v = 0n;
  let shift = 0n;
  for (let i = 1; i < data.length && i < 11; i++) {
    v |= BigInt(data[i] & 0x7f) << shift;
    if (data[i] < 0x80) return v;
    shift += 7n;
  }
  return null;
}

const [mode, ...paths] = process.argv.slice(2);
const decompressHandlers = await loadDecompressHandlers();
for (const path of paths) {
  await checkFile(path);
}

async function checkFile(path) {
const bytes = new Uint8Array(await readFile(path));
const out = {
  file: path,
  ok: false,
  error: null,
  messages: 0,
  accel: 0,
  accel_seq_first: null,
  accel_seq_last: null,
  accel_seq_consecutive: true,
  has_footer: false,
};
const topics = new Map();
function onMessage(channelId, data) {
  out.messages++;
  if (topics.get(channelId) !== "/accel/raw") return;
  const seq = seqOf(data);
  if (seq === null) return;
  if (out.accel_seq_last !== null && seq !== BigInt(out.accel_seq_last) + 1n) {
    out.accel_seq_consecutive = false;
  }
  if (out.accel_seq_first === null) out.accel_seq_first = Number(seq);
  out.accel_seq_last = Number(seq);
  out.accel++;
}
try {
  if (mode === "indexed") {
    const readable = {
      size: async () => BigInt(bytes.length),
      read: async (offset, length) => {
        const start = Number(offset);
        const end = start + Number(length);
        if (end > bytes.length) throw new Error(`read past the end (${end} > ${bytes.length})`);
        return bytes.subarray(start, end);
      },
    };
    const reader = await McapIndexedReader.Initialize({ readable, decompressHandlers });
    out.has_footer = true;
    for (const [id, ch] of reader.channelsById) topics.set(id, ch.topic);
    for await (const m of reader.readMessages()) onMessage(m.channelId, m.data);
  } else if (mode === "stream") {
    const reader = new McapStreamReader({ decompressHandlers });
    for (let i = 0; i < bytes.length; i += 65536) {
      reader.append(bytes.subarray(i, Math.min(bytes.length, i + 65536)));
      let rec;
      while ((rec = reader.nextRecord())) {
        if (rec.type === "Channel") topics.set(rec.id, rec.topic);
        else if (rec.type === "Message") onMessage(rec.channelId, rec.data);
        else if (rec.type === "Footer") out.has_footer = true;
      }
    }
    if (!reader.done()) throw new Error("stream ended before the footer (truncated)");
  } else {
    throw new Error(`unknown mode ${mode}`);
  }
  out.ok = true;
} catch (e) {
  out.error = String(e && e.message ? e.message : e);
}
console.log(JSON.stringify(out));
}
