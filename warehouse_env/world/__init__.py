"""The warehouse world: what robots drive on, and how far apart things are.

* :mod:`~warehouse_env.world.roadmap`: the roadmap graph ``G = (V, E)`` as CSR arrays;
  :mod:`~warehouse_env.world.roadmap_checks`: the checks of its arrays and ``RoadmapError``;
  :mod:`~warehouse_env.world.roadmap_json`: its JSON format.
* :mod:`~warehouse_env.world.layouts`: parametric layouts, the presets and their loads.
* :mod:`~warehouse_env.world.mapfile`: octile ``.map`` files and the bundled maps (``maps/``).
* :mod:`~warehouse_env.world.sectors`: sectors and the high-level graph ``G_H``.
* :mod:`~warehouse_env.world.distances`, :mod:`~warehouse_env.world.distance_rows`,
  :mod:`~warehouse_env.world.distance_cache`: shortest-path tables and their disk cache.
* :mod:`~warehouse_env.world.placement`: where in a sector a robot waits.
* :mod:`~warehouse_env.world.warehouse`: all of it together, ready to simulate.
"""
