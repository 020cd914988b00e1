"""Total vertical force and centre of pressure of one insole from its cells' forces."""

from dataclasses import dataclass
import math
from typing import Sequence

import numpy as np


@dataclass(frozen=True)
class FootLoad:
    """Total force (N) and centre of pressure (m, foot frame) of one foot."""

    force_n: float
    cop_x_m: float
    cop_y_m: float


def centre_of_pressure(forces_n: Sequence[float], x_m: Sequence[float], y_m: Sequence[float],
                       min_load_n: float) -> FootLoad:
    """
    Return the force-weighted mean position of the cells.

    Below ``min_load_n`` of total force (an unloaded foot, where noise would throw the centre of
    pressure anywhere) the centre is NaN; any non-finite cell force makes everything NaN (not
    measured). Negative cell forces (noise around an unloaded cell) count as zero.
    """
    forces = np.asarray(forces_n, dtype=float)
    x = np.asarray(x_m, dtype=float)
    y = np.asarray(y_m, dtype=float)
    if not forces.shape == x.shape == y.shape:
        raise ValueError(f'{forces.size} forces for {x.size} x and {y.size} y positions')
    if not np.all(np.isfinite(forces)):
        return FootLoad(math.nan, math.nan, math.nan)
    loads = np.clip(forces, 0.0, None)
    total = float(np.sum(loads))
    if total < min_load_n or total <= 0.0:
        return FootLoad(total, math.nan, math.nan)
    return FootLoad(total, float(np.dot(loads, x) / total), float(np.dot(loads, y) / total))
