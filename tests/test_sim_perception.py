"""The sim_segmentation perception plugin: phrases matched to a simulator's segment labels."""

from __future__ import annotations

import numpy as np

from afi_bt import default_registry
from afi_bt.interfaces import PerceptionModel
from afi_bt.plugins.perception.sim_segmentation import (
    SimSegmentation,
    SimSegmentationConfig,
    normalise_phrase,
)
from afi_bt.types import CameraFrame


def _frame(with_segmentation: bool = True) -> CameraFrame:
    seg = np.full((4, 6), -1, dtype=np.int32)
    seg[0, :2] = 2
    seg[1, :3] = 3
    seg[2, :1] = 4
    seg[3, :] = 0
    return CameraFrame(
        rgb=np.zeros((4, 6, 3), np.uint8),
        depth_m=None,
        intrinsics=np.eye(3),
        camera_to_base=np.eye(4),
        segmentation=seg if with_segmentation else None,
        segment_labels={0: "table", 2: "brown tape", 3: "grey tape", 4: "pen"} if with_segmentation else {},
    )


def test_phrases_are_normalised() -> None:
    assert normalise_phrase("The Brown tape.") == ("brown", "tape")


def test_exact_and_partial_matches() -> None:
    seg = SimSegmentation()
    frame = _frame()
    assert isinstance(seg, PerceptionModel)
    assert seg.segment(frame, "the brown tape").sum() == 2
    assert seg.segment(frame, "grey tape").sum() == 3
    assert seg.segment(frame, "yellow pen").sum() == 1
    assert seg.segment(frame, "tape").sum() == 5
    assert not seg.segment(frame, "black cup").any()
    assert seg.segment(frame, "pen").dtype == bool and seg.segment(frame, "pen").shape == (4, 6)


def test_exact_only_and_frames_without_segmentation() -> None:
    strict = SimSegmentation(SimSegmentationConfig(allow_partial=False))
    assert not strict.segment(_frame(), "yellow pen").any()
    assert strict.segment(_frame(), "pen").sum() == 1
    assert not SimSegmentation().segment(_frame(with_segmentation=False), "pen").any()


def test_registered_plugins() -> None:
    registry = default_registry()
    assert "sim_segmentation" in registry.names("perception")
    assert "sim_piper" in registry.names("robot")
    assert "sim_expert" in registry.names("vla")
    model = registry.create("perception", "sim_segmentation", {"allow_partial": True})
    assert model.segment(_frame(), "the pen").sum() == 1
