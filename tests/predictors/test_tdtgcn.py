"""TDTGCN components one by one: FFT periods, DWT reconstruction, hypergraph convolution by hand,
graph structures, gradients, ablation flags, overfitting, uncertainty, batch independence."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import pywt
import torch
from torch import nn

from predictors.tdtgcn import TDTGCN, TDTGCNConfig
from predictors.tdtgcn.blocks import (
    DWTBands,
    FFTPeriodBlock,
    GraphTensors,
    HypergraphConv,
    ReverseMapping,
    dominant_periods,
    graph_structures,
    wavelet_band_operators,
)
from predictors.train import ModelOutput
from tests.predictors.helpers import kernel_adjacency

TINY = TDTGCNConfig(
    channels=8,
    skip_channels=8,
    end_channels=8,
    embed_kernels=4,
    mixture_components=3,
    node_embedding_dim=4,
    dropout=0.0,
)


def _model(config: TDTGCNConfig = TINY, n: int = 6, f: int = 3, horizon: int = 4) -> TDTGCN:
    torch.manual_seed(0)
    return TDTGCN(config, n, f, 12, horizon, kernel_adjacency(n))


# ------------------------------------------------------------------------------- FFT
@pytest.mark.parametrize("period", [4, 6, 8, 12])
def test_fft__finds_the_period_of_a_sine_in_noise(period: int) -> None:
    rng = np.random.default_rng(period)
    t = np.arange(48)
    x = np.sin(2 * np.pi * t / period + 0.3) + 0.5 * rng.standard_normal((5, 48))
    periods, amps = dominant_periods(torch.tensor(x, dtype=torch.float32), k_top=2)
    assert periods.shape == (5, 2) and (amps[:, 0] >= amps[:, 1]).all()
    assert (periods[:, 0] == period).all()


def test_fft_block__weights_the_planted_period_most_and_keeps_shape() -> None:
    t = torch.arange(24, dtype=torch.float32)
    x = torch.sin(2 * np.pi * t / 6).expand(2, 3, 4, 24).clone()  # (B, C, N, T)
    x = x + 0.2 * torch.randn(2, 3, 4, 24, generator=torch.Generator().manual_seed(0))
    block = FFTPeriodBlock(3, 24, k_top=3, kernel=3)
    weights = block.period_weights(x)  # (B, N, P)
    torch.testing.assert_close(weights.sum(-1), torch.ones(2, 4))
    best = [block.periods[i] for i in weights.argmax(-1).flatten().tolist()]
    assert best == [6] * 8
    assert block(x).shape == x.shape


# ------------------------------------------------------------------------------- DWT
@pytest.mark.parametrize(
    ("wavelet", "levels", "frames"),
    [("db1", 2, 12), ("db2", 2, 12), ("sym2", 1, 7), ("db1", 5, 12)],
)
def test_dwt__identity_mix_reconstructs_the_input(wavelet: str, levels: int, frames: int) -> None:
    block = DWTBands(3, frames, wavelet, levels)
    block.set_identity()
    x = torch.randn(2, 3, 5, frames)
    bands = block.bands(x)
    assert bands.shape == (2, 3, block.num_bands, 5, frames)
    torch.testing.assert_close(bands.sum(2), x, atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(block(x), x, atol=1e-5, rtol=1e-5)


def test_dwt__bands_are_pywavelets_multiresolution_parts() -> None:
    x = np.random.default_rng(0).standard_normal(12)
    ops = wavelet_band_operators(12, "db2", 2)
    coeffs = pywt.wavedec(x, "db2", mode="periodization", level=2)
    detail1 = [np.zeros_like(c) for c in coeffs]
    detail1[2] = coeffs[2]  # cD1, the finest band
    np.testing.assert_allclose(
        ops[2] @ x, pywt.waverec(detail1, "db2", mode="periodization"), atol=1e-5
    )
    assert ops.shape == (3, 12, 12)


# ------------------------------------------------------------------------------- hypergraph
def test_hypergraph_conv__equals_the_formula_by_hand_on_three_nodes() -> None:
    # A path 0 - 1 - 2: hyperedges e0 = {0, 1}, e1 = {1, 2}.
    adjacency = np.array([[0.0, 0.5, 0.0], [0.5, 0.0, 0.2], [0.0, 0.2, 0.0]])
    g = graph_structures(adjacency)
    incidence = np.array([[1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    np.testing.assert_array_equal(g.incidence, incidence)
    np.testing.assert_allclose(g.edge_distance, np.sqrt(-np.log([0.5, 0.2])), rtol=1e-6)
    conv = HypergraphConv(1, 1, num_edges=2, order=1)
    with torch.no_grad():
        conv.psi.copy_(torch.tensor([2.0, 0.5]))
        conv.theta.weight.copy_(torch.tensor([0.7, -1.3]).view(1, 2, 1, 1))  # Theta^0, Theta^1
        conv.theta.bias.zero_()
    x = np.array([1.0, 2.0, 4.0])
    # By hand: Dv = diag(1, 2, 1), De = diag(2, 2); M_i = Dv^-1/2 H Psi^i De^-1/2 H^T Dv^-1/2.
    # Entry (u, v) = sum_e H_ue H_ve psi_e^i / (sqrt(dv_u) sqrt(de_e) sqrt(dv_v)), s = 1/sqrt(2).
    s = 1 / np.sqrt(2)
    m0 = np.array([[s, s**2, 0.0], [s**2, 2 * s**3, s**2], [0.0, s**2, s]])
    m1 = np.array(
        [
            [2 * s, 2 * s**2, 0.0],
            [2 * s**2, (2 + 0.5) * s**3, 0.5 * s**2],
            [0.0, 0.5 * s**2, 0.5 * s],
        ]
    )
    expected = 0.7 * m0 @ x - 1.3 * m1 @ x
    ops = conv.operators(torch.tensor(incidence, dtype=torch.float32)).detach().numpy()
    np.testing.assert_allclose(ops[0], m0, rtol=1e-5)
    np.testing.assert_allclose(ops[1], m1, rtol=1e-5)
    out = conv(
        torch.tensor(x, dtype=torch.float32).view(1, 1, 3, 1), torch.tensor(incidence).float()
    )
    np.testing.assert_allclose(out.view(3).detach().numpy(), expected, rtol=1e-5)


def test_graph_structures__relation_types_and_no_edges() -> None:
    # Path 0 - 1 - 2 - 3 with one strong link (0, 1) and weak ones.
    a = np.zeros((4, 4))
    a[0, 1] = a[1, 0] = 0.9
    a[1, 2] = 0.3  # one direction only: still a hyperedge
    a[2, 3] = a[3, 2] = 0.2
    g = graph_structures(a, strong_quantile=0.5)
    assert g.edges.tolist() == [[0, 1], [1, 2], [2, 3]]
    strong, weak, two_hop = g.relations
    assert strong[0, 1] == strong[1, 0] == 1 and strong.sum() == 4  # (0,1) and (1,2) at >= median
    assert weak.sum() == 2 and weak[2, 3] == 1
    assert two_hop[0, 2] == two_hop[1, 3] == 1 and two_hop.sum() == 4 and two_hop[0, 3] == 0
    for r in g.relations:
        np.testing.assert_array_equal(r, r.T)
        assert np.all(np.diag(r) == 0)
    empty = graph_structures(np.zeros((3, 3)))
    assert empty.incidence.shape == (3, 0) and empty.relations.sum() == 0
    model = TDTGCN(TINY, 3, 1, 12, 2, np.zeros((3, 3)))  # no edges at all: still runs
    assert model(torch.randn(2, 12, 3, 1)).mean.shape == (2, 2, 3)
    single = TDTGCN(TINY, 1, 1, 12, 2, np.ones((1, 1)))
    assert single(torch.randn(1, 12, 1, 1)).mean.shape == (1, 2, 1)


# ------------------------------------------------------------------------------- model
@pytest.mark.parametrize(("n", "batch", "frames"), [(6, 1, 12), (29, 3, 12), (4, 2, 5)])
def test_tdtgcn__output_contract(n: int, batch: int, frames: int) -> None:
    torch.manual_seed(0)
    model = TDTGCN(TDTGCNConfig(), n, 3, frames, 15, kernel_adjacency(n))
    for train in (True, False):
        model.train(train)
        out = model(torch.randn(batch, frames, n, 3))
        assert isinstance(out, ModelOutput)
        assert out.mean.shape == out.std.shape == (batch, 15, n)
        assert (out.std > 0).all() and out.aux_loss is not None and out.aux_loss.dim() == 0
    with pytest.raises(ValueError, match="expected input"):
        model(torch.randn(1, frames, n + 1, 3))


def test_tdtgcn__graph_matrices_are_buffers() -> None:
    model = _model()
    names = dict(model.named_buffers())
    for name in ("supports", "incidence", "edge_distance", "relation_transitions"):
        assert name in names
    assert model.incidence.shape[0] == 6 and model.relation_transitions.shape == (3, 6, 6)


def test_tdtgcn__adaptive_adjacency_psi_and_embedding_centres_get_gradients() -> None:
    model = _model()
    out = model(torch.randn(4, 12, 6, 3))
    assert out.aux_loss is not None
    (out.mean.square().mean() + out.std.mean() + out.aux_loss).backward()
    grads = {
        "E1": model.embedding_source,
        "E2": model.embedding_target,
        "centres": model.mstsf.embedding.centres,
        "log_sigma": model.mstsf.embedding.log_sigma,
    }
    for i, block in enumerate(model.blocks):
        grads[f"psi{i}"] = block.hgcn.conv.psi
        grads[f"w_in{i}"] = block.hgcn.w_in
        grads[f"alpha{i}"] = block.hetero.relation_logits
    for name, p in grads.items():
        assert p is not None and p.grad is not None, name
        assert float(p.grad.abs().sum()) > 0, name


def _train_steps(model: nn.Module, x: torch.Tensor, y: torch.Tensor, steps: int) -> list[float]:
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-2)
    losses = []
    model.train()
    for _ in range(steps):
        optimizer.zero_grad()
        out = model(x)
        loss = nn.functional.mse_loss(out.mean, y)
        total = loss + (out.aux_loss if out.aux_loss is not None else 0.0)
        total.backward()
        optimizer.step()
        losses.append(float(loss.detach()))
    return losses


def _tiny_batch(n: int = 6, horizon: int = 4) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(1)
    t = torch.arange(12 + horizon, dtype=torch.float32)
    phase = torch.rand(8, 1, n, generator=g) * 6.28
    series = torch.sin(t[None, :, None] * 0.7 + phase)  # (8, 16, n)
    series = series + 0.1 * torch.randn(series.shape, generator=g)
    x = torch.stack([series[:, :12], torch.zeros(8, 12, n), torch.ones(8, 12, n)], dim=-1)
    return x, series[:, 12:]


FLAG_MODULES = {
    "use_fft": lambda m: m.mstsf.fft,
    "use_dwt": lambda m: m.mstsf.dwt,
    "use_embedding": lambda m: m.mstsf.embedding,
    "use_reverse_mapping": lambda m: m.decoder if isinstance(m.decoder, ReverseMapping) else None,
    "use_dgcn": lambda m: m.blocks[0].dgcn,
    "use_hypergraph": lambda m: m.blocks[0].hgcn,
    "use_hetero": lambda m: m.blocks[0].hetero,
}


@pytest.mark.parametrize("flag", TDTGCNConfig.ablation_flags())
def test_ablation__each_flag_removes_its_part_changes_the_output_and_still_trains(
    flag: str,
) -> None:
    x, y = _tiny_batch()
    full = _model()
    ablated = _model(dataclasses.replace(TINY, **{flag: False}))
    assert FLAG_MODULES[flag](full) is not None and FLAG_MODULES[flag](ablated) is None
    # Same weights where the two share them: the output still differs.
    shared = {
        k: v
        for k, v in full.state_dict().items()
        if k in ablated.state_dict() and ablated.state_dict()[k].shape == v.shape
    }
    ablated.load_state_dict(shared, strict=False)
    full.eval()
    ablated.eval()
    with torch.no_grad():
        assert not torch.allclose(full(x).mean, ablated(x).mean)
    out = ablated(x)
    assert (out.std is None) == (flag == "use_reverse_mapping")
    assert (out.aux_loss is None) == (flag == "use_embedding")
    losses = _train_steps(ablated, x, y, 40)
    assert losses[-1] < 0.5 * losses[0]


def test_ablation__all_graph_convolutions_off_still_runs() -> None:
    config = dataclasses.replace(TINY, use_dgcn=False, use_hypergraph=False, use_hetero=False)
    model = _model(config)
    assert model.blocks[0].linear is not None and model.adaptive_adjacency() is None
    assert model(torch.randn(2, 12, 6, 3)).mean.shape == (2, 4, 6)


def test_tdtgcn__overfits_a_tiny_batch() -> None:
    x, y = _tiny_batch()
    losses = _train_steps(_model(), x, y, 200)
    assert losses[-1] < 0.05 * losses[0]


def test_tdtgcn__eval_forecast_does_not_depend_on_the_rest_of_the_batch() -> None:
    model = _model().eval()
    x = torch.randn(5, 12, 6, 3)
    with torch.no_grad():
        together = model(x)
        alone = model(x[2:3])
    torch.testing.assert_close(together.mean[2:3], alone.mean, atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(together.std[2:3], alone.std, atol=1e-5, rtol=1e-5)


def test_reverse_mapping__the_spreads_nll_trains_no_weight_of_the_mean_by_default() -> None:
    x, y = torch.randn(4, 12, 6, 3), torch.randn(4, 4, 6)
    grads = {}
    for former in (False, True):
        model = _model(dataclasses.replace(TINY, spread_trains_mean=former)).train()
        out = model(x)
        assert out.std is not None
        nll = nn.functional.gaussian_nll_loss(out.mean.detach(), y, out.std.square())
        assert nll.requires_grad is former  # detached: the NLL is a constant for the optimiser
        if former:
            nll.backward()
            grads = {n: p.grad for n, p in model.named_parameters() if p.grad is not None}
    # The former form: the NLL's gradient reached the mixture's output weights W'_j (the
    # point forecast's) and the backbone.
    assert float(grads["decoder.weight.weight"].abs().sum()) > 0
    assert any(n.startswith("blocks.") and float(g.abs().sum()) > 0 for n, g in grads.items())
    # The forward values are the same in both forms: a checkpoint of either gives one forecast.
    torch.manual_seed(1)
    a = _model().eval()(x)
    b = _model(dataclasses.replace(TINY, spread_trains_mean=True)).eval()(x)
    torch.testing.assert_close(a.mean, b.mean, rtol=0, atol=0)
    torch.testing.assert_close(a.std, b.std, rtol=0, atol=0)


def test_uncertainty__positive_and_larger_on_noisier_input() -> None:
    """Half the windows hold a constant level that the targets keep, half the same kind of level
    buried in noise, with noisy targets; trained with the NLL term in the form where it shapes
    the mixture (``spread_trains_mean``), the spread is wider on the noisy ones."""
    g = torch.Generator().manual_seed(0)
    n, horizon, per = 4, 3, 32
    level = torch.rand(2 * per, 1, n, generator=g) * 2 - 1
    clean = level[:per].expand(per, 12 + horizon, n)  # (per, 15, n)
    noisy = level[per:] + 1.5 * torch.randn(per, 12 + horizon, n, generator=g)
    series = torch.cat([clean, noisy])  # (2 per, 15, n)
    x = torch.stack([series[:, :12], torch.zeros_like(series[:, :12])], dim=-1)
    y = series[:, 12:]
    torch.manual_seed(0)
    former = dataclasses.replace(TINY, spread_trains_mean=True)
    model = TDTGCN(former, n, 2, 12, horizon, kernel_adjacency(n))
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-2)
    model.train()
    for _ in range(150):
        optimizer.zero_grad()
        out = model(x)
        assert out.std is not None
        nll = nn.functional.gaussian_nll_loss(out.mean.detach(), y, out.std.square())
        (nn.functional.l1_loss(out.mean, y) + nll).backward()
        optimizer.step()
    model.eval()
    with torch.no_grad():
        std = model(x).std
    assert std is not None and (std > 0).all()
    assert float(std[per:].mean()) > 2.0 * float(std[:per].mean())


def test_config__defaults_are_the_papers_and_bad_values_are_refused() -> None:
    c = TDTGCNConfig()
    assert c.blocks == 4 and c.dilations() == (1, 2, 1, 2) and c.dropout == 0.3
    assert c.receptive_field() == 7
    for bad in (
        {"blocks": 0},
        {"kernel_size": 1},
        {"wavelet": "no-such"},
        {"dropout": 1.0},
        {"use_fft": 1},
        {"spread_trains_mean": 1},
        {"dilation_cycle": ()},
        {"period_kernel": 2},
        {"strong_quantile": 2.0},
    ):
        with pytest.raises(ValueError):
            TDTGCNConfig(**bad)  # type: ignore[arg-type]
    assert TDTGCNConfig(dilation_cycle=[1, 2, 4]).dilation_cycle == (1, 2, 4)  # type: ignore[arg-type]


def test_graph_tensors__match_the_buffers() -> None:
    model = _model()
    g = model.graph_tensors()
    assert isinstance(g, GraphTensors) and len(g.supports) == 3
    torch.testing.assert_close(g.supports[2].sum(1), torch.ones(6))
