"""Time grids of the flow, from t = 0 (noise) to t = 1 (data), as float32 host arrays."""
from __future__ import annotations

import numpy as np


def uniform(num_steps: int) -> np.ndarray:
    """(num_steps + 1,) float32 k / num_steps: the paper's grid (Sec. 3.3), ending exactly at 1."""
    return (np.arange(int(num_steps) + 1, dtype=np.float64) / int(num_steps)).astype(np.float32)


def linspace(num_points: int) -> np.ndarray:
    """(num_points,) float32 torch.linspace(0, 1, num_points): the release's saved times."""
    # torch.linspace fills from both ends (start + k step for the first half, end - (n-1-k) step
    # for the second) with a float32 step and float64-exact products; numpy's linspace differs
    # from it by an ulp at some points.
    k = np.arange(num_points, dtype=np.float64)
    step = float(np.float32(1.0) / np.float32(num_points - 1))
    grid = np.where(k < num_points // 2, k * step, 1.0 - (num_points - 1 - k) * step)
    return grid.astype(np.float32)
