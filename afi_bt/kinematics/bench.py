"""Kinematics benchmarks (FK per backend, IK per target) as plain dicts; `python -m afi_bt.kinematics.bench`."""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from functools import partial
from typing import Any

import numpy as np

from afi_bt.kinematics.piper_description import PIPER_HOME_RAD, PIPER_JOINT_LIMITS_RAD
from afi_bt.kinematics.piper_kinematics import DType, PiperKinematics


def _median_ms(fn: Callable[[], Any], repeats: int, warmup: int = 3) -> float:
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return float(np.median(times) * 1e3)


def bench_fk(n: int = 4000, repeats: int = 50, torch_threads: tuple[int, ...] = (1, 2)) -> dict[str, float]:
    """Median ms of `forward_positions` on `n` random in-limit configurations, per backend and dtype.

    The scorer's load is N * K * H = 10 * 8 * 50 = 4,000 configurations. Keys are `numpy_float64`,
    `numpy_float32` and `torch_<dtype>_threads<t>` (pytorch-kinematics under torch.inference_mode with
    `torch.set_num_threads(t)`; the previous thread count is restored afterwards).
    """
    import torch

    rng = np.random.default_rng(0)
    q = rng.uniform(PIPER_JOINT_LIMITS_RAD[:, 0], PIPER_JOINT_LIMITS_RAD[:, 1], (n, 6))
    out: dict[str, float] = {"n": float(n)}
    dtypes: tuple[DType, ...] = ("float64", "float32")
    for dtype in dtypes:
        kin = PiperKinematics(backend="numpy", dtype=dtype)
        out[f"numpy_{dtype}"] = _median_ms(partial(kin.forward_positions, q.astype(dtype)), repeats)
    previous = torch.get_num_threads()
    try:
        for dtype in dtypes:
            kin = PiperKinematics(backend="torch", dtype=dtype)
            fk = partial(kin.forward_positions, q.astype(dtype))
            for threads in torch_threads:
                torch.set_num_threads(threads)
                out[f"torch_{dtype}_threads{threads}"] = _median_ms(fk, max(5, repeats // 5))
    finally:
        torch.set_num_threads(previous)
    return out


def bench_ik(n_targets: int = 10, repeats: int = 10) -> dict[str, float]:
    """Median ms of one batched IK call on `n_targets` reachable targets from the home pose, and per target.

    Targets are the TCP positions of random in-limit configurations (new ones each repeat), so about as
    hard as waypoints anywhere in the workspace; `reached_fraction` says how many the solver reached.
    """
    rng = np.random.default_rng(0)
    kin = PiperKinematics()
    times, reached = [], []
    for _ in range(repeats):
        q = rng.uniform(PIPER_JOINT_LIMITS_RAD[:, 0], PIPER_JOINT_LIMITS_RAD[:, 1], (n_targets, 6))
        targets = kin.forward_positions(q)
        start = time.perf_counter()
        result = kin.inverse_positions(targets, PIPER_HOME_RAD)
        times.append(time.perf_counter() - start)
        reached.append(float(result.reached.mean()))
    batch_ms = float(np.median(times) * 1e3)
    return {
        "n_targets": float(n_targets),
        "batch_ms": batch_ms,
        "per_target_ms": batch_ms / n_targets,
        "max_batch_ms": float(np.max(times) * 1e3),
        "reached_fraction": float(np.mean(reached)),
    }


def main() -> None:
    """Print both benchmarks as one JSON object."""
    print(json.dumps({"fk_ms": bench_fk(), "ik": bench_ik()}, indent=2))


if __name__ == "__main__":
    main()
