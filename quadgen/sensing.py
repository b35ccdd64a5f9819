"""Range-limited omnidirectional sensor (paper A.3, DESIGN §2).

An obstacle i is sensed when

* ``mode="center"`` (the paper): ‖x − x_o,i‖ ≤ r_s, the distance to its centre;
* ``mode="surface"``: ‖x − x_o,i‖ − radius_i ≤ r_s, the distance to its surface (a large sphere
  is seen earlier).

:class:`RangeSensor` works on both obstacle representations the controller accepts and returns
the same kind: a list of :class:`~quadgen.types.Obstacle` → the sensed sublist; an (N, 12)
kernel-row array → the sensed rows (a new C-contiguous array; ``indices`` tells which).
"""
from __future__ import annotations

import numpy as np

from .types import Obstacle, obstacle_rows

__all__ = ["RangeSensor", "sensed_mask"]


def sensed_mask(x, rows, range_, mode="center"):
    """(N,) bool: which kernel rows (N, 12) are within range of position x."""
    rows = np.asarray(rows, dtype=float)
    if rows.ndim != 2 or rows.shape[1] != 12:
        raise ValueError(f"obstacle rows must have shape (N, 12), got {rows.shape}")
    d = rows[:, 0:3] - np.asarray(x, dtype=float)
    d2 = np.einsum("ij,ij->i", d, d)
    if mode == "center":
        return d2 <= range_ * range_
    if mode == "surface":
        return np.sqrt(d2) - np.sqrt(np.maximum(rows[:, 9], 0.0)) <= range_
    raise ValueError(f"unknown sensing mode {mode!r}; choose 'center' or 'surface'")


class RangeSensor:
    """The sensor of ``Params.sensing`` (or explicit ``range``/``mode``)."""

    def __init__(self, params=None, *, range=None, mode=None):
        if params is not None:
            range = params.sensing.range if range is None else range
            mode = params.sensing.mode if mode is None else mode
        self.range = 2.0 if range is None else float(range)
        self.mode = "center" if mode is None else mode
        if not self.range > 0.0:
            raise ValueError(f"sensing range must be > 0, got {self.range}")
        if self.mode not in ("center", "surface"):
            raise ValueError(f"unknown sensing mode {self.mode!r}; choose 'center' or 'surface'")
        self.indices = np.zeros(0, dtype=int)

    def __call__(self, x, obstacles):
        """The sensed subset of ``obstacles`` (same representation), seen from position x."""
        if isinstance(obstacles, np.ndarray):
            mask = sensed_mask(x, obstacles, self.range, self.mode)
            self.indices = np.flatnonzero(mask)
            return np.ascontiguousarray(obstacles[mask], dtype=float)
        obstacles = list(obstacles)
        if not obstacles:
            self.indices = np.zeros(0, dtype=int)
            return []
        for o in obstacles:
            if not isinstance(o, Obstacle):
                raise TypeError(f"expected quadgen.Obstacle, got {type(o).__name__}")
        mask = sensed_mask(x, obstacle_rows(obstacles), self.range, self.mode)
        self.indices = np.flatnonzero(mask)
        return [obstacles[i] for i in self.indices]
