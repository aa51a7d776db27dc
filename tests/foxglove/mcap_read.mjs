// Reading springride recordings with @mcap/core (the reader Foxglove uses): every record in
// file order, every message decoded with its channel's schema and validated against it.
import { readFileSync } from "node:fs";
import { McapStreamReader } from "@mcap/core";
import lz4 from "@foxglove/wasm-lz4";
import zstd from "@foxglove/wasm-zstd";
import { protobufDecoder, jsonValidator, fail, check } from "./common.mjs";

await lz4.isLoaded;
await zstd.isLoaded;
export const decompressHandlers = {
  lz4: (buf, size) => lz4(buf, Number(size)),
  zstd: (buf, size) => zstd.decompress(buf, Number(size)),
};

/** Every record of a file, in file order. */
export function streamRecords(path) {
  const reader = new McapStreamReader({ decompressHandlers, validateCrcs: true });
  reader.append(readFileSync(path));
  const out = [];
  for (let r; (r = reader.nextRecord()); ) out.push(r);
  check(reader.done(), `${path}: not read to the end (${reader.bytesRemaining()} bytes left)`);
  return out;
}

/** Walk the messages of a file, decoding and validating each; calls f(topic, msg, decoded). */
export function forEachMessage(path, f) {
  const schemas = new Map();
  const channels = new Map();
  for (const r of streamRecords(path)) {
    if (r.type === "Schema") schemas.set(r.id, r);
    else if (r.type === "Channel") {
      const s = schemas.get(r.schemaId);
      let decode;
      let validate = null;
      if (r.messageEncoding === "protobuf") {
        check(s?.encoding === "protobuf", `${path}: ${r.topic} protobuf without a protobuf schema`);
        decode = protobufDecoder(s.data, s.name);
      } else if (r.messageEncoding === "json") {
        check(s?.encoding === "jsonschema", `${path}: ${r.topic} json without a jsonschema`);
        const text = new TextDecoder().decode(s.data);
        validate = jsonValidator(text);
        decode = (b) => JSON.parse(new TextDecoder().decode(b));
      } else fail(`${path}: ${r.topic}: unexpected encoding ${r.messageEncoding}`);
      channels.set(r.id, { topic: r.topic, schema: s.name, decode, validate });
    } else if (r.type === "Message") {
      const ch = channels.get(r.channelId);
      check(ch, `${path}: message on unknown channel ${r.channelId}`);
      let decoded;
      try {
        decoded = ch.decode(r.data);
      } catch (e) {
        fail(`${path}: ${ch.topic} message not decodable with ${ch.schema}: ${e}`);
      }
      if (ch.validate) {
        const err = ch.validate(decoded);
        if (err) fail(`${path}: ${ch.topic} message invalid against its JSON Schema: ${err}`);
      }
      f(ch.topic, r, decoded, ch);
    }
  }
}
