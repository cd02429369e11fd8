"""A warehouse ready to simulate: a partitioned roadmap, its ``G_H`` and its distance table.

Build one from a preset, an octile ``.map`` file or a roadmap JSON. Everything here is computed
once per map; the distance table is cached on disk (see :mod:`warehouse_env.world.distances`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from warehouse_env.world.distances import DEFAULT_MAX_DENSE_BYTES, DistanceTable
from warehouse_env.world.layouts import generate_layout, preset
from warehouse_env.world.mapfile import load_octile_map, resolve_map_path
from warehouse_env.world.roadmap import Roadmap
from warehouse_env.world.sectors import (
    DEFAULT_EPSILON,
    SectorGraph,
    partition_storage,
    sector_centres,
)


def default_sector_count(num_storage: int) -> int:
    """Sectors for a map file when the user gives none: about sqrt(storage / 10), in [2, 32]."""
    return int(np.clip(round(np.sqrt(num_storage / 10.0)), 2, 32))


@dataclass(frozen=True, eq=False)
class Warehouse:
    """A partitioned roadmap with its sector graph and distance table.

    Attributes:
        roadmap: The roadmap, with sector labels.
        sectors: The high-level graph ``G_H``.
        distances: Distances from every node to every storage node, station and sector centre.
    """

    roadmap: Roadmap
    sectors: SectorGraph
    distances: DistanceTable

    @property
    def name(self) -> str:
        return self.roadmap.name

    @classmethod
    def from_roadmap(
        cls,
        roadmap: Roadmap,
        *,
        sigma: float | None = None,
        epsilon: float = DEFAULT_EPSILON,
        cache_dir: str | Path | bool | None = None,
        progress: bool = False,
        max_dense_bytes: int = DEFAULT_MAX_DENSE_BYTES,
    ) -> Warehouse:
        """Builds the sector graph and the distance table of a partitioned roadmap.

        ``max_dense_bytes`` caps the distance table's memory (see
        :meth:`DistanceTable.build`): above it rows are computed on demand.
        """
        roadmap.check_connectivity()
        centre = sector_centres(roadmap)
        targets = np.concatenate([roadmap.storage_nodes, roadmap.station_nodes, centre])
        table = DistanceTable.build(
            roadmap,
            targets,
            cache_dir=cache_dir,
            progress=progress,
            max_dense_bytes=max_dense_bytes,
        )
        graph = SectorGraph.build(roadmap, table, sigma=sigma, epsilon=epsilon, centre=centre)
        return cls(roadmap=roadmap, sectors=graph, distances=table)

    @classmethod
    def from_preset(
        cls, name: str, *, cache_dir: str | Path | bool | None = None, progress: bool = False
    ) -> Warehouse:
        """The generated layout of preset ``name`` (``small``, ``middle``, ``large``)."""
        spec = preset(name)
        layout = generate_layout(spec.layout, name=name)
        labels = partition_storage(layout.roadmap, spec.sectors, groups=layout.block_of)
        return cls.from_roadmap(
            layout.roadmap.with_sectors(labels), cache_dir=cache_dir, progress=progress
        )

    @classmethod
    def from_file(
        cls,
        path: str | Path,
        *,
        sectors: int | None = None,
        connectivity: int = 4,
        cell_size_m: float = 1.0,
        cache_dir: str | Path | bool | None = None,
        progress: bool = False,
        max_dense_bytes: int = DEFAULT_MAX_DENSE_BYTES,
    ) -> Warehouse:
        """A warehouse from an octile ``.map`` file or a roadmap ``.json`` file.

        Args:
            path: The file, or the name of a bundled map
                (:func:`~warehouse_env.world.mapfile.bundled_maps`).
            sectors: Number of sectors; :func:`default_sector_count` for a ``.map``, the file's
                own partition for a ``.json`` that has one.
            connectivity: 4 or 8, for ``.map`` files.
            cell_size_m: Cell side in metres, for ``.map`` files.
            cache_dir: Distance-table cache folder (None = default, False = none).
            progress: Show progress while building the distance table.
            max_dense_bytes: The most memory the distance table may hold (2 GiB by default,
                which keeps ``warehouse_large``'s compact 1.9 GB table whole); above it rows
                are computed on demand, slower but in bounded memory.
        """
        path = resolve_map_path(path)
        if path.suffix.lower() == ".json":
            roadmap = Roadmap.load_json(path)
        else:
            roadmap = load_octile_map(path, cell_size_m=cell_size_m, connectivity=connectivity)
        if sectors is not None or roadmap.num_sectors == 0:
            count = (
                sectors if sectors is not None else default_sector_count(roadmap.storage_nodes.size)
            )
            roadmap = roadmap.with_sectors(partition_storage(roadmap, count))
        return cls.from_roadmap(
            roadmap, cache_dir=cache_dir, progress=progress, max_dense_bytes=max_dense_bytes
        )
