"""The predictor registry: ``make(name, **config)``, ``available()``, ``register``, ``load``.

Built in: the statistical baselines ``zero``, ``last-value``, ``moving-average``,
``historical-average``, ``seasonal-naive``, the privileged reference ``flow-oracle`` (the
waves in progress of a synthetic data set's generator, :mod:`predictors.flow_oracle`), and the
learned ``stgcn``, ``graph-wavenet`` and ``tdtgcn`` (imported
lazily, on first ``make``, from ``predictors.stgcn`` / ``predictors.graph_wavenet`` /
``predictors.tdtgcn``), the paper's other Table II backbones ``ddstgcn``, ``stsgcn`` and
``d2stgnn`` (``predictors.ddstgcn`` / ``.stsgcn`` / ``.d2stgnn``, also lazy), plus a ``+embed``
variant of every backbone (``stgcn+embed``, ``graph-wavenet+embed``, ``ddstgcn+embed``, ...): the
backbone behind TDTGCN's Gaussian-kernel embedding (``predictors.embedding``; the paper's "for
fairness"), and TDTGCN's ablation variants ``tdtgcn-no-fft``, ``tdtgcn-no-dwt``, ... (one
component switched off each, :data:`TDTGCN_ABLATIONS`).

``load(path)`` reads a checkpoint, rebuilds the predictor with ``make(saved name, **saved
config)`` and restores its fitted state; a checkpoint of a name not registered here (for example
a model registered by a test or a plug-in) needs that ``register`` call first.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

from predictors.base import DatasetSignature, Predictor, read_checkpoint

__all__ = ["EMBEDDED", "TDTGCN_ABLATIONS", "available", "load", "make", "register"]

Factory = Callable[..., Predictor]
_REGISTRY: dict[str, Factory] = {}


def register(name: str, factory: Factory, *, overwrite: bool = False) -> None:
    """Register ``factory(**config) -> Predictor`` under ``name``.

    Raises:
        ValueError: ``name`` is taken (unless ``overwrite``) or not a non-empty string.
    """
    if not isinstance(name, str) or not name:
        raise ValueError(f"predictor name must be a non-empty string, got {name!r}")
    if name in _REGISTRY and not overwrite:
        raise ValueError(f"predictor {name!r} is already registered (pass overwrite=True)")
    _REGISTRY[name] = factory


def available() -> list[str]:
    """Registered names, sorted."""
    return sorted(_REGISTRY)


def make(name: str, **config: Any) -> Predictor:
    """Build an unfitted predictor.

    Args:
        name: A registered name (see :func:`available`).
        **config: Options of that predictor (for learned ones: model config fields,
            :class:`~predictors.train.TrainConfig` fields, ``input_frames``, ``horizon``,
            ``time_of_day``, ``day_of_week``).

    Raises:
        ValueError: Unknown name (the message lists the known ones) or invalid options.
    """
    try:
        factory = _REGISTRY[name]
    except (KeyError, TypeError):
        raise ValueError(
            f"unknown predictor {name!r}; available: {', '.join(available())}"
        ) from None
    try:
        return factory(**config)
    except TypeError as err:
        raise ValueError(f"{name}: invalid options {sorted(config)}: {err}") from err
    except ImportError as err:
        raise ValueError(f"{name}: its model package could not be imported ({err})") from err


def load(path: str | os.PathLike[str]) -> Predictor:
    """Load any saved predictor (dispatching on the name saved in the checkpoint).

    Raises:
        ValueError: Missing / corrupt / foreign file, unknown name, or a state that does not fit
            the saved config; the message names the file.
    """
    payload = read_checkpoint(path)
    name = payload["name"]
    if name not in _REGISTRY:
        raise ValueError(
            f"checkpoint {os.fspath(path)!r} holds predictor {name!r}, which is not registered "
            f"(available: {', '.join(available())}); register it before loading"
        )
    try:
        predictor = make(name, **dict(payload["config"]))
        signature = DatasetSignature.from_dict(payload["signature"])
    except (ValueError, TypeError) as err:
        raise ValueError(f"checkpoint {os.fspath(path)!r}: config does not rebuild: {err}") from err
    predictor.signature = signature
    predictor._restore(payload["state"], path)
    return predictor


# ------------------------------------------------------------------------------- built-ins
def _baseline(cls_name: str) -> Factory:
    def factory(**config: Any) -> Predictor:
        from predictors import baselines

        cls: type[Predictor] = getattr(baselines, cls_name)
        return cls(**config)

    return factory


def _flow_oracle(**config: Any) -> Predictor:
    from predictors.flow_oracle import FlowOracle

    return FlowOracle(**config)


def _stgcn(**config: Any) -> Predictor:
    from predictors.neural import NeuralPredictor
    from predictors.stgcn import STGCN, STGCNConfig  # lazy: the model package

    return NeuralPredictor.build("stgcn", STGCN, STGCNConfig, **config)


def _graph_wavenet(**config: Any) -> Predictor:
    from predictors.graph_wavenet import GraphWaveNet, GraphWaveNetConfig  # lazy
    from predictors.neural import NeuralPredictor

    return NeuralPredictor.build("graph-wavenet", GraphWaveNet, GraphWaveNetConfig, **config)


def _stgcn_embed(**config: Any) -> Predictor:
    from predictors.neural import NeuralPredictor
    from predictors.stgcn import EmbeddedSTGCN, STGCNEmbedConfig  # lazy

    return NeuralPredictor.build("stgcn+embed", EmbeddedSTGCN, STGCNEmbedConfig, **config)


def _graph_wavenet_embed(**config: Any) -> Predictor:
    from predictors.graph_wavenet import EmbeddedGraphWaveNet, GraphWaveNetEmbedConfig  # lazy
    from predictors.neural import NeuralPredictor

    return NeuralPredictor.build(
        "graph-wavenet+embed", EmbeddedGraphWaveNet, GraphWaveNetEmbedConfig, **config
    )


def _tdtgcn(**config: Any) -> Predictor:
    return _tdtgcn_named("tdtgcn", **config)


def _tdtgcn_named(name: str, **config: Any) -> Predictor:
    from predictors.neural import NeuralPredictor
    from predictors.tdtgcn import TDTGCN, TDTGCNConfig  # lazy

    # Its uncertainty is the reverse mapping's calibrated spread; MC dropout (a second, batched
    # pass, ~3x the forecast time) only when asked for with mc_samples=...
    if "train" not in config:
        config.setdefault("mc_samples", 0)
    return NeuralPredictor.build(name, TDTGCN, TDTGCNConfig, **config)


def _tdtgcn_without(name: str, flag: str) -> Factory:
    """TDTGCN with one component switched off (``flag`` False), under its own name, so that an
    ablation variant is a Table II row like any model (trained and stored by the same protocol)."""

    def factory(**config: Any) -> Predictor:
        if config.get(flag, False) is not False:
            raise ValueError(f"{name} is TDTGCN with {flag}=False; got {flag}={config[flag]!r}")
        return _tdtgcn_named(name, **{**config, flag: False})

    return factory


TDTGCN_ABLATIONS = {
    f"tdtgcn-no-{flag[4:].replace('_', '-')}": flag
    for flag in (
        "use_fft",
        "use_dwt",
        "use_embedding",
        "use_reverse_mapping",
        "use_dgcn",
        "use_hypergraph",
        "use_hetero",
    )
}
"""TDTGCN's ablation variants (``tdtgcn-no-fft``, ...) by the component switch each turns off
(:data:`predictors.tdtgcn.config.ABLATION_FLAGS`, which a test keeps equal)."""


def _lazy_neural(name: str, package: str, model: str, config: str) -> Factory:
    """A factory that imports ``package`` on first use and builds its ``model`` / ``config``."""

    def factory(**options: Any) -> Predictor:
        import importlib

        from predictors.neural import NeuralPredictor

        module = importlib.import_module(package)
        return NeuralPredictor.build(
            name, getattr(module, model), getattr(module, config), **options
        )

    return factory


# The paper's other Table II backbones (DDSTGCN, STSGCN, D2STGNN) and their +embed variants.
_MORE_BACKBONES = {
    "ddstgcn": ("predictors.ddstgcn", "DDSTGCN"),
    "stsgcn": ("predictors.stsgcn", "STSGCN"),
    "d2stgnn": ("predictors.d2stgnn", "D2STGNN"),
}

EMBEDDED = {
    "stgcn": "stgcn+embed",
    "graph-wavenet": "graph-wavenet+embed",
    **{name: f"{name}+embed" for name in _MORE_BACKBONES},
}
"""Learned baselines that have a ``+embed`` variant (the CLI's ``--embed``)."""

register("zero", _baseline("ZeroPredictor"))
register("last-value", _baseline("LastValue"))
register("moving-average", _baseline("MovingAverage"))
register("historical-average", _baseline("HistoricalAverage"))
register("seasonal-naive", _baseline("SeasonalNaive"))
register("flow-oracle", _flow_oracle)
register("stgcn", _stgcn)
register("graph-wavenet", _graph_wavenet)
register("stgcn+embed", _stgcn_embed)
register("graph-wavenet+embed", _graph_wavenet_embed)
register("tdtgcn", _tdtgcn)
for _name, _flag in TDTGCN_ABLATIONS.items():
    register(_name, _tdtgcn_without(_name, _flag))
for _name, (_package, _cls) in _MORE_BACKBONES.items():
    register(_name, _lazy_neural(_name, _package, _cls, f"{_cls}Config"))
    register(
        f"{_name}+embed",
        _lazy_neural(f"{_name}+embed", _package, f"Embedded{_cls}", f"{_cls}EmbedConfig"),
    )
