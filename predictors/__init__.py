"""Task-flow predictors behind one interface (DESIGN 5).

``predictors.make(name, **config)`` builds one of :func:`available` (the statistical baselines
``zero``, ``last-value``, ``moving-average``, ``historical-average``, ``seasonal-naive`` and the
learned ``stgcn``, ``graph-wavenet``); every predictor has ``fit(dataset, config)``,
``predict(history) -> Forecast``, ``save(path)`` and ``load(path)``; ``predictors.load(path)``
reads any checkpoint.

The ``Forecast`` they return lives in ``warehouse_env.types`` so that ``allocators`` never needs
to import this package. Modules: :mod:`predictors.data` (loading, split, windows),
:mod:`predictors.features` (scaler, input features), :mod:`predictors.metrics` (MAE / RMSE /
WMAPE per horizon, unmasked), :mod:`predictors.baselines`, :mod:`predictors.train`
(``TrainConfig``, the trainer), :mod:`predictors.neural` (``NeuralPredictor``, any model behind
the interface).

Example::

    import predictors
    from warehouse_env.flow.profiles import generate_dataset

    data = generate_dataset("synthetic-bb", days=7)
    model = predictors.make("historical-average")
    model.fit(data)
    forecast = model.predict(data)  # mean, std: (6 sectors, 15 frames)
"""

from predictors.base import DatasetSignature, FitReport, Predictor, evaluate, forecast_split
from predictors.metrics import HORIZONS, horizon_metrics
from predictors.registry import available, load, make, register
from predictors.train import TrainConfig

__all__ = [
    "HORIZONS",
    "DatasetSignature",
    "FitReport",
    "Predictor",
    "TrainConfig",
    "available",
    "evaluate",
    "forecast_split",
    "horizon_metrics",
    "load",
    "make",
    "register",
]
