"""`afi bench`: the performance targets of DESIGN.md as JSON medians, each with its reference where it has one."""

from __future__ import annotations

import os
import platform
import statistics
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

TICK_TARGET_MS = 0.2
#: The paper's whole real-world protocol: 4 tasks x 5 conditions x 20 trials x (baseline, AFI) on 2 cores.
PROTOCOL_EPISODES, PROTOCOL_BUDGET_MIN = 800, 15.0

SECTIONS = ("saf", "scoring", "fk", "tick", "sim")


def bench_tick_overhead(ticks: int = 400, tree: str = "afi") -> dict[str, Any]:
    """Median time of one runner tick of `tree` (tree tick + safety filter + bookkeeping) with idle plugins.

    Every plugin of the shipped tree is swapped for its do-nothing double (afi_bt.testing.doubles): the VLA
    returns a held chunk, perception finds nothing (so the SAF update returns at once), the robot obeys
    instantly. What remains is the cost of the framework itself.
    """
    import py_trees

    from afi_bt.registry import PluginRegistry
    from afi_bt.runner import EpisodeRun
    from afi_bt.testing import doubles
    from afi_bt.treefile import apply_overrides, build_tree, load_tree
    from afi_bt.types import EpisodeSpec

    registry = PluginRegistry(extra_modules=[("afi_bt.testing.doubles", doubles)])
    definition = load_tree(tree, registry=registry)
    swaps = [f"plugins.{i}.type=double_{p.kind}" for i, p in definition.plugins.items()]
    definition = apply_overrides(definition, swaps, registry=registry)
    built = build_tree(definition, registry=registry)
    robot = next(p for i, p in built.context.plugins.items() if built.context.plugin_kinds[i] == "robot")
    py_trees.blackboard.Blackboard.clear()
    run = EpisodeRun(built.root, built.context, robot, EpisodeSpec(), max_steps=ticks + 1, watchdog_s=None)
    run.start()
    times = []
    for _ in range(ticks):
        start = time.perf_counter()
        run.tick()
        times.append((time.perf_counter() - start) * 1e3)
    run.finish()
    median = statistics.median(times[20:])
    return {
        "tree": tree,
        "behaviours": sum(1 for _ in built.root.iterate()),
        "median_ms": round(median, 4),
        "p90_ms": round(float(np.percentile(times[20:], 90)), 4),
        "target_ms": TICK_TARGET_MS,
        "meets_target": median <= TICK_TARGET_MS,
    }


def bench_episode_throughput(
    episodes: int = 3, tree: str = "expert", task: str = "place_carrot"
) -> dict[str, Any]:
    """Control steps per second and episodes per minute of `tree` on its own robot (the simulator by default)."""
    from afi_bt.episodes import load_definition, run_tree_episode
    from afi_bt.treefile import build_tree
    from afi_bt.types import EpisodeSpec

    definition = load_definition(tree)
    built = build_tree(definition)
    steps, wall, successes = 0, 0.0, 0
    for seed in range(episodes):
        result = run_tree_episode(definition, EpisodeSpec(task, "id", seed), None, built=built)
        steps += result.steps
        wall += result.wall_s
        successes += int(result.success)
    per_minute = 60.0 * episodes / wall
    return {
        "tree": tree,
        "task": task,
        "episodes": episodes,
        "successes": successes,
        "steps_per_s": round(steps / wall, 1),
        "episodes_per_min_one_process": round(per_minute, 2),
        "protocol_minutes_two_processes": round(PROTOCOL_EPISODES / (2 * per_minute), 1),
        "protocol_budget_min": PROTOCOL_BUDGET_MIN,
        "note": "the protocol figure assumes AFI episodes cost what these do; measure AFI with `afi eval`",
    }


def run_benchmarks(only: Sequence[str] | None = None, repeats: int = 30) -> dict[str, Any]:
    """Every section (or those in `only`), plus the machine they ran on."""
    unknown = set(only or ()) - set(SECTIONS)
    if unknown:
        from afi_bt.params import ParameterError

        raise ParameterError(f"unknown bench section(s) {sorted(unknown)}; sections: {', '.join(SECTIONS)}")
    wanted = set(only or SECTIONS)
    results: dict[str, Any] = {
        "machine": {
            "cpus": os.cpu_count(),
            "platform": platform.platform(),
            "python": platform.python_version(),
        }
    }
    if "saf" in wanted:
        from afi_bt.bench_numerics import bench_saf

        results["saf_64"] = bench_saf(64, repeats)
        results["saf_100"] = bench_saf(100, repeats)
    if "scoring" in wanted:
        from afi_bt.bench_numerics import bench_sampling_scoring

        results["sampling_scoring"] = bench_sampling_scoring(repeats=max(repeats, 50))
    if "fk" in wanted:
        from afi_bt.kinematics.bench import bench_fk, bench_ik

        results["fk_4000"] = bench_fk(repeats=max(repeats, 30))
        results["ik_10"] = bench_ik()
    if "tick" in wanted:
        results["tick"] = bench_tick_overhead()
    if "sim" in wanted:
        results["sim"] = bench_episode_throughput()
    return results
