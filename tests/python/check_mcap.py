"""Independent reader check: decode every channel of a chanmix recording with the
Python `mcap` and `msgpack` packages and check each message against the channel's
JSON Schema (required fields and JSON types, array lengths n x D). The optional
Foxglove channel (JSON messages, Foxglove's own schema) is validated with the
`jsonschema` package against schemas/foxglove/.

Usage: python check_mcap.py FILE [SCHEMA_DIR]
Prints one summary line per topic and 'ok'; exits non-zero on any problem.
"""
import json
import os
import sys

import msgpack
from mcap.reader import make_reader

TYPES = {
    "integer": lambda v: isinstance(v, int) and not isinstance(v, bool),
    "number": lambda v: isinstance(v, (int, float)) and not isinstance(v, bool),
    "string": lambda v: isinstance(v, str),
    "array": lambda v: isinstance(v, list),
    "object": lambda v: isinstance(v, dict),
}


def check(value, schema, where):
    t = schema.get("type")
    if t and not TYPES[t](value):
        raise AssertionError(f"{where}: expected {t}, got {type(value).__name__}")
    if t == "object":
        for k in schema.get("required", []):
            if k not in value:
                raise AssertionError(f"{where}: missing field {k}")
        for k, sub in schema.get("properties", {}).items():
            if k in value:
                check(value[k], sub, f"{where}.{k}")
    if t == "array" and "items" in schema:
        for i, item in enumerate(value[:1000]):
            check(item, schema["items"], f"{where}[{i}]")
    if "enum" in schema and value not in schema["enum"]:
        raise AssertionError(f"{where}: {value} not in {schema['enum']}")


def check_foxglove(schema, channel, message, js, schema_dir):
    import jsonschema

    assert channel.message_encoding == "json", channel.message_encoding
    assert schema.name == "foxglove.PointCloud", schema.name
    if schema_dir:
        with open(os.path.join(schema_dir, "foxglove", "PointCloud.json")) as sf:
            assert json.load(sf) == js, "schema of /foxglove/particles differs from the vendored one"
    msg = json.loads(message.data)
    jsonschema.validate(msg, js)
    assert msg["step"] % (1 << 32) == message.sequence, "sequence = step"
    t = msg["timestamp"]
    assert t["sec"] * 1_000_000_000 + t["nsec"] == message.log_time, "log_time = timestamp"


def main():
    path = sys.argv[1]
    schema_dir = sys.argv[2] if len(sys.argv) > 2 else None
    counts = {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        assert header.profile == "chanmix", header.profile
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        assert "chanmix.run" in meta, meta.keys()
        run = meta["chanmix.run"]
        dim = int(run["dim"])
        atts = {a.name: a for a in reader.iter_attachments()}
        assert "config.toml" in atts, atts.keys()
        for schema, channel, message in reader.iter_messages():
            assert schema.encoding == "jsonschema", schema.encoding
            js = json.loads(schema.data)
            if channel.topic == "/foxglove/particles":
                check_foxglove(schema, channel, message, js, schema_dir)
                counts[channel.topic] = counts.get(channel.topic, 0) + 1
                continue
            assert channel.message_encoding == "msgpack", channel.message_encoding
            if schema_dir:
                name = channel.topic.strip("/") + ".json"
                with open(os.path.join(schema_dir, name)) as sf:
                    assert json.load(sf) == js, f"schema of {channel.topic} differs from {name}"
            msg = msgpack.unpackb(message.data, raw=False)
            check(msg, js, channel.topic)
            assert msg["step"] % (1 << 32) == message.sequence, "sequence = step"
            assert abs(msg["time"] * 1e9 - message.log_time) <= 1, "log_time = time in ns"
            if channel.topic == "/particles":
                n = len(msg["id"])
                assert len(msg["pos"]) == n * dim and len(msg["vel"]) == n * dim
            if channel.topic == "/checkpoint":
                n = len(msg["id"])
                assert len(msg["acc"]) == n * dim
                assert msg["dim"] == dim
            if channel.topic == "/slices":
                boxes = 1
                for g in msg["grid"]:
                    boxes *= g
                assert len(msg["counts1"]) == boxes == len(msg["counts2"])
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    for t in ["/particles", "/tracers", "/slices", "/diagnostics", "/checkpoint"]:
        assert counts.get(t, 0) > 0, f"no messages on {t}"
        print(f"{t} {counts[t]}")
    if "/foxglove/particles" in counts:
        print(f"/foxglove/particles {counts['/foxglove/particles']} valid against Foxglove's schema")
    print("ok")


if __name__ == "__main__":
    main()
