"""`afi eval`: intervals, the result store, resumption after a kill with every episode counted once."""

from __future__ import annotations

import csv
import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from afi_bt.evaluation import Cell, evaluate, format_table, wilson_interval, write_results

SHORT = ["episode.max_steps=15"]  # short episodes: this tests bookkeeping, not the expert


def test_wilson_interval_known_values():
    low, high = wilson_interval(13, 20)
    assert low == pytest.approx(0.4329, abs=1e-3) and high == pytest.approx(0.8188, abs=1e-3)
    assert wilson_interval(0, 20)[0] == 0.0 and wilson_interval(20, 20)[1] == 1.0


def test_table_reads_like_the_papers():
    cells = [Cell("afi", "place_carrot", "id", 20, 20), Cell("afi", "place_carrot", "position", 20, 13)]
    table = format_table(cells)
    assert "| place_carrot | afi | 20/20 | 13/20 | 82.5% [" in table


def test_table_gives_the_difference_to_the_baseline_and_an_all_tasks_row(tmp_path: Path):
    cells = [
        Cell("baseline", "place_carrot", "position", 20, 2),
        Cell("baseline", "stack_tape", "position", 20, 4),
        Cell("afi", "place_carrot", "position", 20, 8),
        Cell("afi", "stack_tape", "position", 20, 4),
    ]
    lines = format_table(cells).splitlines()
    assert lines[0] == "| Task | Tree | position | Average | vs baseline |"
    assert lines[2].startswith("| place_carrot | baseline | 2/20 | 10.0% [") and lines[2].endswith("| - |")
    assert lines[4].startswith("| place_carrot | afi | 8/20 | 40.0% [") and lines[4].endswith("| +30.0 |")
    assert lines[5].startswith("| stack_tape | afi | 4/20 | 20.0% [") and lines[5].endswith("| +0.0 |")
    assert lines[6].startswith("| all tasks | baseline | 6/40 | 15.0% [") and lines[6].endswith("| - |")
    assert lines[7].startswith("| all tasks | afi | 12/40 | 30.0% [") and lines[7].endswith("| +15.0 |")
    md, csv_path, js = write_results(tmp_path, cells)
    assert md.read_text().startswith(lines[0])
    rows = list(csv.DictReader(csv_path.open()))
    assert rows[2] == {
        "tree": "afi", "task": "place_carrot", "condition": "position", "trials": "20", "successes": "8",
        "success_rate": "0.4000", "ci95_low": str(round(wilson_interval(8, 20)[0], 4)),
        "ci95_high": str(round(wilson_interval(8, 20)[1], 4)),
    }  # fmt: skip
    assert json.loads(js.read_text())[0]["ci95"] == [round(v, 4) for v in wilson_interval(2, 20)]


def _rows(db: Path) -> list[tuple[str, str, str, int]]:
    with sqlite3.connect(db) as conn:
        return conn.execute("SELECT tree, task, condition, seed FROM episodes ORDER BY seed").fetchall()


def test_a_second_run_reuses_the_stored_episodes(tmp_path: Path):
    kwargs = dict(overrides=SHORT, out=tmp_path, progress=False)
    first = evaluate(["expert"], ["place_carrot", "stack_tape"], ["id"], 2, **kwargs)  # type: ignore[arg-type]
    assert [(c.task, c.trials) for c in first] == [("place_carrot", 2), ("stack_tape", 2)]
    stamp = (tmp_path / "results.sqlite").stat().st_mtime_ns
    again = evaluate(["expert"], ["place_carrot", "stack_tape"], ["id"], 2, **kwargs)  # type: ignore[arg-type]
    assert again == first and (tmp_path / "results.sqlite").stat().st_mtime_ns == stamp
    assert len(_rows(tmp_path / "results.sqlite")) == 4


def test_killed_evaluation_resumes_and_counts_every_episode_once(tmp_path: Path):
    trials = 6
    argv = [sys.executable, "-m", "afi_bt.cli", "eval", "--tree", "expert", "--task", "place_carrot",
            "--condition", "id", "--trials", str(trials), "--set", SHORT[0], "--out", str(tmp_path), "--json"]  # fmt: skip
    db = tmp_path / "results.sqlite"
    proc = subprocess.Popen(
        argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True
    )
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if db.exists() and len(_rows(db)) >= 2:
            break
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    done_before = len(_rows(db))
    assert 2 <= done_before < trials, "the kill came too late to test resumption"
    finished = subprocess.run(argv, capture_output=True, text=True, timeout=300)
    assert finished.returncode == 0, finished.stderr
    rows = _rows(db)
    assert [r[3] for r in rows] == list(range(trials))  # each seed once, none twice, none missing


def test_ray_backend_on_a_local_instance_uses_the_same_store(tmp_path: Path):
    pytest.importorskip("ray")
    kwargs = dict(overrides=SHORT, out=tmp_path, progress=False)
    local = evaluate(["expert"], ["place_carrot"], ["id"], 2, **kwargs)  # type: ignore[arg-type]
    cells = evaluate(["expert"], ["place_carrot"], ["id"], 3, backend="ray", workers=1, **kwargs)  # type: ignore[arg-type]
    assert cells[0].trials == 3 and local[0].trials == 2
    assert [r[3] for r in _rows(tmp_path / "results.sqlite")] == [0, 1, 2]
