"""YAML behaviour-tree files: the format, its loader and validator, `--set` overrides and the tree builder.

The format, in short (docs/tree-format.md documents every key with examples)::

    afi_tree: 1                        # format version, required
    name: afi                          # optional, default: the file stem
    description: one line              # optional
    include:                           # optional: alias -> tree file (relative to this file, or a shipped name)
      intervene: afi_intervention.yaml
    plugins:                           # optional: instance id -> {kind, type, params}
      vla: {kind: vla, type: afi_flow, params: {}}
    episode:                           # optional runner settings (see EpisodeSettings)
      robot: robot
      max_steps: 250
    tree:                              # required: the root node
      sequence:
        name: Root
        children:
          - behaviour: ExecuteVLA      # a behaviour: class name, name:, params:, remap:
            params: {vla: vla}
          - subtree: intervene         # the `tree:` of an included file, inlined (its plugins merged)

Nodes are `behaviour:`, `subtree:`, the composites `sequence`, `selector` (memory), `parallel` (policy,
synchronise, selected) and the decorators `inverter`, `retry` (num_failures), `repeat` (num_success), `timeout`
(duration_s, clock), `oneshot` (policy), `rate_limit` (period_ticks | rate_hz), `success_is_running`,
`success_is_failure`, `failure_is_success`, `failure_is_running`, `running_is_failure`, `running_is_success`;
a composite's or decorator's keys go inside its mapping (`sequence: {name: ..., children: [...]}`).

Loading validates everything that can be known without building a plugin (behaviour and plugin names,
parameters through their dataclasses, plugin-instance references, remapped ports, includes) and reports every
error as `file:line:column: message (key: k); did you mean: a, b`.
"""

from afi_bt.treefile.builder import BuiltTree, build_tree, create_plugins
from afi_bt.treefile.decorators import RateLimit, TickTimeout
from afi_bt.treefile.definition import NODE_KINDS, EpisodeSettings, NodeDef, PluginDef, TreeDefinition
from afi_bt.treefile.errors import SourcePos, TreeError, TreeFileError
from afi_bt.treefile.loader import load_tree, resolve_tree_path, shipped_trees, validate_files
from afi_bt.treefile.overrides import apply_overrides
from afi_bt.treefile.validate import validate_main

__all__ = [
    "NODE_KINDS",
    "BuiltTree",
    "EpisodeSettings",
    "NodeDef",
    "PluginDef",
    "RateLimit",
    "SourcePos",
    "TickTimeout",
    "TreeDefinition",
    "TreeError",
    "TreeFileError",
    "apply_overrides",
    "build_tree",
    "create_plugins",
    "load_tree",
    "resolve_tree_path",
    "shipped_trees",
    "validate_files",
    "validate_main",
]
