#!/usr/bin/env python3
"""Decode a springride MCAP file with the official Python reader and check its samples.

usage: check_mcap.py FILE EXPECTED_COUNT [--truncated]

Checks: EXPECTED_COUNT messages on /accel/raw decode (mcap-protobuf-support, schema from the
file), seq numbers are consecutive, az_mps2 == seq * 0.001 - 2.5 exactly (the test
pattern, exact in IEEE double arithmetic in both languages) and the DAQ time is seq * 1000 us
(in the payload, or in lean recordings the MCAP publish_time; the host time is the log_time). With --truncated the file is read
with NonSeekingReader(log_time_order=False), which tolerates a missing summary; the reader's
final error is expected and reported.
"""
import sys

try:
    from mcap.reader import make_reader, NonSeekingReader
    from mcap_protobuf.decoder import DecoderFactory
except ImportError as e:  # the Rust test turns this into a failure with this hint
    print(f"missing Python module ({e}): bash .ci/test setup (its venv, target/pyenv/tests, first on PATH)", file=sys.stderr)
    sys.exit(3)


def main():
    path, expected = sys.argv[1], int(sys.argv[2])
    truncated = "--truncated" in sys.argv[3:]
    count, last_seq, ended_with = 0, None, None
    with open(path, "rb") as f:
        if truncated:
            reader = NonSeekingReader(f, decoder_factories=[DecoderFactory()])
            it = reader.iter_decoded_messages(topics=["/accel/raw"], log_time_order=False)
        else:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            it = reader.iter_decoded_messages(topics=["/accel/raw"])
        try:
            for schema, channel, message, pb in it:
                if schema.name != "springride.AccelSample":
                    print(f"unexpected schema {schema.name}", file=sys.stderr)
                    return 1
                if last_seq is not None and pb.seq != last_seq + 1:
                    print(f"seq {pb.seq} after {last_seq}", file=sys.stderr)
                    return 1
                want = pb.seq * 0.001 - 2.5
                if pb.az_mps2 != want:
                    print(f"seq {pb.seq}: az {pb.az_mps2!r} != {want!r}", file=sys.stderr)
                    return 1
                # Lean recordings leave the host time out (it is the log time) and carry the
                # DAQ time as the publish time; full ones carry both in the payload.
                if pb.HasField("host_time_ns") and message.log_time != pb.host_time_ns:
                    print(f"seq {pb.seq}: log_time {message.log_time} != host {pb.host_time_ns}",
                          file=sys.stderr)
                    return 1
                if pb.daq_time_in_publish_time:
                    daq_us = message.publish_time // 1000
                    if pb.HasField("daq_time_us") or message.publish_time % 1000:
                        print(f"seq {pb.seq}: lean sample with daq_time_us or a publish time "
                              f"{message.publish_time} not in whole us", file=sys.stderr)
                        return 1
                else:
                    daq_us = pb.daq_time_us
                if daq_us != pb.seq * 1000:
                    print(f"seq {pb.seq}: DAQ time {daq_us} us != seq * 1000", file=sys.stderr)
                    return 1
                last_seq = pb.seq
                count += 1
        except Exception as e:  # only acceptable at the end of a truncated file
            if not truncated:
                raise
            ended_with = repr(e)
    if count != expected:
        print(f"decoded {count} samples, expected {expected}", file=sys.stderr)
        return 1
    print(f"OK {count} samples" + (f" (reader stopped: {ended_with})" if ended_with else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
