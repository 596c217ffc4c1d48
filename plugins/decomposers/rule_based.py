"""A rule-based task decomposer for pick-and-place style instructions (no language model needed)."""

from __future__ import annotations

import re
from dataclasses import dataclass

from afi_bt.types import Stage

_ARTICLES = re.compile(r"^(?:the|a|an)\s+", re.IGNORECASE)

# (pattern, stages) in the order tried; {0} and {1} are the captured object phrases. The second stage's target
# is where the held object goes, so the field turns toward it once the grasp is made.
_RULES: tuple[tuple[re.Pattern[str], str, str], ...] = (
    (re.compile(r"pick up (.+?) and place it (?:in|into|on|onto) (.+)", re.I), "pick", "place"),
    (re.compile(r"stack (.+?) on top of (.+)", re.I), "pick", "stack"),
    (re.compile(r"stack (.+?) on (.+)", re.I), "pick", "stack"),
    (re.compile(r"slot (.+?) into (.+)", re.I), "pick", "insert"),
    (re.compile(r"insert (.+?) into (.+)", re.I), "pick", "insert"),
    (re.compile(r"put (.+?) (?:in|into|on|onto) (.+)", re.I), "pick", "place"),
    (re.compile(r"place (.+?) (?:in|into|on|onto) (.+)", re.I), "pick", "place"),
    (re.compile(r"move (.+?) to (.+)", re.I), "pick", "place"),
)
_REMOVE = re.compile(r"remove (.+?) from (.+)", re.I)
_AVOID = re.compile(r"\s*avoid (.+?)(?:\.|$)", re.I)


def _phrase(text: str) -> str:
    return _ARTICLES.sub("", text.strip().rstrip(".").strip()).lower()


def _slug(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "_", text).strip("_")


@dataclass
class RuleBasedDecomposerConfig:
    """Parameters of the rule-based decomposer.

    Attributes:
        remove_destination: where a removed object goes when the instruction does not say
            ("Remove the lid from the pot." -> place it on the platter, as in the paper's task).
    """

    remove_destination: str = "platter"

    def __post_init__(self) -> None:
        if not self.remove_destination.strip():
            raise ValueError("remove_destination must name an object, e.g. 'platter'")


class RuleBasedDecomposer:
    """Splits "Pick up X and place it in Y. Avoid Z." into pick X (until grasped) -> place in Y (until released)."""

    def __init__(self, config: RuleBasedDecomposerConfig | None = None) -> None:
        self.config = config or RuleBasedDecomposerConfig()

    def decompose(self, instruction: str) -> list[Stage]:
        avoid = tuple(_phrase(m) for m in _AVOID.findall(instruction))
        main = _AVOID.sub("", instruction).strip()
        sentence = main.split(".")[0].strip()
        removal = _REMOVE.fullmatch(sentence)
        if removal:
            obj = _phrase(removal.group(1))
            dest = _phrase(self.config.remove_destination)
            return [
                Stage(f"pick_{_slug(obj)}", "pick", obj, avoid, "grasped"),
                Stage(f"place_{_slug(obj)}_on_{_slug(dest)}", "place", dest, avoid, "released"),
            ]
        for pattern, first, second in _RULES:
            match = pattern.fullmatch(sentence)
            if match:
                obj, dest = _phrase(match.group(1)), _phrase(match.group(2))
                return [
                    Stage(f"{first}_{_slug(obj)}", first, obj, avoid, "grasped"),
                    Stage(f"{second}_{_slug(obj)}_{_slug(dest)}", second, dest, avoid, "released"),
                ]
        raise ValueError(
            f"no rule matches {instruction!r}; known forms: 'Pick up X and place it in Y', 'Stack X on top of Y', "
            "'Slot X into Y', 'Remove X from Y', 'Put X in Y', with an optional 'Avoid Z.'"
        )
