"""`afi step`: ticking a tree by hand shows the tree, the blackboard and the field, and stops the arm on quit."""

from __future__ import annotations

import io

from afi_bt.stepper import step_interactively


def test_stepping_shows_the_tree_blackboard_and_field():
    commands = iter(["", "t 4", "tree", "bb", "saf", "q"])
    out = io.StringIO()
    code = step_interactively(
        "afi",
        "place_carrot",
        "id",
        0,
        ["plugins.vla.type=sim_expert"],
        read_line=lambda _: next(commands),
        out=out,
    )
    text = out.getvalue()
    assert code == 0
    assert "ObserveState" in text and "UpdateSAF" in text  # the tree with statuses
    assert "/afi/eef_position_m" in text  # the blackboard
    assert "#" in text and "." in text  # the ASCII slice of the SAF: high and low cost both present
    assert "after 5 steps" in text  # quit ends the episode (the arm is stopped by finish())
