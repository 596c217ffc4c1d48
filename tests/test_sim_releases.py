"""The release diagnosis tool: where an episode let go of the object, on the simulated Piper."""

from __future__ import annotations

import argparse
import json

import pytest

from afi_bt.robots.sim_piper.releases import ReleaseRecorder, _seeds, main


def test_the_expert_lets_the_roll_go_once_centred_on_the_grey_one() -> None:
    episode = ReleaseRecorder("expert").run("stack_tape", "id", 0)
    assert episode.success and len(episode.releases) == 1
    assert episode.last is not None and (episode.last_offset_m or 1.0) < 0.02
    # Released resting on the grey roll: its centre one roll height (0.028 m) above the grey roll's centre.
    assert episode.last.height_m == pytest.approx(0.028, abs=0.005)


def test_the_command_prints_one_line_per_episode_and_a_summary(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--tree", "expert", "--task", "stack_tape", "--seeds", "0"]) == 0
    lines = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [line["seed"] for line in lines[:-1]] == [0]
    summary = lines[-1]["summary"]
    assert (summary["episodes"], summary["successes"], summary["failures_never_released"]) == (1, 1, 0)
    assert summary["last_offset_m_successes"] == [round(lines[0]["last_offset_m"], 3)]


def test_seed_ranges_parse_and_bad_ones_name_the_form() -> None:
    assert _seeds("100-102") == [100, 101, 102] and _seeds("7") == [7]
    with pytest.raises(argparse.ArgumentTypeError, match="FIRST-LAST"):
        _seeds("a-b")
