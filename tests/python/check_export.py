"""Reads chanmix exports with third-party readers and compares them with the
recording's own /particles frames (read with the python `mcap` and `msgpack`
packages), bit for bit where the format keeps f64.

    check_export.py RECORDING xyz FILE.xyz [STEPS]
    check_export.py RECORDING vtu FILE.pvd [STEPS]
    check_export.py RECORDING paraview DUMP.json [STEPS]
    check_export.py RECORDING foxglove FILE.mcap SCHEMA_DIR [STEPS]
    check_export.py RECORDING foxglove RECORDING SCHEMA_DIR [STEPS]

The paraview form checks what ParaView itself read from a .pvd, dumped by
paraview_dump.py under `pvpython`. The last form checks the recording's own /foxglove/particles channel
(record.foxglove = true) against its /particles frames.

STEPS is a comma-separated list of the steps the export must hold (default:
every recorded frame). Frames the recording does not hold (a re-simulated
export) are checked for count and time only, and reported.
Prints one line per check and "ok"."""

import base64
import json
import math
import os
import struct
import sys
import xml.etree.ElementTree as ET

import msgpack
from mcap.reader import make_reader


def recorded(path):
    frames = {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        run = {m.name: m.metadata for m in reader.iter_metadata()}["chanmix.run"]
        dim = int(run["dim"])
        for _, channel, message in reader.iter_messages(topics=["/particles"]):
            m = msgpack.unpackb(message.data, raw=False)
            frames[m["step"]] = m
    return dim, frames


def xyz3(flat, dim, i):
    return [flat[i * dim + k] if k < dim else 0.0 for k in range(3)]


def compare_exact(name, got, want):
    assert got == want, f"{name}: {got!r} != {want!r}"


def check_xyz(dim, frames, path, steps):
    import ase.io

    images = ase.io.read(path, index=":", format="extxyz")
    compare_exact("frame count", len(images), len(steps))
    exact = 0
    for atoms, step in zip(images, steps):
        compare_exact("Step", int(atoms.info["Step"]), step)
        m = frames.get(step)
        if m is None:
            continue
        compare_exact(f"Time at {step}", float(atoms.info["Time"]), m["time"])
        n = len(m["id"])
        compare_exact(f"count at {step}", len(atoms), n)
        compare_exact(f"ids at {step}", [int(x) for x in atoms.arrays["id"]], m["id"])
        compare_exact(
            f"type at {step}", [int(x) for x in atoms.arrays["type"]], m["species"]
        )
        pos = atoms.get_positions()
        vel = atoms.arrays["velo"]
        for i in range(n):
            compare_exact(f"pos[{i}] at {step}", [float(x) for x in pos[i]], xyz3(m["pos"], dim, i))
            compare_exact(f"velo[{i}] at {step}", [float(x) for x in vel[i]], xyz3(m["vel"], dim, i))
        cell = atoms.get_cell()
        assert cell[0][0] > 0 and cell[1][1] > 0 and cell[2][2] > 0, cell
        exact += 1
    print(f"xyz: {len(images)} frames read by ase, {exact} equal to the recording bit for bit")
    check_ovito(dim, frames, path, steps)


def within_ulp(a, b):
    return a == b or abs(a - b) <= math.ulp(b)


def check_ovito(dim, frames, path, steps):
    """OVITO's text parser is not correctly rounded: it reads some of the
    shortest round-trip decimals 1 ulp off (e.g. 1.4295528120271315e-05 as
    ...317e-05), where ASE and Python read them exactly. So positions and
    velocities are checked to within 1 ulp here, and the count of values
    that OVITO read inexactly is reported."""
    from ovito.io import import_file

    pipeline = import_file(path)
    compare_exact("ovito frame count", pipeline.source.num_frames, len(steps))
    frames_checked = 0
    values = 0
    off_by_one_ulp = 0
    for k, step in enumerate(steps):
        d = pipeline.compute(k)
        compare_exact(f"ovito Step at frame {k}", int(d.attributes["Step"]), step)
        m = frames.get(step)
        if m is None:
            continue
        assert within_ulp(float(d.attributes["Time"]), m["time"]), f"ovito Time at {step}"
        p = d.particles
        compare_exact(f"ovito ids at {step}", [int(x) for x in p["Particle Identifier"][...]], m["id"])
        compare_exact(f"ovito types at {step}", [int(x) for x in p["Particle Type"][...]], m["species"])
        pos = p.positions[...]
        vel = p["Velocity"][...]
        for i in range(len(m["id"])):
            for got, want, what in [(pos[i], xyz3(m["pos"], dim, i), "pos"), (vel[i], xyz3(m["vel"], dim, i), "velocity")]:
                for g, w in zip([float(x) for x in got], want):
                    assert within_ulp(g, w), f"ovito {what}[{i}] at {step}: {g!r} != {w!r}"
                    values += 1
                    off_by_one_ulp += g != w
        frames_checked += 1
    print(
        f"xyz: {len(steps)} frames read by ovito, {frames_checked} equal to the recording "
        f"within 1 ulp ({off_by_one_ulp} of {values} values 1 ulp off, ids and types exact)"
    )


def check_vtu(dim, frames, path, steps):
    import meshio

    root = ET.parse(path).getroot()
    assert root.get("type") == "Collection", root.get("type")
    sets = root.find("Collection").findall("DataSet")
    compare_exact("frame count", len(sets), len(steps))
    base = os.path.dirname(path)
    exact = 0
    for ds, step in zip(sets, steps):
        mesh = meshio.read(os.path.join(base, ds.get("file")))
        t = float(ds.get("timestep"))
        compare_exact(f"TimeValue at {step}", float(mesh.field_data["TimeValue"][0]), t)
        compare_exact(f"Step at {step}", int(mesh.field_data["Step"][0]), step)
        m = frames.get(step)
        if m is None:
            continue
        compare_exact(f"pvd time at {step}", t, m["time"])
        n = len(m["id"])
        compare_exact(f"count at {step}", len(mesh.points), n)
        compare_exact(f"ids at {step}", [int(x) for x in mesh.point_data["id"]], m["id"])
        compare_exact(
            f"species at {step}", [int(x) for x in mesh.point_data["species"]], m["species"]
        )
        for i in range(n):
            compare_exact(
                f"point[{i}] at {step}", [float(x) for x in mesh.points[i]], xyz3(m["pos"], dim, i)
            )
            compare_exact(
                f"velocity[{i}] at {step}",
                [float(x) for x in mesh.point_data["velocity"][i]],
                xyz3(m["vel"], dim, i),
            )
        assert all(float(r) > 0 for r in mesh.point_data["radius"]), "radius"
        cells = sum(len(c.data) for c in mesh.cells)
        compare_exact(f"vertex cells at {step}", cells, n)
        exact += 1
    print(f"vtu: {len(sets)} frames read by meshio through the pvd, {exact} equal to the recording bit for bit")


def check_paraview(dim, frames, path, steps):
    with open(path) as f:
        d = json.load(f)
    for name in ["id", "species", "velocity", "radius"]:
        assert name in d["arrays"], f"ParaView lacks the point array {name}: {d['arrays']}"
    compare_exact("time step count", len(d["times"]), len(steps))
    exact = 0
    for fr, step in zip(d["frames"], steps):
        m = frames.get(step)
        if m is None:
            continue
        # The time ParaView plays the frame at is the recorded time.
        compare_exact(f"ParaView time at {step}", fr["time"], m["time"])
        compare_exact(f"grid at {step}", fr["class"], "vtkUnstructuredGrid")
        compare_exact(f"point type at {step}", fr["point_type"], "double")
        n = len(m["id"])
        compare_exact(f"count at {step}", len(fr["points"]), n)
        compare_exact(f"vertex cells at {step}", fr["cells"], n)
        compare_exact(f"ids at {step}", [int(x) for x in fr["id"]], m["id"])
        compare_exact(f"species at {step}", [int(x) for x in fr["species"]], m["species"])
        for i in range(n):
            compare_exact(f"point[{i}] at {step}", fr["points"][i], xyz3(m["pos"], dim, i))
            compare_exact(f"velocity[{i}] at {step}", fr["velocity"][i], xyz3(m["vel"], dim, i))
        assert all(r > 0 for r in fr["radius"]), "radius"
        exact += 1
    print(
        f"paraview: {len(d['times'])} time steps played by ParaView's PVD reader, {exact} equal to the recording bit for bit"
    )


def f32(x):
    return struct.unpack("<f", struct.pack("<f", x))[0]


def check_foxglove(dim, frames, path, schema_dir, steps):
    import jsonschema

    published = {}
    for name in ["PointCloud", "FrameTransform"]:
        with open(os.path.join(schema_dir, name + ".json")) as f:
            published["foxglove." + name] = json.load(f)
    counts = {}
    got_steps = []
    in_recording = os.path.samefile(path, RECORDING)
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None, "no summary section"
        for schema, channel, message in reader.iter_messages():
            if in_recording and not channel.topic.startswith("/foxglove/"):
                continue
            assert channel.message_encoding == "json", channel.message_encoding
            assert schema.encoding == "jsonschema", schema.encoding
            js = json.loads(schema.data)
            compare_exact(f"schema {schema.name}", js, published[schema.name])
            msg = json.loads(message.data)
            jsonschema.validate(msg, js)
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic != "/foxglove/particles":
                continue
            t = msg["timestamp"]
            ns = t["sec"] * 1_000_000_000 + t["nsec"]
            compare_exact("log_time", message.log_time, ns)
            data = base64.b64decode(msg["data"])
            stride = msg["point_stride"]
            n = len(data) // stride
            assert n * stride == len(data), "data is whole points"
            step = steps[len(got_steps)]
            got_steps.append(step)
            compare_exact("step field", msg["step"], step)
            if in_recording:
                compare_exact("sequence", message.sequence, step % (1 << 32))
            m = frames.get(step)
            if m is None:
                continue
            compare_exact(f"time at {step}", ns, round(m["time"] * 1e9))
            compare_exact(f"count at {step}", n, len(m["id"]))
            off = {fl["name"]: fl["offset"] for fl in msg["fields"]}
            compare_exact("fields", sorted(off), sorted(["x", "y", "z"][:dim] + ["speed", "species"]))
            compare_exact("point_stride", stride, 4 * dim + 5)
            for i in range(n):
                p = data[i * stride:(i + 1) * stride]
                xyz = [struct.unpack_from("<f", p, off[c])[0] for c in "xyz"[:dim]]
                want = [f32(m["pos"][i * dim + k] * 1e3) for k in range(dim)]
                compare_exact(f"point {i} at {step}", xyz, want)
                compare_exact(f"species {i} at {step}", p[off["species"]], m["species"][i])
                s2 = 0.0
                for k in range(dim):
                    v = m["vel"][i * dim + k]
                    s2 += v * v
                compare_exact(
                    f"speed {i} at {step}", struct.unpack_from("<f", p, off["speed"])[0], f32(s2 ** 0.5)
                )
    compare_exact("point-cloud frames", counts.get("/foxglove/particles", 0), len(steps))
    if not in_recording:
        assert counts.get("/foxglove/transforms", 0) >= 1, "no transform"
    print(f"foxglove: {counts} messages valid against the published schemas, points equal the recording")


RECORDING = None


def main():
    global RECORDING
    rec, kind, out = sys.argv[1:4]
    RECORDING = rec
    rest = sys.argv[4:]
    schema_dir = None
    if kind == "foxglove":
        schema_dir, rest = rest[0], rest[1:]
    dim, frames = recorded(rec)
    steps = [int(s) for s in rest[0].split(",")] if rest else sorted(frames)
    if kind == "xyz":
        check_xyz(dim, frames, out, steps)
    elif kind == "vtu":
        check_vtu(dim, frames, out, steps)
    elif kind == "paraview":
        check_paraview(dim, frames, out, steps)
    elif kind == "foxglove":
        check_foxglove(dim, frames, out, schema_dir, steps)
    else:
        raise SystemExit(f"unknown kind {kind}")
    print("ok")


if __name__ == "__main__":
    main()
