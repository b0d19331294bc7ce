"""The paper's packer: ESyS-Particle's RandomBoxPacker. Runs under Debian's /usr/bin/python3.

Usage: /usr/bin/python3 esys_random_box.py LX LY LZ RMIN RMAX OUT.csv   (all lengths in metres)

The packer works in millimetres, as in engines.md (minRadius=1, maxRadius=5, box 50 for the paper's
cube), so that the same arguments reproduce the same, deterministic packing.
"""
import sys

from esys.lsm.geometry import RandomBoxPacker
from esys.lsm.util import BoundingBox, Vec3

MM = 1000.0
lx, ly, lz, rmin, rmax = (float(a) * MM for a in sys.argv[1:6])
out = sys.argv[6]
packer = RandomBoxPacker(
    minRadius=rmin,
    maxRadius=rmax,
    cubicPackRadius=rmax,
    maxInsertFails=1000,
    bBox=BoundingBox(Vec3(0, 0, 0), Vec3(lx, ly, lz)),
    circDimList=[False, False, False],
    tolerance=1e-5,
)
packer.generate()
with open(out, "w") as f:
    f.write("x,y,z,r\n")
    for sphere in packer.getSimpleSphereCollection():
        c = sphere.getCentre()
        f.write("%r,%r,%r,%r\n" % (c[0] / MM, c[1] / MM, c[2] / MM, sphere.getRadius() / MM))
