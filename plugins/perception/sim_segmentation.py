"""Perception from a simulator's per-pixel object ids: the phrase is matched against the frame's segment labels."""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from afi_bt.types import CameraFrame

#: Words that do not name an object ("the carrot", "a pot").
_STOP_WORDS = frozenset({"the", "a", "an", "this", "that", "of"})


def normalise_phrase(phrase: str) -> tuple[str, ...]:
    """Lower-case words of `phrase` without punctuation and articles: "The brown tape." -> ("brown", "tape")."""
    words = re.findall(r"[a-z0-9]+", phrase.lower())
    return tuple(w for w in words if w not in _STOP_WORDS)


def matching_labels(phrase: str, labels: dict[int, str], allow_partial: bool = True) -> list[int]:
    """Ids whose label the phrase names.

    An exact match of the normalised words wins ("the carrot" -> "carrot"). Otherwise, with `allow_partial`,
    labels all of whose words occur in the phrase ("yellow pen" -> "pen"), the most specific first; failing
    that, labels that contain all of the phrase's words ("cup" -> "black cup"; "tape" -> both tapes).
    """
    words = normalise_phrase(phrase)
    if not words:
        return []
    normalised = {i: normalise_phrase(name) for i, name in labels.items()}
    exact = [i for i, w in normalised.items() if w == words]
    if exact or not allow_partial:
        return exact
    contained = [(len(w), i) for i, w in normalised.items() if w and set(w) <= set(words)]
    if contained:
        best = max(n for n, _ in contained)
        return [i for n, i in contained if n == best]
    return [i for i, w in normalised.items() if set(words) <= set(w)]


@dataclass
class SimSegmentationConfig:
    """Parameters of the simulator segmentation perception model.

    Attributes:
        allow_partial: accept partial phrase matches ("yellow pen" finds "pen", "cup" finds "black cup");
            False requires the exact label (after lower-casing and dropping articles).
    """

    allow_partial: bool = True


class SimSegmentation:
    """Masks from `CameraFrame.segmentation` and `segment_labels` (ground truth a simulator renders).

    The stand-in for Grounded-SAM on the simulated Piper: perfect masks, so experiments isolate the method
    from segmentation errors. A frame without segmentation (a real camera) gives an empty mask.

    Args:
        config: matching options.
    """

    def __init__(self, config: SimSegmentationConfig | None = None) -> None:
        self.config = config or SimSegmentationConfig()

    def segment(self, frame: CameraFrame, phrase: str) -> np.ndarray:
        """(H, W) bool mask of the objects `phrase` names in `frame`; all False if none or no segmentation."""
        height, width = frame.rgb.shape[:2]
        if frame.segmentation is None or not frame.segment_labels:
            return np.zeros((height, width), dtype=bool)
        ids = matching_labels(phrase, frame.segment_labels, self.config.allow_partial)
        if not ids:
            return np.zeros(frame.segmentation.shape, dtype=bool)
        return np.isin(frame.segmentation, np.asarray(ids, dtype=np.int32))
