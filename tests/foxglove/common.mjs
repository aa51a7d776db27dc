// Shared helpers of the Foxglove-side checks: protobuf decoding from a schema's
// FileDescriptorSet (protobufjs, as Foxglove does) and JSON Schema validation (ajv).
import protobuf from "protobufjs";
import descriptor from "protobufjs/ext/descriptor/index.js";
import Ajv from "ajv";

/** A decoder for `schemaName` from a serialized FileDescriptorSet (Uint8Array). */
export function protobufDecoder(descriptorSetBytes, schemaName) {
  const set = descriptor.FileDescriptorSet.decode(descriptorSetBytes);
  const root = protobuf.Root.fromDescriptor(set);
  const type = root.lookupType(schemaName);
  return (bytes) =>
    type.toObject(type.decode(bytes), { longs: String, enums: String, defaults: false });
}

/** A validator for a JSON Schema text; returns null when valid, else the errors as text. */
export function jsonValidator(schemaText) {
  const ajv = new Ajv({ allErrors: true, strict: true, allowUnionTypes: true });
  const validate = ajv.compile(JSON.parse(schemaText));
  return (value) => (validate(value) ? null : ajv.errorsText(validate.errors));
}

/** Fail the check with a message (exit code 1). */
export function fail(msg) {
  console.error(`FAIL: ${msg}`);
  process.exit(1);
}

export function check(cond, msg) {
  if (!cond) fail(msg);
}
