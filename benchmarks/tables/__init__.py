"""``warehouse-bench tables`` and ``leaderboard``: the sweep engine, its store and each table.

* :mod:`~benchmarks.tables.command`: the ``tables`` command.
* :mod:`~benchmarks.tables.cells`: what one cell computes; :mod:`~benchmarks.tables.sweep` runs
  cells (inline, a process pool or Ray); :mod:`~benchmarks.tables.store` keeps each at once.
* :mod:`~benchmarks.tables.render`, :mod:`~benchmarks.tables.formatting`: Markdown, CSV, JSON.
* :mod:`~benchmarks.tables.headroom` (Table V), :mod:`~benchmarks.tables.ablation` (Table VI),
  :mod:`~benchmarks.tables.paper_table2` (the paper's figures beside ours).
* :mod:`~benchmarks.tables.leaderboard`: every policy and predictor in the stores, ranked.
"""
