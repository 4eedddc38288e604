"""Band width of a hex / oct face imprint vs normal force and the corpus's +-0.1 deg roll (PRISM_TILT_DEG)."""
import numpy as np
from sim.tactile.config import TactileSensorParams
from sim.tactile.corpus import ContactSpec, _axis_frame, _T, contact_of
P = TactileSensorParams()
ys, xs = np.mgrid[0:30, 0:40] * 0.8
def width(p, frac=0.3):  # extent across the band of cells above frac * peak
    m = p > frac * p.max(); return (ys[m].max() - ys[m].min()) + 0.8
for sides in (6, 8):
    for roll in (0.0, 0.05, 0.1):
        row = []
        for fn in (0.3, 1.0, 3.0, 10.0):
            R = _axis_frame(0.0, 0.0, np.deg2rad(roll))  # axis along pad x: the band spans pad y (24 mm)
            spec = ContactSpec("hex" if sides == 6 else "oct", {"type": "prism", "sides": sides, "across_flats": 0.03, "half_height": 0.06},
                               _T(R, [0, 0, 0.015]), np.array([fn, 0, 0]), P.gel)
            row.append(width(contact_of(spec, P).force_field[0]))
        print(f"{sides}-gon roll {roll:.2f} deg: width mm at 0.3/1/3/10 N:", np.round(row, 1))
