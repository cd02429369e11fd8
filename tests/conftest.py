"""Shared fixtures: tiny hand-built warehouses whose numbers can be worked out by hand."""

from __future__ import annotations

import os
from collections.abc import Callable

import numpy as np
import pytest
from hypothesis import settings

from warehouse_env.types import NodeRole
from warehouse_env.world.distances import DistanceTable
from warehouse_env.world.mapfile import BUNDLED_MAPS_DIR
from warehouse_env.world.roadmap import Roadmap
from warehouse_env.world.sectors import SectorGraph, sector_centres
from warehouse_env.world.warehouse import Warehouse

# Property tests draw the same examples on every run (a deterministic suite, in CI too); set
# HYPOTHESIS_PROFILE=explore to search new examples.
settings.register_profile("default", derandomize=True, print_blob=True)
settings.register_profile("explore", derandomize=False, max_examples=500)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))

# The real maps ship with the package (warehouse_env/world/maps/): a plain clone has them.
MAPS_DIR = BUNDLED_MAPS_DIR


@pytest.fixture(autouse=True)
def _private_cache(
    tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Keeps every test's distance cache out of the user's home directory."""
    monkeypatch.setenv("WAREHOUSE_ENV_CACHE", str(tmp_path_factory.getbasetemp() / "cache"))


_BUNDLED: dict[str, Warehouse] = {}


@pytest.fixture(scope="session")
def bundled_warehouse() -> Callable[[str], Warehouse]:
    """The warehouse of a bundled map by name, built once per test session.

    Its distance table is kept in memory only (``warehouse_large``'s is 1.9 GB: built in about
    40 s, never written to disk by the tests).
    """

    def get(name: str) -> Warehouse:
        if name not in _BUNDLED:
            _BUNDLED[name] = Warehouse.from_file(name, cache_dir=False)
        return _BUNDLED[name]

    return get


def corridor_warehouse() -> Warehouse:
    """A straight corridor, 10 m between nodes, both directions::

    x:   0         10       20          30       40
        0 station  1 aisle  2 storage   3 aisle  4 storage
                            (sector 0)           (sector 1)
    """
    xy = np.array([[0.0, 0.0], [10.0, 0.0], [20.0, 0.0], [30.0, 0.0], [40.0, 0.0]])
    role = np.array(
        [NodeRole.STATION, NodeRole.AISLE, NodeRole.STORAGE, NodeRole.AISLE, NodeRole.STORAGE]
    )
    src = np.array([0, 1, 1, 2, 2, 3, 3, 4])
    dst = np.array([1, 0, 2, 1, 3, 2, 4, 3])
    sector = np.array([-1, -1, 0, -1, 1])
    return warehouse_of(Roadmap.from_edges(xy, role, src, dst, name="corridor", sector=sector))


def warehouse_of(roadmap: Roadmap, sigma: float = 10.0) -> Warehouse:
    """A hand-built roadmap with its sector graph and an in-memory distance table."""
    centre = sector_centres(roadmap)
    targets = np.concatenate([roadmap.storage_nodes, roadmap.station_nodes, centre])
    table = DistanceTable.build(roadmap, targets, cache_dir=False)
    graph = SectorGraph.build(roadmap, table, sigma=sigma, centre=centre)
    return Warehouse(roadmap=roadmap, sectors=graph, distances=table)


@pytest.fixture
def corridor() -> Warehouse:
    return corridor_warehouse()
