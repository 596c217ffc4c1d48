"""The `afi` command line: the only module that knows about terminals, progress bars and exit codes.

Exit codes: 0 success (for `run`: the episode ran, whatever its outcome), 2 bad input (tree, parameter,
argument), 1 anything else. Errors go to stderr.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

EXIT_OK, EXIT_ERROR, EXIT_BAD_INPUT = 0, 1, 2


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        self.print_usage(sys.stderr)
        print(f"afi: error: {message}", file=sys.stderr)
        raise SystemExit(EXIT_BAD_INPUT)


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="afi", description="Affordance Field Intervention as a behaviour tree around a VLA."
    )
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    run = sub.add_parser("run", help="run one episode of a tree (default: AFI, place_carrot, position shift)")
    run.add_argument(
        "tree", nargs="?", default=None, help="a shipped tree name (afi, baseline, expert, ...) or a path"
    )
    run.add_argument("--task", default=None)
    run.add_argument("--condition", default=None)
    run.add_argument("--seed", type=int, default=None)
    run.add_argument("--set", dest="overrides", action="append", default=[], metavar="PATH=VALUE")
    run.add_argument("--max-steps", type=int, default=None)
    run.add_argument(
        "--out", type=Path, default=Path("runs"), help="folder for run directories (default: runs/)"
    )
    run.add_argument("--quiet", action="store_true", help="no live tick display")
    run.add_argument(
        "--json", action="store_true", help="end with one JSON object (success, steps, run_dir, ...)"
    )

    plugins = sub.add_parser("plugins", help="list every plugin kind, name, package and parameters")
    plugins.add_argument("--json", action="store_true")

    validate = sub.add_parser("validate", help="check tree files; exit 0 when all are valid, 2 otherwise")
    validate.add_argument("files", nargs="+")

    bench = sub.add_parser(
        "bench", help="performance benchmarks (medians, with the reference in the same run)"
    )
    bench.add_argument("--json", action="store_true")
    bench.add_argument("--repeats", type=int, default=30)
    bench.add_argument("--only", action="append", default=[], help="saf, scoring, fk, tick, sim (repeatable)")

    decompose = sub.add_parser(
        "decompose", help="show the stages the rule-based decomposer makes of an instruction"
    )
    decompose.add_argument("instruction")
    decompose.add_argument("--decomposer", default="rule_based")
    decompose.add_argument("--json", action="store_true")

    step = sub.add_parser("step", help="tick a tree one step at a time, showing the tree and the blackboard")
    step.add_argument("tree")
    step.add_argument("--task", default=None)
    step.add_argument("--condition", default=None)
    step.add_argument("--seed", type=int, default=None)
    step.add_argument("--set", dest="overrides", action="append", default=[], metavar="PATH=VALUE")

    replay = sub.add_parser("replay", help="print a recorded run tick by tick")
    replay.add_argument("run_dir", type=Path)
    replay.add_argument("--step", action="store_true", help="wait for <enter> after each tick (q quits)")

    report = sub.add_parser(
        "report", help="write the figures of a run directory (SAF cost, probed candidates)"
    )
    report.add_argument("run_dir", type=Path)

    evaluate = sub.add_parser("eval", help="success rates: trees x tasks x conditions x seeds")
    evaluate.add_argument("--tree", dest="trees", action="append", required=True)
    evaluate.add_argument("--task", dest="tasks", action="append", default=[])
    evaluate.add_argument("--condition", dest="conditions", action="append", default=[])
    evaluate.add_argument("--trials", type=int, required=True)
    evaluate.add_argument("--seed", type=int, default=0, help="first seed; trial i uses seed + i")
    evaluate.add_argument("--set", dest="overrides", action="append", default=[], metavar="PATH=VALUE")
    evaluate.add_argument("--workers", type=int, default=1, help="parallel worker processes")
    evaluate.add_argument("--backend", choices=["local", "ray"], default="local")
    evaluate.add_argument(
        "--ray-address", default=None, help="a Ray cluster (default with ray: a local instance)"
    )
    evaluate.add_argument(
        "--out", type=Path, default=Path("runs/eval"), help="result store (resumes from it)"
    )
    evaluate.add_argument(
        "--keep-runs", action="store_true", help="keep each episode's run directory under --out"
    )
    evaluate.add_argument("--json", action="store_true")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    from afi_bt.params import ParameterError

    try:
        handler = globals()[f"_cmd_{args.command}"]
        return int(handler(args))
    except KeyboardInterrupt:
        print("afi: interrupted; the arm was stopped and the log closed", file=sys.stderr)
        return EXIT_ERROR
    except ParameterError as exc:
        print(f"afi: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except Exception as exc:  # noqa: BLE001 - the command line reports, it does not crash
        from afi_bt.treefile import TreeFileError

        if isinstance(exc, TreeFileError):
            for error in exc.errors:
                print(str(error), file=sys.stderr)
            return EXIT_BAD_INPUT
        print(f"afi: {type(exc).__name__}: {exc}", file=sys.stderr)
        return EXIT_ERROR


# -- run ----------------------------------------------------------------------------------------------------------


def _cmd_run(args: argparse.Namespace) -> int:
    from afi_bt.episodes import DEFAULT_TREE, default_run_dir, episode_spec, load_definition, run_tree_episode

    definition = load_definition(args.tree or DEFAULT_TREE, args.overrides)
    episode = episode_spec(definition, args.task, args.condition, args.seed)
    run_dir = default_run_dir(args.out.resolve(), definition.name, episode)
    live = None if args.quiet else _LiveTicks(sys.stderr if args.json else sys.stdout)
    if live is not None:
        live.header(definition, episode, run_dir)
    result = run_tree_episode(definition, episode, run_dir, args.max_steps, on_tick=live)
    from afi_bt.report import write_report

    figures = write_report(run_dir)
    verdict = "SUCCESS" if result.success else "FAILURE"
    summary = (
        f"{verdict} after {result.steps} steps ({result.wall_s:.1f} s): {result.reason}; "
        f"{result.interventions} intervention(s); judged by {result.judged_by}\nrun directory: {run_dir}"
    )
    print(summary, file=sys.stderr if args.json else sys.stdout)
    if args.json:
        payload = dict(result.__dict__)
        payload["figures"] = [str(f) for f in figures]
        print(json.dumps(payload))
    return EXIT_OK


class _LiveTicks:
    """Prints a line when the active branch changes and for every event (trap, rollback, winner, ...)."""

    def __init__(self, stream: Any) -> None:
        self.stream = stream
        self._last_branch: str | None = None
        self._last_safety: list[str] = []

    def header(self, definition: Any, episode: Any, run_dir: Path) -> None:
        print(
            f"tree {definition.name} ({definition.path}) | task {episode.task} | condition {episode.condition} | "
            f"seed {episode.seed}\nlogging to {run_dir}",
            file=self.stream,
        )

    def __call__(self, record: Any, root: Any) -> None:
        running = [name for name, (status, _) in record.nodes.items() if status == "RUNNING"]
        branch = running[-1] if running else ""
        if branch and branch != self._last_branch:
            feedback = record.nodes.get(branch, ["", ""])[1]
            print(f"[{record.step:4d} {record.time_s:6.1f}s] {branch}: {feedback}", file=self.stream)
            self._last_branch = branch
        for event in record.events:
            print(
                f"[{record.step:4d} {record.time_s:6.1f}s] ** {event['kind']}: {event['message']}",
                file=self.stream,
            )
        # A policy that keeps pushing a joint into its limit would repeat the same note every tick.
        for note in record.safety:
            if note not in self._last_safety:
                print(f"[{record.step:4d} {record.time_s:6.1f}s] safety: {note}", file=self.stream)
        self._last_safety = record.safety


# -- plugins, validate, decompose -------------------------------------------------------------------------------


def _cmd_plugins(args: argparse.Namespace) -> int:
    from afi_bt.registry import default_registry

    listing = default_registry().as_json()
    if args.json:
        print(json.dumps(listing, indent=2, default=str))
        return EXIT_OK
    for kind, plugins in listing.items():
        print(f"{kind}:")
        if not plugins:
            print("  (none installed)")
        for plugin in plugins:
            print(f"  {plugin['name']}  [{plugin['package']}]  {plugin['description']}")
            for param in plugin["params"]:
                print(f"      {param['name']}: {param['type']} = {param['default']!r}  {param['doc']}")
    return EXIT_OK


def _cmd_validate(args: argparse.Namespace) -> int:
    from afi_bt.treefile import validate_main

    return validate_main(args.files)


def _cmd_decompose(args: argparse.Namespace) -> int:
    from afi_bt.registry import default_registry

    decomposer = default_registry().create("decomposer", args.decomposer, {})
    try:
        stages = decomposer.decompose(args.instruction)
    except ValueError as exc:
        print(f"afi: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if args.json:
        print(json.dumps([stage.__dict__ for stage in stages]))
    else:
        for i, stage in enumerate(stages, 1):
            avoid = f", avoid {', '.join(stage.avoid)}" if stage.avoid else ""
            print(f"{i}. {stage.name}: {stage.action} '{stage.target}' until {stage.done_when}{avoid}")
    return EXIT_OK


# -- bench --------------------------------------------------------------------------------------------------------


def _cmd_bench(args: argparse.Namespace) -> int:
    from afi_bt.bench import run_benchmarks

    results = run_benchmarks(args.only or None, repeats=args.repeats)
    if args.json:
        print(json.dumps(results, indent=2))
    else:
        for name, figures in results.items():
            print(f"{name}: " + ", ".join(f"{k}={v}" for k, v in figures.items()))
    return EXIT_OK


# -- step ---------------------------------------------------------------------------------------------------------


def _cmd_step(args: argparse.Namespace) -> int:
    from afi_bt.stepper import step_interactively

    return step_interactively(args.tree, args.task, args.condition, args.seed, args.overrides)


def _cmd_replay(args: argparse.Namespace) -> int:
    from afi_bt.stepper import replay

    _require_run_dir(args.run_dir)
    return replay(args.run_dir, read_line=input if args.step else None)


def _cmd_report(args: argparse.Namespace) -> int:
    from afi_bt.report import write_report

    _require_run_dir(args.run_dir)
    for path in write_report(args.run_dir):
        print(path)
    result = args.run_dir / "result.json"
    if result.exists():
        print(json.dumps(json.loads(result.read_text()), indent=2))
    return EXIT_OK


def _require_run_dir(run_dir: Path) -> None:
    from afi_bt.params import ParameterError

    if not (run_dir / "ticks.jsonl").exists():
        raise ParameterError(f"{run_dir} is not a run directory (no ticks.jsonl in it)")


# -- eval ---------------------------------------------------------------------------------------------------------


def _cmd_eval(args: argparse.Namespace) -> int:
    from afi_bt.evaluation import DEFAULT_OUT, evaluate, format_table, write_results

    cells = evaluate(
        args.trees, args.tasks or None, args.conditions or None, args.trials, args.seed, args.overrides, args.out,
        workers=args.workers, progress=not args.json, keep_runs=args.keep_runs, backend=args.backend,
        address=args.ray_address,
    )  # fmt: skip
    written = write_results(args.out or DEFAULT_OUT, cells)
    if args.json:
        print(json.dumps([cell.as_dict() for cell in cells], indent=2))
    else:
        print(format_table(cells))
        print(f"written: {', '.join(str(p) for p in written)}", file=sys.stderr)
    return EXIT_OK


if __name__ == "__main__":
    raise SystemExit(main())
