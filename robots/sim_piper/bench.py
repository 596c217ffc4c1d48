"""Runs the scripted expert through the simulated driver: success tables and throughput, printed as JSON."""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Iterable, Sequence

import numpy as np

from afi_bt.robots.sim_piper.config_sim_piper import SimPiperConfig
from afi_bt.robots.sim_piper.expert import ExpertConfig, SimExpert
from afi_bt.robots.sim_piper.sim_piper import SimPiper
from afi_bt.robots.sim_piper.tasks import CONDITIONS, TASKS
from afi_bt.types import EpisodeOutcome, EpisodeSpec


def run_expert_episode(
    driver: SimPiper,
    expert: SimExpert,
    episode: EpisodeSpec,
    steps_per_query: int = 8,
    stop_on_success: bool = True,
) -> tuple[EpisodeOutcome, int]:
    """One episode: reset, then query a chunk, execute `steps_per_query` of its steps, repeat; (outcome, ticks).

    The loop is what a tree's ExecuteVLA does (through the same driver calls), without the safety filter:
    the expert's steps stay below the driver's `max_joint_step_rad` by construction.
    """
    rng = np.random.default_rng(episode.seed)
    observation = driver.reset(episode)
    expert.reset()
    max_ticks = driver.max_ticks
    ticks = 0
    while ticks < max_ticks:
        chunk = expert.sample_chunks(observation, 1, 0.0, rng)[0]
        for action in chunk[: min(steps_per_query, max_ticks - ticks)]:
            driver.send_action(action[:6], float(action[6]))
            driver.wait_for_next_tick()
            ticks += 1
        observation = driver.get_observation()
        if stop_on_success and expert.finished:
            verdict = driver.outcome()
            if verdict is not None and verdict.success:
                return verdict, ticks
    verdict = driver.outcome()
    assert verdict is not None
    return verdict, ticks


def evaluate_expert(
    task: str,
    condition: str,
    seeds: Iterable[int],
    config: SimPiperConfig | None = None,
    expert_config: ExpertConfig | None = None,
) -> int:
    """How many of `seeds` the scripted expert solves on (task, condition), judged by the simulator's state.

    Cameras are off by default (the expert does not look); pass a config to render them.
    """
    driver = SimPiper(config or SimPiperConfig(render_front=False, render_wrist=False))
    expert = SimExpert(expert_config)
    try:
        return sum(
            int(run_expert_episode(driver, expert, EpisodeSpec(task, condition, s))[0].success) for s in seeds
        )
    finally:
        driver.disconnect()


def success_table(
    tasks: Sequence[str] = TASKS, conditions: Sequence[str] = CONDITIONS, trials: int = 20
) -> list[dict]:
    """Expert successes per task x condition over seeds 0 .. trials-1."""
    cells = []
    for task in tasks:
        for condition in conditions:
            start = time.perf_counter()
            successes = evaluate_expert(task, condition, range(trials))
            cells.append(
                {
                    "task": task,
                    "condition": condition,
                    "trials": trials,
                    "successes": successes,
                    "seconds": round(time.perf_counter() - start, 2),
                }
            )
    return cells


def bench_sim(
    episodes_per_task: int = 2,
    tasks: Sequence[str] = TASKS,
    config: SimPiperConfig | None = None,
    render_every_tick: bool = True,
) -> dict:
    """Throughput of the simulated Piper with both cameras rendered (default sizes) under the expert.

    Returns control ticks per second (physics + an observation with images every tick, as a tree asks for
    one each tick) and expert episodes per minute (full length, no early stop), and the parts' costs.
    """
    config = config or SimPiperConfig()
    driver = SimPiper(config)
    expert = SimExpert()
    ticks = 0
    episodes = 0
    physics_s = render_s = expert_s = 0.0
    start = time.perf_counter()
    for task in tasks:
        for seed in range(episodes_per_task):
            rng = np.random.default_rng(seed)
            observation = driver.reset(EpisodeSpec(task, "id", seed))
            expert.reset()
            chunk: np.ndarray = np.empty((0, 7))
            for _ in range(driver.max_ticks):
                if len(chunk) == 0:
                    t0 = time.perf_counter()
                    chunk = expert.sample_chunks(observation, 1, 0.0, rng)[0][:8]
                    expert_s += time.perf_counter() - t0
                action, chunk = chunk[0], chunk[1:]
                t0 = time.perf_counter()
                driver.send_action(action[:6], float(action[6]))
                driver.wait_for_next_tick()
                t1 = time.perf_counter()
                if render_every_tick or len(chunk) == 0:
                    observation = driver.get_observation()
                t2 = time.perf_counter()
                physics_s += t1 - t0
                render_s += t2 - t1
                ticks += 1
            driver.outcome()
            episodes += 1
    total_s = time.perf_counter() - start
    driver.disconnect()
    return {
        "ticks": ticks,
        "episodes": episodes,
        "seconds": round(total_s, 3),
        "ticks_per_s": round(ticks / total_s, 1),
        "episodes_per_min": round(60.0 * episodes / total_s, 1),
        "physics_ms_per_tick": round(1e3 * physics_s / ticks, 3),
        "observation_ms_per_tick": round(1e3 * render_s / ticks, 3),
        "expert_ms_per_tick": round(1e3 * expert_s / ticks, 3),
        "image_size": [config.image_width, config.image_height],
        "cameras": [
            name for name, on in (("front", config.render_front), ("wrist", config.render_wrist)) if on
        ],
    }


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument(
        "what", choices=["bench", "table"], help="throughput benchmark or expert success table"
    )
    parser.add_argument("--trials", type=int, default=20, help="seeds per task x condition (table)")
    parser.add_argument("--task", action="append", choices=TASKS, help="restrict to these tasks")
    parser.add_argument(
        "--condition", action="append", choices=CONDITIONS, help="restrict to these conditions"
    )
    parser.add_argument("--episodes", type=int, default=2, help="episodes per task (bench)")
    args = parser.parse_args(argv)
    tasks = args.task or list(TASKS)
    if args.what == "bench":
        print(json.dumps(bench_sim(args.episodes, tasks)))
    else:
        print(json.dumps(success_table(tasks, args.condition or list(CONDITIONS), args.trials)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
