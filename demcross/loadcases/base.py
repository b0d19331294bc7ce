"""The engine-neutral description of a load case's boundary conditions, as the engines are given it.

A Boundary says whether the two platens act, which fixed side walls there are, and which spheres each
grip holds. `write(inputs)` puts it in a run's inputs/ as data (boundary.json, and grips.csv when
there are grips) for any engine driver to read; nothing in it is code.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

TOP_GRIP, BOTTOM_GRIP, FREE = 1, -1, 0


@dataclass(frozen=True)
class SideWall:
    """A fixed, frictionless plane normal to x (axis 0) or y (axis 1) that only pushes, with the wall law.

    inward = +1: the wall is at the low face and pushes toward +axis; -1: at the high face, toward -axis.
    """

    name: str  # x_low, x_high, y_low, y_high
    axis: int
    position_m: float
    inward: int

    def as_dict(self) -> dict:
        return {"name": self.name, "axis": self.axis, "position_m": self.position_m, "inward": self.inward}


@dataclass(frozen=True)
class Boundary:
    case: str
    platens: bool = True  # the two platens of today's crush act
    side_walls: tuple[SideWall, ...] = ()
    # per sphere (specimen row order): TOP_GRIP, BOTTOM_GRIP or FREE; None: no grips
    grip: np.ndarray | None = field(default=None, compare=False)
    # the faces the grips start from (z of the specimen's bottom and top faces); grips move apart from them
    grip_faces_z0: tuple[float, float] | None = None

    def params(self) -> dict:
        """The numbers and flags an engine driver reads (boundary.json)."""
        out = {"case": self.case, "platens": self.platens, "side_walls": [w.as_dict() for w in self.side_walls],
               "grips": None}
        if self.grip is not None:
            out["grips"] = {"file": "grips.csv", "top": int(np.sum(self.grip == TOP_GRIP)),
                            "bottom": int(np.sum(self.grip == BOTTOM_GRIP)),
                            "bottom_z0": self.grip_faces_z0[0], "top_z0": self.grip_faces_z0[1]}
        return out

    def write(self, inputs: Path) -> dict:
        """boundary.json (and grips.csv: row, grip with +1 top, -1 bottom, 0 free) under inputs/."""
        params = self.params()
        if self.grip is not None:
            pd.DataFrame({"row": np.arange(len(self.grip)), "grip": self.grip.astype(int)}).to_csv(
                Path(inputs) / "grips.csv", index=False)
        (Path(inputs) / "boundary.json").write_text(json.dumps(params, indent=2) + "\n")
        return params
