"""The paper's Table II WMAPE (its private data sets TG, JA and BB), to print beside ours.

The paper's rows are its backbones behind the Gaussian-kernel embedding ("for fairness"), so
they stand beside our ``+embed`` variants; its "ours" is TDTGCN. Its data are real factory task
flows, ours synthetic stand-ins: the columns sit side by side to compare the shape of the
results (which models lead, how the error grows with the horizon), not to match numbers.
"""

from __future__ import annotations

PAPER_WMAPE: dict[str, dict[str, tuple[float, float, float, float]]] = {
    # data set -> our predictor name -> WMAPE at horizons 3, 5, 10, 15 (the paper's Table II)
    "synthetic-tg": {
        "stgcn+embed": (0.2603, 0.3497, 0.4610, 0.6126),
        "graph-wavenet+embed": (0.2503, 0.3614, 0.4819, 0.5827),
        "ddstgcn+embed": (0.2256, 0.3163, 0.4577, 0.5667),
        "stsgcn+embed": (0.2149, 0.3097, 0.4256, 0.5616),
        "d2stgnn+embed": (0.2319, 0.2972, 0.4263, 0.5741),
        "tdtgcn": (0.2036, 0.2742, 0.4258, 0.5644),
    },
    "synthetic-ja": {
        "stgcn+embed": (0.2328, 0.3229, 0.4695, 0.6361),
        "graph-wavenet+embed": (0.2461, 0.3665, 0.4883, 0.5372),
        "ddstgcn+embed": (0.2336, 0.2748, 0.4412, 0.5022),
        "stsgcn+embed": (0.2158, 0.2687, 0.4059, 0.4951),
        "d2stgnn+embed": (0.2207, 0.2866, 0.4360, 0.6194),
        "tdtgcn": (0.2101, 0.2601, 0.3989, 0.4882),
    },
    "synthetic-bb": {
        "stgcn+embed": (0.2461, 0.3864, 0.5226, 0.6394),
        "graph-wavenet+embed": (0.2134, 0.3941, 0.5688, 0.5433),
        "ddstgcn+embed": (0.1944, 0.3646, 0.5156, 0.5371),
        "stsgcn+embed": (0.1735, 0.3473, 0.5345, 0.5191),
        "d2stgnn+embed": (0.1764, 0.3648, 0.5437, 0.5261),
        "tdtgcn": (0.1524, 0.3246, 0.4719, 0.5046),
    },
}
PAPER_HORIZONS = (3, 5, 10, 15)


def paper_wmape(dataset: str, predictor: str, horizon: int) -> float | None:
    """The paper's WMAPE for our ``predictor`` on ``dataset`` at ``horizon``, or None."""
    row = PAPER_WMAPE.get(dataset, {}).get(predictor)
    if row is None or horizon not in PAPER_HORIZONS:
        return None
    return row[PAPER_HORIZONS.index(horizon)]
