"""Run by ParaView's own interpreter (`pvpython`, Debian's python3-paraview):
opens a chanmix .pvd with ParaView's PVD reader, plays it through its time
steps as the GUI does, and dumps what ParaView holds at each one as JSON, for
check_export.py (whose interpreter has the recording's readers) to compare
with the recording bit for bit. Python's json writes floats with repr, so
every f64 survives the trip exactly.

    pvpython paraview_dump.py FILE.pvd OUT.json"""

import json
import sys

from paraview import servermanager
from paraview.simple import PVDReader


def column(array, n, width):
    if width == 1:
        return [array.GetValue(i) for i in range(n)]
    return [list(array.GetTuple(i)) for i in range(n)]


def main():
    pvd, out = sys.argv[1:3]
    reader = PVDReader(FileName=pvd)
    times = list(reader.TimestepValues)
    frames = []
    for t in times:
        reader.UpdatePipeline(t)
        grid = servermanager.Fetch(reader)
        n = grid.GetNumberOfPoints()
        pd = grid.GetPointData()
        frame = {
            "time": t,
            "class": grid.GetClassName(),
            "points": [list(grid.GetPoint(i)) for i in range(n)],
            "point_type": grid.GetPoints().GetData().GetDataTypeAsString(),
            "cells": grid.GetNumberOfCells(),
        }
        for k in range(pd.GetNumberOfArrays()):
            a = pd.GetArray(k)
            frame[a.GetName()] = column(a, n, a.GetNumberOfComponents())
        frames.append(frame)
    with open(out, "w") as f:
        json.dump({"arrays": reader.PointData.keys(), "times": times, "frames": frames}, f)
    print(f"paraview read {len(times)} time steps")


if __name__ == "__main__":
    main()
