"""Benchmarks of the SAF build and of waypoint sampling + candidate scoring; `python -m afi_bt.bench_numerics`."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from afi_bt.afi.rollback import select_rollback_point
from afi_bt.afi.scorer import score_candidates
from afi_bt.afi.waypoints import sample_waypoints
from afi_bt.kinematics.piper_description import PIPER_HOME_RAD, PIPER_JOINT_LIMITS_RAD
from afi_bt.kinematics.piper_kinematics import PiperKinematics
from afi_bt.saf.field import AffordanceField, auto_coarse_factor, build_saf
from afi_bt.saf.reference import build_reference_saf
from afi_bt.saf.scene import SceneGeometry, scene_from_depth
from afi_bt.saf.synthetic import SyntheticFrame, render_tabletop, tabletop_grid
from afi_bt.types import FloatArray

#: The DESIGN.md targets, ms (medians on the 2-core CPU machine).
SAF_TARGET_MS = {64: 8.0, 100: 25.0}
SAF_MIN_SPEEDUP = 4.0
SAMPLING_SCORING_TARGET_MS = 2.0

#: An EEF position above the table, as during an approach.
BENCH_EEF_M = np.array([0.30, 0.0, 0.25])


def _times_ms(fn: Callable[[], object], repeats: int, warmup: int = 2) -> list[float]:
    for _ in range(warmup):
        fn()
    out = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        out.append((time.perf_counter() - start) * 1e3)
    return out


def _summary(times: list[float]) -> dict[str, float]:
    arr = np.asarray(times)
    return {
        "median_ms": round(float(np.median(arr)), 3),
        "min_ms": round(float(arr.min()), 3),
        "p90_ms": round(float(np.percentile(arr, 90)), 3),
    }


def _default_subfields() -> list[tuple[float, Any]]:
    """Target guidance and obstacle avoidance (weights 1, 1) with default parameters, through the registry."""
    # The engine reaches the built-in subfields the way any caller does: by registered name.
    from afi_bt.registry import default_registry

    registry = default_registry()
    return [
        (1.0, registry.create("subfield", "target_guidance")),
        (1.0, registry.create("subfield", "obstacle_avoidance")),
    ]


def _scene(frame: SyntheticFrame) -> SceneGeometry:
    return scene_from_depth(
        frame.depth_m,
        frame.intrinsics,
        frame.camera_to_base,
        frame.masks["carrot"],
        eef_position_m=BENCH_EEF_M,
    )


def bench_saf(
    resolution: int = 100, repeats: int = 20, smoothing_sigma_vox: float = 2.0, seed: int = 0
) -> dict[str, Any]:
    """Time the SAF build (640x480 depth + target mask -> queryable field) against the VoxPoser-style reference.

    The timed build is `scene_from_depth` (back-projection: scene every 2nd pixel, target every pixel) plus
    `build_saf` with target guidance and obstacle avoidance. Also timed: the same build computed directly on
    the full grid (coarse_factor 1) and the reference. Fidelity: how far the default build is from the
    direct one, and where each puts its minimum relative to the target centroid.
    """
    frame = render_tabletop(seed=seed)
    grid = tabletop_grid(resolution)
    subfields = _default_subfields()

    def fast() -> AffordanceField:
        return build_saf(_scene(frame), grid, subfields, smoothing_sigma_vox)

    def direct() -> AffordanceField:
        return build_saf(_scene(frame), grid, subfields, smoothing_sigma_vox, coarse_factor=1)

    def reference() -> AffordanceField:
        return build_reference_saf(
            frame.depth_m, frame.intrinsics, frame.camera_to_base, frame.masks["carrot"], grid
        )

    fast_times = _times_ms(fast, repeats)
    reference_times = _times_ms(reference, max(3, repeats // 4), warmup=1)
    direct_times = _times_ms(direct, max(3, repeats // 4), warmup=1)
    scene = _scene(frame)
    scene_times = _times_ms(lambda: _scene(frame), repeats)
    fast_field, direct_field = fast(), direct()
    difference = np.abs(fast_field.cost_vox - direct_field.cost_vox)
    centroid = scene.target_centroid_m
    assert centroid is not None
    out: dict[str, Any] = {"resolution": resolution, "repeats": repeats, **_summary(fast_times)}
    reference_median = float(np.median(reference_times))
    out.update(
        {
            "reference_median_ms": round(reference_median, 3),
            "speedup": round(reference_median / out["median_ms"], 2),
            "direct_median_ms": round(float(np.median(direct_times)), 3),
            "backprojection_median_ms": round(float(np.median(scene_times)), 3),
            "coarse_factor": auto_coarse_factor(grid, smoothing_sigma_vox),
            "smoothing_sigma_vox": smoothing_sigma_vox,
            "scene_points": len(scene.scene_points_m),
            "target_points": len(scene.target_points_m),
            "max_abs_diff_vs_direct": round(float(difference.max()), 4),
            "mean_abs_diff_vs_direct": round(float(difference.mean()), 5),
            "argmin_to_target_centroid_m": round(
                float(np.linalg.norm(fast_field.argmin_position_m() - centroid)), 4
            ),
            "direct_argmin_to_target_centroid_m": round(
                float(np.linalg.norm(direct_field.argmin_position_m() - centroid)), 4
            ),
            "target_ms": SAF_TARGET_MS.get(resolution),
        }
    )
    target = SAF_TARGET_MS.get(resolution)
    if target is not None:
        meets = out["median_ms"] <= target
        if resolution == 100:
            meets = meets and out["speedup"] >= SAF_MIN_SPEEDUP
        out["meets_target"] = bool(meets)
    return out


def _random_chunks(n: int, k: int, h: int, rng: np.random.Generator) -> FloatArray:
    """(n, k, h, 7) smooth joint trajectories from near home, as a flow policy's chunks look, within limits."""
    start = PIPER_HOME_RAD + rng.normal(0.0, 0.1, size=(n, 1, 1, 6))
    steps = rng.normal(0.0, 0.01, size=(n, k, h, 6))
    joints = start + np.cumsum(steps, axis=2)
    joints = np.clip(joints, PIPER_JOINT_LIMITS_RAD[:, 0], PIPER_JOINT_LIMITS_RAD[:, 1])
    gripper = np.full((n, k, h, 1), 0.05)
    return np.concatenate([joints, gripper], axis=-1)


def _fk_backends() -> dict[str, Callable[[FloatArray], FloatArray]]:
    return {f"piper_kinematics_{b}": PiperKinematics(backend=b).forward_positions for b in ("numpy", "torch")}


def bench_sampling_scoring(
    n: int = 10, k: int = 8, h: int = 50, repeats: int = 50, resolution: int = 100, seed: int = 0
) -> dict[str, Any]:
    """Time waypoint sampling (N lowest-cost, separated) + scoring of N x K chunks of H steps (FK + queries).

    Timed per backend: `sample_waypoints` (1024 candidates, r = 0.1 m) then `score_candidates` with one
    batched FK call for all N*K*H configurations, with PiperKinematics' numpy and torch backends.
    "median_ms" is the numpy backend's (what the trees use).
    """
    frame = render_tabletop(seed=seed)
    grid = tabletop_grid(resolution)
    field = build_saf(_scene(frame), grid, _default_subfields(), 2.0)
    rng = np.random.default_rng(seed)
    chunks = _random_chunks(n, k, h, rng)
    history = PiperKinematics().forward_positions(chunks[0, 0, :, :6])
    centre = select_rollback_point(history, field).position_m
    out: dict[str, Any] = {"n": n, "k": k, "h": h, "repeats": repeats, "configurations": n * k * h}
    for name, fk in _fk_backends().items():
        fk_fn = fk

        def run(fk_fn: Callable[[FloatArray], FloatArray] = fk_fn) -> None:
            waypoints = sample_waypoints(
                field, centre, 0.10, n, np.random.default_rng(seed), min_separation_m=0.02
            )
            assert len(waypoints) == n
            score_candidates(chunks, fk_fn, field, PIPER_JOINT_LIMITS_RAD)

        summary = _summary(_times_ms(run, repeats, warmup=3))

        def fk_only(fk_fn: Callable[[FloatArray], FloatArray] = fk_fn) -> None:
            fk_fn(chunks[..., :6])

        summary["fk_median_ms"] = _summary(_times_ms(fk_only, repeats))["median_ms"]
        out[name] = summary
    headline = "piper_kinematics_numpy"
    median = out[headline]["median_ms"]
    out.update({"median_ms": median, "headline_fk": headline, "target_ms": SAMPLING_SCORING_TARGET_MS})
    # PiperKinematics takes its float64 cos/sin from torch; with several torch threads on a busy 2-core
    # machine the interleaved calls were measured 15x slower, so say how many threads this run had.
    if "torch" in sys.modules:
        out["torch_num_threads"] = int(sys.modules["torch"].get_num_threads())
    out["meets_target"] = bool(median <= SAMPLING_SCORING_TARGET_MS)
    return out


def run_all(repeats: int = 20) -> dict[str, Any]:
    """Every numerics benchmark, as one JSON-ready dict."""
    return {
        "cpu_count": os.cpu_count(),
        "note": "medians on a shared CPU: other processes running at the same time inflate them",
        "saf_64": bench_saf(64, repeats),
        "saf_100": bench_saf(100, repeats),
        "sampling_scoring": bench_sampling_scoring(repeats=max(repeats, 50)),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=20, help="timed runs per measurement (after warm-up)")
    args = parser.parse_args(argv)
    print(json.dumps(run_all(args.repeats), indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
