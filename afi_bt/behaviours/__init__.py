"""The behaviours a YAML tree can name: the seven of the AFI design card and their supporting ones."""

from __future__ import annotations

from afi_bt.behaviours.base import AFIBehaviour
from afi_bt.behaviours.execute import ExecuteVLA
from afi_bt.behaviours.field import UpdateSAF
from afi_bt.behaviours.intervention import Commit, ProbeVLA, Rollback, SampleWaypoints, Score
from afi_bt.behaviours.state import EpisodeEnd, ObserveState, StageTracker
from afi_bt.behaviours.trap import FixedStepTrigger, TrapMonitor

#: Behaviour name (as written in a tree file) -> class.
BEHAVIOURS: dict[str, type[AFIBehaviour]] = {
    cls.__name__: cls
    for cls in (
        ObserveState,
        StageTracker,
        UpdateSAF,
        EpisodeEnd,
        ExecuteVLA,
        TrapMonitor,
        FixedStepTrigger,
        Rollback,
        SampleWaypoints,
        ProbeVLA,
        Score,
        Commit,
    )
}

__all__ = ["BEHAVIOURS", "AFIBehaviour"]
