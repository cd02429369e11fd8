"""``warehouse-bench map-info``: nodes, edges, sectors, stations, storage and ``G_H`` of a map."""

from __future__ import annotations

import argparse
from typing import Any

from benchmarks.cli_args import add_map_args, load_warehouse, print_json, progress_wanted
from warehouse_env.world.layouts import PRESETS

__all__ = ["add_map_info_parser", "cmd_map_info"]


def add_map_info_parser(sub: Any) -> None:
    """Adds the ``map-info`` subcommand."""
    info = sub.add_parser(
        "map-info",
        help="counts of a preset or map file",
        description="Prints nodes, edges, sectors, stations, storage and the G_H summary.",
    )
    add_map_args(info)
    info.add_argument("--json", action="store_true", help="print one JSON object")
    info.set_defaults(func=cmd_map_info)


def cmd_map_info(args: argparse.Namespace) -> int:
    warehouse = load_warehouse(args, progress_wanted(args))
    info: dict[str, Any] = {"name": warehouse.name, **warehouse.roadmap.counts()}
    graph = warehouse.sectors
    info.update(
        {
            "sector_sizes": graph.size.tolist(),
            "sector_centres": graph.centre.tolist(),
            "adjacency_sigma_m": graph.sigma,
            "adjacency_epsilon": graph.epsilon,
            "adjacency_edges": int((graph.adjacency > 0).sum()),
            "hyperedges": graph.num_hyperedges,
            "relation_pairs": {
                name: int(graph.relations[k].sum() // 2)
                for k, name in enumerate(graph.relation_names)
            },
            "source": warehouse.roadmap.source,
        }
    )
    if args.preset and not args.map:
        spec = PRESETS[args.preset]
        info["paper_table_1"] = {
            "nodes": spec.paper_nodes,
            "edges": spec.paper_edges,
            "sectors": spec.sectors,
        }
    if args.json:
        print_json(info)
    else:
        for key, value in info.items():
            print(f"{key:>20}: {value}")
    return 0
