"""`afi validate FILE...`: check tree files and print their errors (the command line wires this in)."""

from __future__ import annotations

import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, TextIO

from afi_bt.treefile.errors import TreeError, TreeFileError
from afi_bt.treefile.loader import default_behaviours, expand_paths, load_tree, shipped_trees
from afi_bt.treefile.source import display_path


def validate_main(
    paths: Sequence[str],
    behaviours: Mapping[str, type] | None = None,
    registry: Any = None,
    out: TextIO | None = None,
    err: TextIO | None = None,
) -> int:
    """Validate tree files (paths, globs or shipped names; none: every shipped tree).

    Prints `FILE: ok` on `out` for each valid file and every error as `file:line:column: message` on `err`.

    Returns:
        0 when every file is valid, 2 otherwise (bad input).
    """
    out = out or sys.stdout
    err = err or sys.stderr
    targets, errors = expand_paths(paths) if paths else ([str(p) for p in shipped_trees().values()], [])
    if not targets and not errors:
        print("no tree files to validate", file=err)
        return 2
    if behaviours is None:
        behaviours = default_behaviours()
    if registry is None:
        from afi_bt.registry import default_registry

        registry = default_registry()
    for target in targets:
        try:
            load_tree(target, behaviours, registry)
        except TreeFileError as exc:
            errors.extend(exc.errors)
        else:
            print(f"{display_path(Path(target))}: ok", file=out)
    seen: set[TreeError] = set()
    for error in errors:
        if error not in seen:
            seen.add(error)
            print(error, file=err)
    return 2 if errors else 0
