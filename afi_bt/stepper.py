"""`afi step` and `afi replay`: walk through ticks one at a time, seeing the tree, the blackboard and the field."""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TextIO

import numpy as np
import py_trees

from afi_bt.behaviours.base import NAMESPACE

HELP = """commands:
  <enter> | t [N]   tick once (or N times)
  tree              the tree with each node's status and feedback
  bb                the blackboard (afi keys)
  saf               an ASCII slice of the SAF at the EEF's height (low cost = '.', high = '#')
  run               tick until the episode ends
  h                 this help
  q                 stop the arm and quit"""


def _blackboard_lines() -> list[str]:
    lines = []
    for key, value in sorted(py_trees.blackboard.Blackboard.storage.items()):
        if not key.startswith(NAMESPACE):
            continue
        if isinstance(value, np.ndarray):
            text = np.array2string(value, precision=3, max_line_width=100, threshold=12)
        else:
            text = repr(value)
        lines.append(f"  {key}: {text[:160]}")
    return lines


def ascii_saf_slice(field: Any, height_m: float, width: int = 48) -> str:
    """A top view (x up the page, y across) of the field at one height, for a terminal."""
    grid = field.grid
    lo, hi = np.asarray(grid.bounds_min_m, dtype=float), np.asarray(grid.bounds_max_m, dtype=float)
    rows = width // 2
    xs = np.linspace(hi[0], lo[0], rows)
    ys = np.linspace(hi[1], lo[1], width)
    xx, yy = np.meshgrid(xs, ys, indexing="ij")
    points = np.stack([xx, yy, np.full_like(xx, height_m)], axis=-1)
    cost = np.asarray(field.query(points))
    ramp = " .:-=+*%#"
    idx = np.clip((cost * (len(ramp) - 1)).round().astype(int), 0, len(ramp) - 1)
    return "\n".join("".join(ramp[i] for i in row) for row in idx)


def step_interactively(
    tree: str,
    task: str | None,
    condition: str | None,
    seed: int | None,
    overrides: Sequence[str],
    read_line: Callable[[str], str] = input,
    out: TextIO | None = None,
) -> int:
    """Tick `tree` under keyboard control (output to `out`, default stdout). Returns the exit code."""
    out = out or sys.stdout
    from afi_bt.episodes import DEFAULT_MAX_STEPS, episode_spec, load_definition, robot_instance
    from afi_bt.runner import EpisodeRun
    from afi_bt.treefile import build_tree

    definition = load_definition(tree, overrides)
    episode = episode_spec(definition, task, condition, seed)
    built = build_tree(definition, rng=np.random.default_rng(episode.seed))
    robot = built.context.plugin(robot_instance(definition), "robot")
    max_steps = definition.episode.get("max_steps") or DEFAULT_MAX_STEPS
    # No watchdog: a person reading the screen between ticks is not a hung plugin (the arm holds meanwhile).
    run = EpisodeRun(built.root, built.context, robot, episode, max_steps, run_dir=None, watchdog_s=None)
    print(
        f"stepping {definition.name} on {episode.task}/{episode.condition} seed {episode.seed}\n{HELP}",
        file=out,
    )
    try:
        run.start()
        while True:
            try:
                command = read_line(f"step {run.steps}> ").strip()
            except EOFError:
                break
            word, _, arg = command.partition(" ")
            if word in ("", "t"):
                for _ in range(int(arg) if arg else 1):
                    record = run.tick()
                    if record is None or run.over:
                        break
                _print_tick(run, out)
            elif word == "run":
                while not run.over and run.tick() is not None:
                    pass
                _print_tick(run, out)
            elif word == "tree":
                print(py_trees.display.unicode_tree(built.root, show_status=True), file=out)
            elif word == "bb":
                print("\n".join(_blackboard_lines()), file=out)
            elif word == "saf":
                field = py_trees.blackboard.Blackboard.storage.get(NAMESPACE + "saf")
                eef = py_trees.blackboard.Blackboard.storage.get(NAMESPACE + "eef_position_m")
                if field is None or eef is None:
                    print("no field yet", file=out)
                else:
                    print(ascii_saf_slice(field, float(eef[2])), file=out)
            elif word in ("q", "quit", "exit"):
                break
            else:
                print(HELP, file=out)
            if run.over:
                print("episode over", file=out)
                break
    except BaseException as exc:
        run.finish(interrupted_by=exc)
        raise
    result = run.finish()
    print(
        f"{'SUCCESS' if result.success else 'FAILURE'} after {result.steps} steps: {result.reason}", file=out
    )
    return 0


def _print_tick(run: Any, out: TextIO) -> None:
    print(py_trees.display.unicode_tree(run.root, show_status=True), file=out)


def replay(run_dir: Path, out: TextIO | None = None, read_line: Callable[[str], str] | None = None) -> int:
    """Print a recorded run tick by tick (each tick's visited leaves with status and feedback, and its events)."""
    out = out or sys.stdout
    from afi_bt.report import read_ticks

    for tick in read_ticks(run_dir):
        print(f"[{tick['step']:4d} {tick['time_s']:6.1f}s] tree {tick['tree_status']}", file=out)
        for name, (status, feedback) in tick["nodes"].items():
            print(f"    {name:<18} {status:<8} {feedback}", file=out)
        for event in tick["events"]:
            print(f"    ** {event['kind']}: {event['message']}", file=out)
        for note in tick["safety"]:
            print(f"    safety: {note}", file=out)
        if read_line is not None and read_line("").strip() == "q":
            break
    return 0
