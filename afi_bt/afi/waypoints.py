"""Waypoint sampling: the N lowest-cost points within radius r of the rollback point, kept apart."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from afi_bt.saf.field import AffordanceField
from afi_bt.types import FloatArray


@dataclass(frozen=True)
class WaypointSet:
    """Sampled waypoints, best first.

    Attributes:
        positions_m: (N, 3) waypoint positions, m, base frame (N may be below the requested count; see
            `sample_waypoints`).
        costs: (N,) their SAF costs, ascending.
    """

    positions_m: NDArray[np.float64]
    costs: NDArray[np.float64]

    def __len__(self) -> int:
        return len(self.costs)


def sample_waypoints(
    field: AffordanceField,
    centre_m: FloatArray,
    radius_m: float,
    count: int,
    rng: np.random.Generator,
    min_separation_m: float = 0.02,
    num_candidates: int = 1024,
    z_min_m: float | None = None,
) -> WaypointSet:
    """Select `count` low-cost waypoints in the ball of `radius_m` around `centre_m` (the paper's argmin^N).

    Candidates are drawn uniformly in the ball (plus the centre itself); those outside the grid or below
    `z_min_m` are dropped. Selection is greedy non-maximum suppression: take the lowest-cost candidate, drop
    every candidate closer than `min_separation_m` to it, repeat. A plain argmin^N would put all N on the few
    candidates around the single best spot, and N probes of the same spot teach nothing new; the separation
    spreads them over the low-cost region while still taking the best available at each step. Fewer than
    `count` come back when the ball cannot hold that many points `min_separation_m` apart (or too few
    candidates survive the bounds); callers must use `len()`.

    Deterministic given the state of `rng`; ties in cost go to the earlier-drawn candidate.

    Args:
        field: the SAF.
        centre_m: (3,) the rollback point, m.
        radius_m: r, m (> 0).
        count: N, waypoints wanted (>= 1).
        rng: the caller's generator.
        min_separation_m: smallest distance between two waypoints, m (0 = plain argmin^N).
        num_candidates: how many points to draw in the ball.
        z_min_m: drop candidates below this height (e.g. table top + gripper clearance); None keeps all.
    """
    centre = np.asarray(centre_m, dtype=np.float64).reshape(3)
    if not radius_m > 0:
        raise ValueError(f"radius_m must be > 0 m, got {radius_m}")
    if count < 1 or num_candidates < 1:
        raise ValueError(f"count and num_candidates must be >= 1, got {count} and {num_candidates}")
    if not min_separation_m >= 0:
        raise ValueError(f"min_separation_m must be >= 0 m, got {min_separation_m}")
    direction = rng.normal(size=(num_candidates, 3))
    direction /= np.maximum(np.linalg.norm(direction, axis=1, keepdims=True), 1e-12)
    # Radii distributed as r * U^(1/3) fill the ball uniformly in volume.
    radius = radius_m * np.cbrt(rng.random(num_candidates))
    candidates = np.vstack([centre[None, :], centre + direction * radius[:, None]])
    keep = field.grid.contains(candidates)
    if z_min_m is not None:
        keep &= candidates[:, 2] >= z_min_m
    candidates = candidates[keep]
    if len(candidates) == 0:
        return WaypointSet(np.zeros((0, 3)), np.zeros(0))
    costs = field.query(candidates)
    order = np.argsort(costs, kind="stable")
    candidates, costs = candidates[order], costs[order]
    alive = np.ones(len(candidates), dtype=bool)
    chosen: list[int] = []
    separation2 = min_separation_m**2
    # One vectorised suppression per chosen waypoint (N of them), none per candidate.
    while len(chosen) < count:
        remaining = np.flatnonzero(alive)
        if remaining.size == 0:
            break
        best = int(remaining[0])
        chosen.append(best)
        alive[best] = False
        if separation2 > 0:
            offset = candidates - candidates[best]
            alive &= np.einsum("ij,ij->i", offset, offset) >= separation2
    picked = np.array(chosen, dtype=np.intp)
    return WaypointSet(candidates[picked], costs[picked])
