"""Where each episode let go of the object: the pick object's offset from the goal at its last release.

A diagnosis tool for placing and inserting failures (a release 5 cm off the grey roll, a pen let go over the
holder's rim), which the end-of-episode success reason alone does not show. It runs a tree file on the simulated
Piper and prints one JSON line per episode, then a summary line:

    python -m afi_bt.robots.sim_piper.releases --tree baseline --task slot_pen --condition id --seeds 100-119

A release is a tick on which the finger pads stop touching the pick object after touching it; the grasp itself
can flicker, so the last release is the one reported. The offset is the pick object's centre minus the goal's,
in the table plane, m; `height_m` is the pick object's centre above the goal body's origin (the base of the
holder, the pot and the platter, the centre of the grey roll).
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from afi_bt.robots.sim_piper.tasks import CONDITIONS, TASKS


@dataclass(frozen=True)
class Release:
    """The pick object at the tick it was let go."""

    tick: int
    offset_xy_m: tuple[float, float]
    height_m: float


@dataclass(frozen=True)
class EpisodeReleases:
    """One episode: its outcome, as the simulator judged it, and every release."""

    task: str
    condition: str
    seed: int
    success: bool
    reason: str
    releases: tuple[Release, ...]

    @property
    def last(self) -> Release | None:
        return self.releases[-1] if self.releases else None

    @property
    def last_offset_m(self) -> float | None:
        """How far from the goal's centre, in the table plane, the object was last let go."""
        return None if self.last is None else round(float(np.hypot(*self.last.offset_xy_m)), 4)

    def as_json(self) -> dict[str, Any]:
        return {
            **{k: v for k, v in asdict(self).items() if k != "releases"},
            "releases": len(self.releases),
            "last_release": None if self.last is None else asdict(self.last),
            "last_offset_m": self.last_offset_m,
        }


class ReleaseRecorder:
    """Runs episodes of one tree on the simulated Piper, noting every release of the pick object.

    Args:
        tree: a shipped tree name or a tree file.
        overrides: `--set PATH=VALUE` overrides of the tree.

    Raises:
        ValueError: the tree's robot is not a simulator whose state can be read.
    """

    def __init__(self, tree: str, overrides: Sequence[str] = ()) -> None:
        from afi_bt.episodes import load_definition, robot_instance
        from afi_bt.treefile import build_tree

        self.definition = load_definition(tree, list(overrides))
        self.built = build_tree(self.definition, rng=np.random.default_rng(0))
        self.robot = self.built.context.plugin(robot_instance(self.definition), "robot")
        if not hasattr(self.robot, "scene_state"):
            raise ValueError(
                f"tree '{tree}' runs on {type(self.robot).__name__}, which has no simulator state to read"
            )

    def run(self, task: str, condition: str, seed: int) -> EpisodeReleases:
        from afi_bt.episodes import episode_spec, run_tree_episode

        releases: list[Release] = []
        held = False

        def on_tick(record: Any, root: Any) -> None:
            nonlocal held
            state, spec = self.robot.scene_state(), self.robot.scene_spec
            touching = spec.pick.name in state.touching_gripper
            if held and not touching:
                pick = np.asarray(state.poses[spec.pick.name])[:3]
                goal = np.asarray(state.poses[spec.goal.name])[:3]
                offset = (round(float(pick[0] - goal[0]), 4), round(float(pick[1] - goal[1]), 4))
                releases.append(Release(int(record.step), offset, round(float(pick[2] - goal[2]), 4)))
            held = touching

        episode = episode_spec(self.definition, task, condition, seed)
        result = run_tree_episode(self.definition, episode, None, on_tick=on_tick, built=self.built)
        return EpisodeReleases(task, condition, seed, bool(result.success), result.reason, tuple(releases))


def _seeds(text: str) -> list[int]:
    first, _, last = text.partition("-")
    try:
        return list(range(int(first), int(last or first) + 1))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected SEED or FIRST-LAST, got {text!r}") from None


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="releases", description=__doc__.split("\n\n")[0])
    parser.add_argument("--tree", default="baseline", help="tree name or file (as `afi eval --tree`)")
    parser.add_argument("--task", required=True, choices=TASKS)
    parser.add_argument("--condition", default="id", choices=CONDITIONS)
    parser.add_argument("--seeds", type=_seeds, default=_seeds("100-119"), help="SEED or FIRST-LAST")
    parser.add_argument("--set", action="append", default=[], metavar="PATH=VALUE", help="tree override")
    args = parser.parse_args(argv)
    recorder = ReleaseRecorder(args.tree, args.set)
    episodes = []
    for seed in args.seeds:
        episodes.append(recorder.run(args.task, args.condition, seed))
        print(json.dumps(episodes[-1].as_json()), flush=True)

    def offsets(success: bool) -> list[float]:
        return sorted(
            round(e.last_offset_m, 3)
            for e in episodes
            if e.success == success and e.last_offset_m is not None
        )

    summary = {
        "tree": args.tree,
        "task": args.task,
        "condition": args.condition,
        "episodes": len(episodes),
        "successes": sum(e.success for e in episodes),
        "last_offset_m_successes": offsets(True),
        "last_offset_m_failures": offsets(False),
        "failures_never_released": sum(not e.success and e.last is None for e in episodes),
    }
    print(json.dumps({"summary": summary}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
