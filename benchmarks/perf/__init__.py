"""Speed and memory scripts (``python -m benchmarks.perf.NAME --help``): medians and ratios.

``env`` (env steps/s), ``hybrid`` (Hybrid-KM against classic-km), ``predictors`` (training
epochs), ``recording``, ``replay`` (page frames/s), ``scale`` (hundreds of robots), ``world``
(distance tables, caches, episodes), and ``flop_floor`` (the arithmetic floor of an epoch).
"""
