"""The roadmap's JSON format: columnar, so that a user can write it from any tool.

::

    {"format": "warehouse_env.roadmap", "version": 1, "name": "my-warehouse",
     "nodes": {"x": [...], "y": [...], "role": ["aisle" | "storage" | "station" | "highway", ...],
               "sector": [-1 | 0..K-1, ...],            # optional, -1 = not in a sector
               "row": [...], "col": [...]},             # optional, grid cell of each node
     "edges": {"source": [...], "target": [...], "length": [...]}}   # directed, metres

:class:`~warehouse_env.world.roadmap.Roadmap` reads and writes it (``save_json``, ``load_json``,
``to_json_dict``, ``from_json_dict``) through the functions here, which turn its columns into the
JSON object and a JSON object, checked field by field, into the arguments of
:meth:`Roadmap.from_edges <warehouse_env.world.roadmap.Roadmap.from_edges>`. The format lives
apart from the type, which it reaches only through those columns (:class:`RoadmapColumns`).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from warehouse_env.types import NodeRole
from warehouse_env.world.roadmap_checks import ROLE_BY_NAME, ROLE_NAMES, RoadmapError

__all__ = [
    "JSON_FORMAT",
    "JSON_VERSION",
    "RoadmapColumns",
    "from_edges_arguments",
    "read_json",
    "to_json_dict",
    "write_json",
]

JSON_FORMAT = "warehouse_env.roadmap"  # the id files carry (the module moved; the format did not)
JSON_VERSION = 1


class RoadmapColumns(Protocol):
    """What the JSON writer reads of a roadmap (a :class:`~warehouse_env.world.roadmap.Roadmap`)."""

    @property
    def name(self) -> str: ...
    @property
    def xy(self) -> np.ndarray: ...  # (num_nodes, 2)
    @property
    def role(self) -> np.ndarray: ...  # (num_nodes,)
    @property
    def sector(self) -> np.ndarray: ...  # (num_nodes,)
    @property
    def cell(self) -> np.ndarray | None: ...  # (num_nodes, 2)
    @property
    def edge_sources(self) -> np.ndarray: ...  # (num_edges,)
    @property
    def indices(self) -> np.ndarray: ...  # (num_edges,)
    @property
    def length(self) -> np.ndarray: ...  # (num_edges,)


def to_json_dict(roadmap: RoadmapColumns) -> dict[str, Any]:
    """The JSON object of ``roadmap`` (see the module docstring)."""
    nodes: dict[str, Any] = {
        "x": roadmap.xy[:, 0].tolist(),
        "y": roadmap.xy[:, 1].tolist(),
        "role": [ROLE_NAMES[NodeRole(int(r))] for r in roadmap.role],
        "sector": roadmap.sector.tolist(),
    }
    if roadmap.cell is not None:
        nodes["row"] = roadmap.cell[:, 0].tolist()
        nodes["col"] = roadmap.cell[:, 1].tolist()
    return {
        "format": JSON_FORMAT,
        "version": JSON_VERSION,
        "name": roadmap.name,
        "nodes": nodes,
        "edges": {
            "source": roadmap.edge_sources.tolist(),
            "target": roadmap.indices.tolist(),
            "length": roadmap.length.tolist(),
        },
    }


def write_json(roadmap: RoadmapColumns, path: str | Path) -> None:
    """Writes ``roadmap`` at ``path`` in the format of this module's docstring."""
    Path(path).write_text(json.dumps(to_json_dict(roadmap)))


def read_json(path: Path) -> Any:
    """The JSON value in the file ``path``.

    Raises:
        RoadmapError: Naming the file when it cannot be read or is not valid JSON.
    """
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError) as exc:
        raise RoadmapError(f"{path}: cannot read roadmap JSON: {exc}") from exc
    except json.JSONDecodeError as exc:
        raise RoadmapError(f"{path}: not valid JSON (line {exc.lineno}): {exc.msg}") from exc
    return data


def from_edges_arguments(data: Any, source: str = "<json>") -> dict[str, Any]:
    """The arguments of ``Roadmap.from_edges`` that a JSON object gives.

    Raises:
        RoadmapError: Naming ``source`` and the field when anything is missing or malformed.
    """
    if not isinstance(data, dict):
        raise RoadmapError(f"{source}: the top level must be an object")
    if data.get("format") != JSON_FORMAT:
        raise RoadmapError(
            f"{source}: 'format' is {data.get('format')!r}; expected {JSON_FORMAT!r}"
        )
    if data.get("version") != JSON_VERSION:
        raise RoadmapError(
            f"{source}: 'version' is {data.get('version')!r}; this package reads {JSON_VERSION}"
        )
    nodes = _json_section(data, "nodes", source)
    edges = _json_section(data, "edges", source)
    x = _json_array(nodes, "nodes", "x", source, float)
    y = _json_array(nodes, "nodes", "y", source, float)
    roles_raw = nodes.get("role")
    if not isinstance(roles_raw, list) or len(roles_raw) != len(x):
        raise RoadmapError(f"{source}: nodes.role must be a list of {len(x)} role names")
    role = np.empty(len(roles_raw), dtype=np.int8)
    for i, name in enumerate(roles_raw):
        if name not in ROLE_BY_NAME:
            raise RoadmapError(
                f"{source}: nodes.role[{i}] is {name!r}; expected one of {sorted(ROLE_BY_NAME)}"
            )
        role[i] = ROLE_BY_NAME[name]
    if len(y) != len(x):
        raise RoadmapError(f"{source}: nodes.y has {len(y)} entries; nodes.x has {len(x)}")
    sector = _json_array(nodes, "nodes", "sector", source, int, optional=True, size=len(x))
    cell = None
    if "row" in nodes or "col" in nodes:
        row = _json_array(nodes, "nodes", "row", source, int, size=len(x))
        col = _json_array(nodes, "nodes", "col", source, int, size=len(x))
        cell = np.stack([row, col], axis=1)
    src = _json_array(edges, "edges", "source", source, int)
    dst = _json_array(edges, "edges", "target", source, int, size=len(src))
    length = _json_array(edges, "edges", "length", source, float, optional=True, size=len(src))
    return {
        "xy": np.stack([x, y], axis=1),
        "role": role,
        "source_nodes": src,
        "target_nodes": dst,
        "length": length,
        "name": str(data.get("name", Path(source).stem)),
        "sector": sector,
        "cell": cell,
        "source": source,
    }


def _json_section(data: dict[str, Any], key: str, source: str) -> dict[str, Any]:
    section = data.get(key)
    if not isinstance(section, dict):
        raise RoadmapError(f"{source}: missing object {key!r}")
    return section


def _json_array(
    section: dict[str, Any],
    section_name: str,
    key: str,
    source: str,
    kind: type,
    *,
    optional: bool = False,
    size: int | None = None,
) -> Any:
    if key not in section:
        if optional:
            return None
        raise RoadmapError(f"{source}: missing list {section_name}.{key}")
    values = section[key]
    if not isinstance(values, list):
        raise RoadmapError(f"{source}: {section_name}.{key} must be a list")
    if size is not None and len(values) != size:
        raise RoadmapError(
            f"{source}: {section_name}.{key} has {len(values)} entries; expected {size}"
        )
    for i, value in enumerate(values):
        ok = isinstance(value, int | float) and not isinstance(value, bool)
        if kind is int:
            ok = isinstance(value, int) and not isinstance(value, bool)
        if not ok:
            raise RoadmapError(
                f"{source}: {section_name}.{key}[{i}] is {value!r}; expected a {kind.__name__}"
            )
    return np.asarray(values, dtype=np.float64 if kind is float else np.int64)
