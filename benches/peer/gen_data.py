#!/usr/bin/env python3
"""Write a LAMMPS data file (atom_style sphere) for the chanmix peer benchmark.

Random sequential placement of N equal spheres of radius r without overlap
(centres >= r from the y (and z) walls, periodic in x), written in spatial
order (as after LAMMPS's periodic atom sort), plus velocities
u_mean*e_x + Gaussian fluctuations of std sigma per component (vz = 0 in 2D).
Standard library only; deterministic for a given seed.

usage: gen_data.py DIM N Lx Ly Lz R UMEAN SIGMA SEED OUT
       (Lz is ignored in 2D, where the box is [-R, R] in z)
"""
import math
import random
import sys


def main():
    if len(sys.argv) != 11:
        sys.exit(__doc__)
    dim = int(sys.argv[1])
    n = int(sys.argv[2])
    lx, ly, lz, r, umean, sigma = map(float, sys.argv[3:9])
    seed = int(sys.argv[9])
    out = sys.argv[10]
    rng = random.Random(seed)
    d = 2.0 * r
    d2 = d * d
    # cell grid with cells >= d: only the 3x3(x3) neighbourhood can overlap
    nx = max(1, int(lx / d))
    ny = max(1, int(ly / d))
    nz = max(1, int(lz / d)) if dim == 3 else 1
    cx, cy, cz = lx / nx, ly / ny, (lz / nz if dim == 3 else 1.0)
    grid = {}
    pos = []
    tries = 0
    max_tries = 1000 * n
    while len(pos) < n:
        tries += 1
        if tries > max_tries:
            sys.exit("gen_data.py: could not place %d particles (placed %d)" % (n, len(pos)))
        x = rng.random() * lx
        y = r + rng.random() * (ly - d)
        z = (r + rng.random() * (lz - d)) if dim == 3 else 0.0
        ix = min(int(x / cx), nx - 1)
        iy = min(int(y / cy), ny - 1)
        iz = min(int(z / cz), nz - 1) if dim == 3 else 0
        ok = True
        for ddx in (-1, 0, 1):
            jx = (ix + ddx) % nx
            for jy in range(iy - 1, iy + 2):
                if jy < 0 or jy >= ny:
                    continue
                for jz in (range(iz - 1, iz + 2) if dim == 3 else (0,)):
                    if jz < 0 or jz >= nz:
                        continue
                    for k in grid.get((jx, jy, jz), ()):
                        px, py, pz = pos[k]
                        dx = x - px
                        dx -= lx * round(dx / lx)
                        dy = y - py
                        dz = z - pz
                        if dx * dx + dy * dy + dz * dz < d2:
                            ok = False
                            break
                    if not ok:
                        break
                if not ok:
                    break
            if not ok:
                break
        if ok:
            grid.setdefault((ix, iy, iz), []).append(len(pos))
            pos.append((x, y, z))
    # write atoms in spatial (cell) order, as LAMMPS's periodic atom sort would
    # leave them, so that the timed run does not start from a random memory order
    pos.sort(key=lambda p: (min(int(p[2] / cz), nz - 1), min(int(p[1] / cy), ny - 1), p[0]))
    vel = []
    for _ in range(n):
        vx = umean + rng.gauss(0.0, sigma)
        vy = rng.gauss(0.0, sigma)
        vz = rng.gauss(0.0, sigma) if dim == 3 else 0.0
        vel.append((vx, vy, vz))
    zlo, zhi = (0.0, lz) if dim == 3 else (-r, r)
    # density column: placeholder, the input script sets the mass explicitly
    rho = 3000.0
    with open(out, "w") as f:
        f.write("chanmix peer benchmark: dim=%d N=%d seed=%d\n\n" % (dim, n, seed))
        f.write("%d atoms\n1 atom types\n\n" % n)
        f.write("0 %r xlo xhi\n0 %r ylo yhi\n%r %r zlo zhi\n\n" % (lx, ly, zlo, zhi))
        f.write("Atoms # sphere\n\n")
        for i, (x, y, z) in enumerate(pos):
            f.write("%d 1 %r %r %r %r %r\n" % (i + 1, d, rho, x, y, z))
        f.write("\nVelocities\n\n")
        for i, (vx, vy, vz) in enumerate(vel):
            f.write("%d %r %r %r 0 0 0\n" % (i + 1, vx, vy, vz))
    sys.stderr.write("gen_data.py: placed %d particles in %d tries -> %s\n" % (n, tries, out))


if __name__ == "__main__":
    main()
