"""Re-encodes a chanmix recording with the Python `mcap` writer and `msgpack`,
changing one field of one message: mutants of the mutation campaign
(tests/mutations.rs) whose every CRC is valid, written by another tool.

Usage: python reencode.py IN OUT SEED
Prints what it changed.
"""
import math
import random
import sys

import msgpack
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer


def mutate(obj, rng):
    """Changes one field of a decoded message; returns a description."""
    keys = [k for k in obj if k != "step"] or ["step"]
    k = rng.choice(keys)
    v = obj[k]
    if isinstance(v, list) and v:
        op = rng.choice(["pop", "odd", "swap", "append"])
        if op == "pop":
            v.pop()
        elif op == "append":
            v.append(v[-1])
        elif op == "swap" and len(v) > 1:
            i = rng.randrange(len(v) - 1)
            v[i], v[i + 1] = v[i + 1], v[i]
        else:
            i = rng.randrange(len(v))
            v[i] = math.nan if isinstance(v[i], float) else 3
        return f"{k}: {op}"
    if isinstance(v, bool):
        obj[k] = not v
    elif isinstance(v, int):
        obj[k] = v + rng.choice([1, -1 if v > 0 else 2, 1 << 40])
    elif isinstance(v, float):
        obj[k] = rng.choice([v * 2.0, -v, math.inf, v + 1e-12])
    elif isinstance(v, str):
        obj[k] = v + "x"
    elif isinstance(v, dict):
        return "nested: " + mutate(v, rng)
    return f"{k}: changed"


def main():
    src, dst, seed = sys.argv[1], sys.argv[2], int(sys.argv[3])
    rng = random.Random(seed)
    with open(src, "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        metadata = list(reader.iter_metadata())
        attachments = list(reader.iter_attachments())
        messages = list(reader.iter_messages(log_time_order=False))
    k = rng.randrange(len(messages))
    with open(dst, "wb") as out:
        w = Writer(out, compression=CompressionType.NONE, enable_data_crcs=True)
        w.start(profile=header.profile, library=header.library)
        for m in metadata:
            w.add_metadata(m.name, m.metadata)
        for a in attachments:
            w.add_attachment(a.log_time, a.create_time, a.name, a.media_type, a.data)
        schemas, channels = {}, {}
        what = ""
        for i, (schema, channel, message) in enumerate(messages):
            if schema.id not in schemas:
                schemas[schema.id] = w.register_schema(schema.name, schema.encoding, schema.data)
            if channel.id not in channels:
                channels[channel.id] = w.register_channel(
                    channel.topic, channel.message_encoding, schemas[schema.id], channel.metadata
                )
            data = message.data
            if i == k:
                obj = msgpack.unpackb(data, raw=False)
                what = f"{channel.topic} #{i}: " + mutate(obj, rng)
                data = msgpack.packb(obj, use_bin_type=True)
            w.add_message(
                channels[channel.id], message.log_time, data, message.publish_time, message.sequence
            )
        w.finish()
    print(what)


if __name__ == "__main__":
    main()
