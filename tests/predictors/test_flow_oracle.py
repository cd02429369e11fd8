"""Tests of the flow-oracle reference predictor."""

from __future__ import annotations

import numpy as np
import pytest

import predictors
from warehouse_env.flow.formats import TaskFlowDataset
from warehouse_env.flow.profiles import generate_dataset


def test_flow_oracle__forecasts_what_the_generator_knows() -> None:
    data = generate_dataset("synthetic-bb", days=2, seed=1)
    oracle = predictors.make("flow-oracle")
    oracle.fit(data)
    frames = np.array([500, 2000, 3000])
    batched = oracle.predict_at(data, frames)
    expected, _ = data.source.model.oracle_forecast(frames, 15)
    assert np.array_equal(batched, expected)
    one = oracle.predict(data.slice_frames(0, 2000))
    assert one.mean.shape == (6, 15) and one.frame == 2000
    assert np.array_equal(one.mean.T, np.maximum(batched[1], 0.0))
    assert np.all(one.std > 0)


def test_flow_oracle__refuses_a_data_set_without_its_generator() -> None:
    data = generate_dataset("synthetic-bb", days=2, seed=1)
    plain = TaskFlowDataset(name="from-file", counts=data.counts, interval_s=30.0)
    with pytest.raises(
        ValueError, match=r"flow-oracle reads the wave-flow generator.*'from-file' has none"
    ):
        predictors.make("flow-oracle").fit(plain)
    poisson = generate_dataset("synthetic-bb", days=2, seed=1, flow="poisson")
    with pytest.raises(ValueError, match="flow-oracle reads the wave-flow generator"):
        predictors.make("flow-oracle").fit(poisson)


def test_flow_oracle__saves_and_loads_as_a_stateless_reference(tmp_path) -> None:  # type: ignore[no-untyped-def]
    data = generate_dataset("synthetic-bb", days=2, seed=1)
    oracle = predictors.make("flow-oracle")
    oracle.fit(data)
    oracle.save(tmp_path / "oracle.pt")
    again = predictors.load(tmp_path / "oracle.pt")
    assert np.array_equal(again.predict_at(data, [700]), oracle.predict_at(data, [700]))
