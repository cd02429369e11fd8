"""Calibrations and studies behind the documented operating points (``python -m`` each).

* :mod:`~benchmarks.studies.load_calibration`: the presets' loads, measured with classic-km.
* :mod:`~benchmarks.studies.flow_calibration`: how predictable each task-flow profile is.
* :mod:`~benchmarks.studies.forecast_level`: a predictor's forecast in Hybrid-KM's terms.
* :mod:`~benchmarks.studies.operating_point`: the sweep around an operating point.
* :mod:`~benchmarks.studies.tdtgcn_ablation`: TDTGCN without each of its components.
"""
