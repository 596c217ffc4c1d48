"""Evaluate a VLA alone on the simulator: closed-loop rollouts (query a chunk, execute its head, re-query)."""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from afi_bt.kinematics.piper_description import dh_tcp_position
from afi_bt.plugins.vla.demos import drive_near_pick, pick_position
from afi_bt.types import EpisodeSpec, FloatArray


@dataclass
class Rollout:
    """One closed-loop episode of a policy.

    Attributes:
        spec: the episode.
        success: the driver's verdict at the end.
        reason: the driver's why.
        steps: control ticks executed.
        eef_path_m: (T, 3) tool-centre-point positions, base frame, one per tick (from the measured joints).
        target_path_m: (T, 3) the stage target's position per tick where the driver reports it, else empty.
    """

    spec: EpisodeSpec
    success: bool
    reason: str
    steps: int
    eef_path_m: FloatArray
    target_path_m: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))


def _tcp_position(obs: Any) -> FloatArray:
    """The tool-centre point: the simulator's own where it reports it, else forward kinematics of the joints."""
    tcp = obs.extras.get("tcp_position_m")
    return (
        np.asarray(tcp, dtype=float).reshape(3)
        if tcp is not None
        else dh_tcp_position(obs.joint_positions_rad)
    )


def rollout(
    driver: Any,
    policy: Any,
    spec: EpisodeSpec,
    n_action_steps: int,
    max_steps: int = 0,
    noise_std: float = 1.0,
    stop_on_success: bool = True,
    start_above_pick_m: float = 0.0,
) -> Rollout:
    """Run `policy` on `driver` for one episode: sample one chunk, execute its first `n_action_steps`, repeat.

    The episode ends after `max_steps` ticks (0: the driver's episode length, `extras["max_ticks"]`), or as
    soon as the driver's outcome reports success when `stop_on_success`. The sampling noise comes from a
    generator seeded by the episode seed. With `start_above_pick_m` > 0 the arm is first put that high above
    the object to pick (`drive_near_pick`; those ticks count against `max_steps`).
    """
    rng = np.random.default_rng([spec.seed, 1])
    obs = driver.reset(spec)
    policy.reset()
    max_steps = max_steps or int(obs.extras.get("max_ticks", 200))
    if start_above_pick_m > 0:
        obs = drive_near_pick(driver, obs, np.array([0.0, 0.0, start_above_pick_m]))
        max_steps -= int(obs.extras.get("tick", 0))
    eef, target = [_tcp_position(obs)], []
    t0 = pick_position(obs.extras)
    if t0 is not None:
        target.append(t0)
    steps = 0
    outcome = None
    while steps < max_steps:
        chunk = policy.sample_chunks(obs, 1, noise_std, rng)[0]
        for action in chunk[:n_action_steps]:
            driver.send_action(np.asarray(action[:6], dtype=float), float(action[6]))
            driver.wait_for_next_tick()
            obs = driver.get_observation()
            steps += 1
            eef.append(_tcp_position(obs))
            tp = pick_position(obs.extras)
            if tp is not None:
                target.append(tp)
            if stop_on_success:
                outcome = driver.outcome()
                if outcome is not None and outcome.success:
                    break
            if steps >= max_steps:
                break
        if outcome is not None and outcome.success:
            break
    final = driver.outcome()
    return Rollout(
        spec=spec,
        success=bool(final is not None and final.success),
        reason=final.reason if final is not None else "no outcome",
        steps=steps,
        eef_path_m=np.asarray(eef),
        target_path_m=np.asarray(target) if target else np.zeros((0, 3)),
    )


@dataclass
class EvalCell:
    """Successes of one policy on one task under one condition."""

    task: str
    condition: str
    trials: int
    successes: int
    rollouts: list[Rollout] = field(default_factory=list, repr=False)

    def as_json(self) -> dict[str, Any]:
        return {
            "task": self.task,
            "condition": self.condition,
            "trials": self.trials,
            "successes": self.successes,
            "success_rate": self.successes / self.trials if self.trials else 0.0,
            "reasons": [r.reason for r in self.rollouts],
        }


def evaluate_policy(
    driver: Any,
    policy: Any,
    task: str,
    condition: str,
    seeds: Sequence[int],
    n_action_steps: int,
    max_steps: int = 0,
    noise_std: float = 1.0,
    start_above_pick_m: float = 0.0,
) -> EvalCell:
    """Closed-loop rollouts of `policy` on `task` x `condition` for every seed; successes judged by the driver."""
    rollouts = [
        rollout(
            driver,
            policy,
            EpisodeSpec(task, condition, int(s)),
            n_action_steps,
            max_steps,
            noise_std,
            start_above_pick_m=start_above_pick_m,
        )
        for s in seeds
    ]
    return EvalCell(task, condition, len(rollouts), sum(r.success for r in rollouts), rollouts)


def plot_eef_paths(cells: Sequence[EvalCell], path: str, title: str = "") -> None:
    """Per cell: top-down EEF paths (top) and EEF distance to the object over time (bottom).

    The first cell is taken as the reference (in distribution): its mean object position is drawn in every
    panel as the "training position", and the bottom row shows the distance to it dashed, so a policy that
    heads for where the object used to be shows up as a falling dashed curve above a flat solid one.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    starts = [r.target_path_m[0] for r in cells[0].rollouts if len(r.target_path_m)] if cells else []
    reference = np.mean(starts, axis=0) if starts else None
    fig, axes = plt.subplots(2, len(cells), figsize=(5 * len(cells), 8), squeeze=False)
    for col, cell in enumerate(cells):
        top, bottom = axes[0, col], axes[1, col]
        for r in cell.rollouts:
            colour = "tab:green" if r.success else "tab:red"
            top.plot(r.eef_path_m[:, 0], r.eef_path_m[:, 1], color=colour, alpha=0.5, lw=1)
            if len(r.target_path_m):
                top.plot(*r.target_path_m[0, :2], "o", color="k", ms=4)
                n = min(len(r.target_path_m), len(r.eef_path_m))
                ticks = np.arange(n)
                bottom.plot(
                    ticks, np.linalg.norm(r.eef_path_m[:n] - r.target_path_m[:n], axis=1), color=colour, lw=1
                )
            if reference is not None and col > 0:
                bottom.plot(
                    np.linalg.norm(r.eef_path_m - reference, axis=1), color=colour, lw=1, ls="--", alpha=0.6
                )
        if reference is not None:
            top.plot(*reference[:2], "x", color="tab:blue", ms=10, mew=2, label="training position")
            top.legend(loc="best", fontsize=8)
        top.set_title(f"{cell.task} / {cell.condition}: {cell.successes}/{cell.trials}")
        top.set_xlabel("x (m)")
        top.set_ylabel("y (m)")
        top.set_aspect("equal", adjustable="datalim")
        top.grid(alpha=0.3)
        bottom.set_xlabel("tick")
        bottom.set_ylabel("EEF to object (solid) / to training position (dashed), m")
        bottom.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv: Sequence[str] | None = None) -> int:
    """`python -m afi_bt.plugins.vla.evaluate --task T --condition C ...`: print one JSON object per cell."""
    import argparse

    parser = argparse.ArgumentParser(prog="evaluate", description="Closed-loop success of a VLA alone.")
    parser.add_argument("--vla", default="afi_flow")
    parser.add_argument("--checkpoint", default="")
    parser.add_argument("--task", nargs="+", default=["place_carrot"])
    parser.add_argument("--condition", nargs="+", default=["id", "position"])
    parser.add_argument("--trials", type=int, default=20)
    parser.add_argument("--first-seed", type=int, default=1000)
    parser.add_argument("--n-action-steps", type=int, default=0)
    parser.add_argument("--max-steps", type=int, default=0, help="0 = the driver's episode length")
    parser.add_argument("--noise-std", type=float, default=1.0)
    parser.add_argument(
        "--start-above-pick",
        type=float,
        default=0.0,
        metavar="M",
        help="first put the arm M metres above the object to pick (a probe of local competence)",
    )
    parser.add_argument("--plot", default="", help="save EEF paths of each task's cells to this PNG prefix")
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args(argv)

    import torch

    from afi_bt.registry import default_registry

    torch.set_num_threads(args.threads)
    registry = default_registry()
    params = {"checkpoint_path": args.checkpoint} if args.checkpoint else {}
    policy = registry.create("vla", args.vla, params)
    driver = registry.create("robot", "sim_piper", {"front_depth": False, "front_segmentation": False})
    driver.connect()
    n_steps = args.n_action_steps or getattr(policy, "n_action_steps", policy.chunk_length)
    seeds = range(args.first_seed, args.first_seed + args.trials)
    try:
        for task in args.task:
            cells = []
            for condition in args.condition:
                cell = evaluate_policy(
                    driver,
                    policy,
                    task,
                    condition,
                    seeds,
                    n_steps,
                    args.max_steps,
                    args.noise_std,
                    start_above_pick_m=args.start_above_pick,
                )
                cells.append(cell)
                print(json.dumps(cell.as_json()), flush=True)
            if args.plot:
                plot_eef_paths(cells, f"{args.plot}{task}.png", title=f"{args.vla} alone")
    finally:
        driver.disconnect()
    sys.stdout.flush()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
