"""The fast D2STGNN paths equal the formulations they replaced, on fixed weights.

Each reference below is the code the model ran before the CPU speed-ups (the masked powers
``P^k ⊙ (1 - I)`` formed as ``(batch, N, N)`` matrices and applied one by one, the dynamic
graph masked and row-normalised in three passes, ``nn.MultiheadAttention`` re-projecting every
key at every forecast step, ten ``forecast_dim`` projections summed one by one), kept here
verbatim as functions of the modules so that the new forward can be compared with it: same
weights, same seed, same outputs and gradients up to float round-off. Pieces that did
not change are called, not copied: ``graph_powers`` (it moved from ``blocks`` to ``graphs``;
``test_d2stgnn`` checks it by hand), ``residual_decomposition`` and the positional encoding.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch
from torch import nn

from predictors.d2stgnn import D2STGNN, D2STGNNConfig
from predictors.d2stgnn.attention import attend_new_key, attend_sequence
from predictors.d2stgnn.blocks import (
    DiffusionBlock,
    DynamicGraphLearner,
    EstimationGate,
    InherentBlock,
    LocalizedSTConv,
    residual_decomposition,
)
from predictors.d2stgnn.graphs import DiffusionGraphs, graph_powers, power_diagonals
from predictors.d2stgnn.model import DecoupledLayer
from predictors.graph_ops import transition_matrices
from tests.predictors.helpers import gaussian_adjacency

ATOL = 1e-5
RTOL = 1e-5
# Whole models: the round-off of reordered sums grows through five layers of two blocks.
MODEL_ATOL = 1e-4
MODEL_RTOL = 1e-4


# ------------------------------------------------------------------------------- references
def reference_gate_values(
    gate: EstimationGate,
    source: torch.Tensor,
    target: torch.Tensor,
    time_emb: torch.Tensor | None,
    batch: int,
    frames: int,
) -> torch.Tensor:
    """The former ``EstimationGate.gate``: the MLP on the expanded node embeddings."""
    n = source.shape[0]
    nodes = torch.cat([source, target], dim=-1)  # (nodes, 2 node_dim)
    feats = nodes.expand(batch, frames, n, nodes.shape[-1])
    if time_emb is not None:
        feats = torch.cat([time_emb, feats], dim=-1)  # (batch, frames, nodes, in)
    return torch.sigmoid(gate.fc_2(torch.relu(gate.fc_1(feats))))


def reference_gate(
    gate: EstimationGate,
    x: torch.Tensor,
    source: torch.Tensor,
    target: torch.Tensor,
    time_emb: torch.Tensor | None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """The former ``EstimationGate.forward``."""
    values = reference_gate_values(gate, source, target, time_emb, x.shape[0], x.shape[1])
    x_dif = x * values
    return x_dif, x - x_dif


def reference_conv(
    conv: LocalizedSTConv, x: torch.Tensor, supports: list[torch.Tensor]
) -> torch.Tensor:
    """The former ``LocalizedSTConv.forward``: one product per masked power."""
    b, _, n, d = x.shape
    k = conv.kernel
    windows = x.unfold(1, k, 1)  # (batch, t', nodes, hidden, k_t), frames in order
    t_out = windows.shape[1]
    windows = windows.permute(0, 1, 2, 4, 3).reshape(b, t_out, n, k * d)
    h = torch.relu(conv.temporal(windows)).view(b, t_out, n, k, d)
    terms = [h.mean(dim=3)]  # (batch, t', nodes, hidden): X_0
    total = h.sum(dim=3)  # (batch, t', nodes, hidden): sum over the window
    for support in supports:
        if support.dim() == 2:
            terms.append(torch.einsum("ij,btjd->btid", support, total))
        else:
            terms.append(torch.einsum("bij,btjd->btid", support, total))
    out = conv.mix(torch.cat(terms, dim=-1))  # (batch, t', nodes, hidden)
    return conv.dropout(out)


def reference_diffusion(
    block: DiffusionBlock, x: torch.Tensor, x_dif: torch.Tensor, supports: list[torch.Tensor]
) -> tuple[torch.Tensor, torch.Tensor]:
    """The former ``DiffusionBlock.forward``."""
    hidden = reference_conv(block.conv, x_dif, supports)  # (batch, frames', nodes, hidden)
    states = [hidden[:, -1:]]  # (batch, 1, nodes, hidden) each
    for _ in range(block.steps - 1):
        recent = states[-block.kernel :]
        missing = block.kernel - len(recent)
        if missing > 0:
            recent = [x_dif[:, x_dif.shape[1] - missing :], *recent]
        states.append(reference_conv(block.conv, torch.cat(recent, dim=1), supports))
    forecast = block.forecast_fc(torch.cat(states, dim=1))  # (batch, steps, nodes, fc)
    backcast = block.backcast_fc(hidden)  # (batch, frames', nodes, hidden)
    rest = residual_decomposition(x[:, x.shape[1] - hidden.shape[1] :], backcast, block.norm)
    return rest, forecast


def reference_attend(block: InherentBlock, query: torch.Tensor, keys: torch.Tensor) -> torch.Tensor:
    """The former ``InherentBlock._attend``: ``nn.MultiheadAttention`` on all keys."""
    out = block.attention(query, keys, keys, need_weights=False)[0]
    return block.attention_dropout(out)


def reference_inherent(
    block: InherentBlock, x: torch.Tensor
) -> tuple[torch.Tensor | None, torch.Tensor]:
    """The former ``InherentBlock.forward``."""
    b, t, n, d = x.shape
    seq = x.permute(1, 0, 2, 3).reshape(t, b * n, d)  # (frames, batch * nodes, hidden)
    state = seq.new_zeros(b * n, d)
    states = []
    for i in range(t):
        state = block.gru(seq[i], state)
        states.append(state)
    keys = block.position(block.rnn_dropout(torch.stack(states)))
    z = reference_attend(block, keys, keys)  # (frames, batch * nodes, hidden)
    outputs = [z[-1:]]
    for step in range(1, block.steps):
        state = block.gru(outputs[-1][0], state)
        new_key = block.position(block.rnn_dropout(state[None]), offset=t + step - 1)
        keys = torch.cat([keys, new_key], dim=0)
        outputs.append(reference_attend(block, new_key, keys))
    forecast = torch.cat(outputs, dim=0).reshape(block.steps, b, n, d).transpose(0, 1)
    forecast = block.forecast_fc(forecast)  # (batch, steps, nodes, forecast_dim)
    if block.backcast_fc is None or block.norm is None:
        return None, forecast
    backcast = block.backcast_fc(z.reshape(t, b, n, d).transpose(0, 1))
    return residual_decomposition(x, backcast, block.norm), forecast


def reference_scores(learner: DynamicGraphLearner, feats: torch.Tensor) -> torch.Tensor:
    """The former ``DynamicGraphLearner.scores``."""
    q, k = learner.query(feats), learner.key(feats)  # (batch, nodes, hidden)
    return torch.softmax(q @ k.transpose(1, 2) / math.sqrt(learner.hidden), dim=-1)


def reference_learner(
    learner: DynamicGraphLearner,
    counts: torch.Tensor,
    source: torch.Tensor,
    target: torch.Tensor,
    time_last: torch.Tensor | None,
    masks: torch.Tensor,
) -> list[torch.Tensor]:
    """The former ``DynamicGraphLearner.forward``: masked, normalised, powers formed."""
    b = counts.shape[0]
    h = torch.relu(learner.history_fc_1(counts.transpose(1, 2)))  # (batch, nodes, 2 hidden)
    h = learner.history_fc_2(learner.history_dropout(learner.history_norm(h)))  # (b, n, d)
    parts = [h] if time_last is None else [h, time_last]
    graphs: list[torch.Tensor] = []
    for emb, mask in ((target, masks[0]), (source, masks[1])):
        feats = torch.cat([*parts, emb.expand(b, *emb.shape)], dim=-1)
        graph = reference_scores(learner, feats) * (mask + 1e-7)  # (batch, nodes, nodes)
        degree = graph.sum(dim=-1, keepdim=True)
        graph = graph / torch.where(degree > 0, degree, torch.ones_like(degree))
        graphs.extend(graph_powers(graph, learner.order))
    return graphs


def reference_supports(
    model: D2STGNN, x: torch.Tensor, time_emb: torch.Tensor | None
) -> list[torch.Tensor]:
    """The former ``D2STGNN.supports``."""
    order = model.config.spatial_order
    supports: list[torch.Tensor] = []
    if model.graph_learner is not None:
        supports.extend(
            reference_learner(
                model.graph_learner,
                x[..., 0],
                model.node_embedding_source,
                model.node_embedding_target,
                None if time_emb is None else time_emb[:, -1],
                model.transitions,
            )
        )
    if model.config.adaptive_graph:
        supports.extend(graph_powers(model.adaptive_graph(), order))
    if model.config.predefined_graph:
        supports.extend(graph_powers(model.transitions[0], order))
        supports.extend(graph_powers(model.transitions[1], order))
    return supports


def reference_layer(
    layer: DecoupledLayer,
    x: torch.Tensor,
    supports: list[torch.Tensor],
    source: torch.Tensor,
    target: torch.Tensor,
    time_emb: torch.Tensor | None,
) -> tuple[torch.Tensor | None, torch.Tensor, torch.Tensor]:
    """The former ``DecoupledLayer.forward``."""
    t = x.shape[1]
    frames_emb = None if time_emb is None else time_emb[:, time_emb.shape[1] - t :]
    x_dif, _ = reference_gate(layer.gate, x, source, target, frames_emb)
    rest, forecast_dif = reference_diffusion(layer.diffusion, x, x_dif, supports)
    out, forecast_inh = reference_inherent(layer.inherent, rest)
    return out, forecast_dif, forecast_inh


def reference_forward(model: D2STGNN, x: torch.Tensor) -> torch.Tensor:
    """The former ``D2STGNN.forward``."""
    x = model._pad(x)  # (batch, frames, nodes, features)
    time_emb = model.time_embeddings(x)
    supports = reference_supports(model, x, time_emb)
    h: torch.Tensor | None = model.start(x[..., model.signal_features])  # (b, t, n, hidden)
    forecast: torch.Tensor | None = None
    for layer in model.layers:
        assert h is not None  # only the last layer returns None
        h, f_dif, f_inh = reference_layer(
            layer, h, supports, model.node_embedding_source, model.node_embedding_target, time_emb
        )
        f = f_dif + f_inh  # (batch, steps, nodes, forecast_dim)
        forecast = f if forecast is None else forecast + f
    assert forecast is not None  # num_layers >= 1
    out = model.out_fc_2(torch.relu(model.out_fc_1(torch.relu(forecast))))  # (b, s, n, gap)
    b, s, n, g = out.shape
    out = out.permute(0, 1, 3, 2).reshape(b, s * g, n)  # frame s * gap + g
    return out[:, : model.horizon]  # (batch, horizon, nodes)


# ------------------------------------------------------------------------------- helpers
SMALL = D2STGNNConfig(
    hidden_dim=8,
    node_dim=4,
    time_dim=4,
    num_layers=3,
    forecast_dim=16,
    output_hidden=16,
    gate_hidden=8,
    num_heads=2,
)


def _input(batch: int, frames: int, nodes: int, features: int, seed: int = 5) -> torch.Tensor:
    """Scaled counts, then the pipeline's time of day and day of week / 7."""
    gen = torch.Generator().manual_seed(seed)
    x = torch.randn(batch, frames, nodes, features, generator=gen)
    if features >= 3:
        x[..., 1] = torch.rand(batch, frames, nodes, generator=gen)
        x[..., 2] = torch.randint(0, 7, (batch, frames, nodes), generator=gen).float() / 7.0
    return x


def _perturb(model: nn.Module, seed: int = 3) -> None:
    """Moves every parameter off its initial value (zero biases, unit norms)."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in model.parameters():
            p.add_(0.1 * torch.randn(p.shape, generator=g))


def _grads(out: torch.Tensor | tuple, params: list[torch.Tensor]) -> list[torch.Tensor]:
    """Gradients of a fixed, non-trivial function of the output(s) with respect to ``params``."""
    outs = [o for o in (out if isinstance(out, tuple) else (out,)) if o is not None]
    loss = sum((o.square() * (1 + torch.arange(o.numel()).view(o.shape) % 3)).mean() for o in outs)
    grads = torch.autograd.grad(loss, params, allow_unused=True)
    return [torch.zeros_like(p) if g is None else g for p, g in zip(params, grads, strict=True)]


def _close(new: object, old: object, atol: float = ATOL, rtol: float = RTOL) -> None:
    """``assert_close`` of tensors or (nested) tuples / lists of them, Nones matched."""
    if isinstance(new, (tuple, list)):
        assert isinstance(old, (tuple, list)) and len(new) == len(old)
        for a, b in zip(new, old, strict=True):
            _close(a, b, atol, rtol)
    elif new is None:
        assert old is None
    else:
        assert isinstance(new, torch.Tensor) and isinstance(old, torch.Tensor)
        scale = max(old.abs().max().item(), 1.0) if old.numel() else 1.0
        torch.testing.assert_close(new, old, atol=atol * scale, rtol=rtol)


def _model(config: D2STGNNConfig, n: int, features: int = 3, seed: int = 0) -> D2STGNN:
    torch.manual_seed(seed)
    model = D2STGNN(config, n, features, 12, 7, gaussian_adjacency(n, seed=seed + 1))
    _perturb(model, seed + 3)
    return model


# ------------------------------------------------------------------------------- components
@pytest.mark.parametrize("order", [1, 2, 3, 4])
def test_power_diagonals__are_the_diagonals_of_the_formed_powers(order: int) -> None:
    graph = torch.softmax(torch.randn(2, 3, 7, 7), dim=-1)
    want, power = [], graph
    for k in range(order):
        power = graph if k == 0 else power @ graph
        want.append(torch.diagonal(power, dim1=-2, dim2=-1))
    _close(power_diagonals(graph, order), torch.stack(want, dim=-2))


def _graph_learner(time_dim: int = 6) -> DynamicGraphLearner:
    torch.manual_seed(0)
    learner = DynamicGraphLearner(
        frames=6, hidden=8, node_dim=4, time_dim=time_dim, order=2, dropout=0.0
    )
    _perturb(learner)
    return learner


@pytest.mark.parametrize("time_dim", [0, 6])
def test_dynamic_graph_learner__one_softmax_equals_masking_and_normalising(time_dim: int) -> None:
    learner = _graph_learner(time_dim)
    n = 9
    masks = torch.from_numpy(np.stack(transition_matrices(gaussian_adjacency(n))))
    counts = torch.randn(3, 6, n, requires_grad=True)
    source, target = torch.randn(n, 4, requires_grad=True), torch.randn(n, 4, requires_grad=True)
    time_last = torch.randn(3, n, time_dim, requires_grad=True) if time_dim else None
    args = (counts, source, target, time_last, masks)
    params = [counts, source, target, *learner.parameters()]
    params += [time_last] if time_last is not None else []
    new, old = learner(*args), reference_learner(learner, *args)
    _close(new, old)
    _close(_grads(tuple(new), params), _grads(tuple(old), params))
    graphs = learner.graphs(*args)  # (batch, 2, nodes, nodes), rows summing to 1
    torch.testing.assert_close(graphs.sum(-1), torch.ones(3, 2, n))
    _close(torch.stack(old[:: learner.order], dim=1), graphs * (1 - torch.eye(n)))


def _graph_set(
    batch: int, n: int, dynamic: int, static: int
) -> tuple[torch.Tensor | None, torch.Tensor | None]:
    """Row-stochastic dynamic ``(batch, dynamic, n, n)`` and static ``(static, n, n)`` leaves."""
    gen = torch.Generator().manual_seed(11)
    dyn = torch.softmax(3 * torch.randn(batch, dynamic, n, n, generator=gen), dim=-1)
    sta = torch.softmax(3 * torch.randn(static, n, n, generator=gen), dim=-1)
    return (
        dyn.requires_grad_() if dynamic else None,
        sta.requires_grad_() if static else None,
    )


def _formed(
    dynamic: torch.Tensor | None, static: torch.Tensor | None, order: int
) -> list[torch.Tensor]:
    """The masked powers the former model passed to the convolution, in the same order."""
    supports: list[torch.Tensor] = []
    for i in range(0 if dynamic is None else dynamic.shape[1]):
        assert dynamic is not None
        supports.extend(graph_powers(dynamic[:, i], order))
    for i in range(0 if static is None else static.shape[0]):
        assert static is not None
        supports.extend(graph_powers(static[i], order))
    return supports


SETS = [(2, 1, 2), (2, 1, 1), (0, 3, 2), (3, 0, 3), (2, 1, 3)]  # (dynamic, static, order)


@pytest.mark.parametrize(("dynamic", "static", "order"), SETS)
def test_diffusion_graphs__equal_the_products_by_the_formed_powers(
    dynamic: int, static: int, order: int
) -> None:
    dyn, sta = _graph_set(3, 8, dynamic, static)
    signal = torch.randn(3, 4, 8, 5, requires_grad=True)
    graphs = DiffusionGraphs(order, dyn, sta)
    assert len(graphs) == (dynamic + static) * order
    new = graphs.diffuse(signal)
    old = [
        torch.einsum("bij,btjd->btid", p, signal)
        if p.dim() == 3
        else torch.einsum("ij,btjd->btid", p, signal)
        for p in _formed(dyn, sta, order)
    ]
    params = [t for t in (signal, dyn, sta) if t is not None]
    _close(new, old)
    _close(_grads(tuple(new), params), _grads(tuple(old), params))


# ------------------------------------------------------------------------------- whole model
CONFIGS = {
    "defaults": D2STGNNConfig(),
    "small": SMALL,
    "predefined, order 3": dataclasses.replace(SMALL, predefined_graph=True, spatial_order=3),
    "static only": dataclasses.replace(SMALL, dynamic_graph=False, predefined_graph=True),
    "dynamic only": dataclasses.replace(SMALL, adaptive_graph=False, spatial_order=1),
    "no graph": dataclasses.replace(SMALL, dynamic_graph=False, adaptive_graph=False),
}


@pytest.mark.parametrize("name", list(CONFIGS))
@pytest.mark.parametrize("train", [False, True])
def test_d2stgnn__forward_and_gradients_equal_the_former_implementation(
    name: str, train: bool
) -> None:
    model = _model(CONFIGS[name], 9).train(train)
    x = _input(3, 12, 9, 3)
    params = list(model.parameters())
    results = []
    for forward in (model, lambda x: reference_forward(model, x)):
        torch.manual_seed(7)  # the same dropout masks
        out = forward(x)
        results.append([out.detach(), *_grads(out, params)])
    assert not torch.allclose(results[0][0], torch.zeros(()))
    _close(results[0], results[1], MODEL_ATOL, MODEL_RTOL)


@pytest.mark.parametrize("features", [1, 2])
def test_d2stgnn__fewer_time_features_equal_the_former_implementation(features: int) -> None:
    model = _model(SMALL, 6, features).eval()
    x = _input(2, 12, 6, features)
    params = list(model.parameters())
    new, old = model(x), reference_forward(model, x)
    _close([new, *_grads(new, params)], [old, *_grads(old, params)], MODEL_ATOL, MODEL_RTOL)


@pytest.mark.parametrize(("dynamic", "static", "order"), SETS)
def test_localized_conv_and_diffusion_block__equal_the_former_ones(
    dynamic: int, static: int, order: int
) -> None:
    torch.manual_seed(0)
    d, n = 6, 8
    block = DiffusionBlock(d, 3, (dynamic + static) * order, 5, steps=4, dropout=0.0)
    _perturb(block)
    dyn, sta = _graph_set(2, n, dynamic, static)
    x = torch.randn(2, 7, n, d, requires_grad=True)
    x_dif = torch.randn(2, 7, n, d, requires_grad=True)
    params = [x, x_dif, *block.parameters(), *(t for t in (dyn, sta) if t is not None)]
    new = block.conv(x, DiffusionGraphs(order, dyn, sta))
    old = reference_conv(block.conv, x, _formed(dyn, sta, order))
    _close(new, old)
    _close(_grads(new, params), _grads(old, params))
    new_block = block(x, x_dif, DiffusionGraphs(order, dyn, sta))
    old_block = reference_diffusion(block, x, x_dif, _formed(dyn, sta, order))
    _close(new_block, old_block)
    _close(_grads(new_block, params), _grads(old_block, params))
    # The formed powers themselves are still accepted, as before.
    _close(block.conv(x, _formed(dyn, sta, order)), old)


@pytest.mark.parametrize("time_dim", [0, 5])
def test_estimation_gate__split_weights_equal_the_expanded_features(time_dim: int) -> None:
    torch.manual_seed(0)
    gate = EstimationGate(node_dim=3, time_dim=time_dim, hidden=7)
    _perturb(gate)
    x = torch.randn(2, 4, 6, 5, requires_grad=True)
    source, target = torch.randn(6, 3, requires_grad=True), torch.randn(6, 3, requires_grad=True)
    time_emb = torch.randn(2, 4, 6, time_dim, requires_grad=True) if time_dim else None
    params = [x, source, target, *gate.parameters(), *([time_emb] if time_emb is not None else [])]
    new, old = gate(x, source, target, time_emb), reference_gate(gate, x, source, target, time_emb)
    _close(new, old)
    _close(_grads(new, params), _grads(old, params))


def _inherent(backcast: bool = True, dropout: float = 0.1) -> InherentBlock:
    torch.manual_seed(0)
    block = InherentBlock(8, 2, 5, steps=4, max_len=16, dropout=dropout, backcast=backcast)
    _perturb(block)
    return block


@pytest.mark.parametrize("frames", [1, 3, 6])
def test_attention__cached_projections_equal_the_module(frames: int) -> None:
    block = _inherent()
    attention = block.attention.eval()
    keys = torch.randn(frames + 3, 10, 8, requires_grad=True)
    params = [keys, *attention.parameters()]
    out, cache = attend_sequence(attention, keys[:frames])
    news = [out]
    for i in range(frames, frames + 3):
        step, cache = attend_new_key(attention, keys[i : i + 1], cache)
        news.append(step)
    olds = [attention(keys[:frames], keys[:frames], keys[:frames], need_weights=False)[0]]
    for i in range(frames, frames + 3):
        olds.append(attention(keys[i : i + 1], keys[: i + 1], keys[: i + 1])[0])
    _close(news, olds)
    _close(_grads(tuple(news), params), _grads(tuple(olds), params))


@pytest.mark.parametrize("backcast", [True, False])
@pytest.mark.parametrize("train", [False, True])
def test_inherent_block__equals_the_former_one(backcast: bool, train: bool) -> None:
    block = _inherent(backcast).train(train)
    x = torch.randn(3, 6, 5, 8, requires_grad=True)
    params = [x, *block.parameters()]
    results = []
    for forward in (block, lambda x: reference_inherent(block, x)):
        torch.manual_seed(4)  # the same dropout masks: the same draws in the same order
        out = forward(x)
        results.append([out, *_grads(out, params)])
    _close(results[0], results[1])


@pytest.mark.parametrize("train", [False, True])
def test_decoupled_layer__equals_the_former_one(train: bool) -> None:
    model = _model(SMALL, 7).train(train)
    x = model._pad(_input(2, 12, 7, 3))
    layer = model.layers[0]
    params = list(model.parameters())
    results = []
    for reference in (False, True):
        time_emb = model.time_embeddings(x)
        h = model.start(x[..., model.signal_features])
        torch.manual_seed(4)
        args = (model.node_embedding_source, model.node_embedding_target, time_emb)
        if reference:
            out = reference_layer(layer, h, reference_supports(model, x, time_emb), *args)
        else:
            out = layer(h, model.diffusion_graphs(x, time_emb), *args)
        results.append([*out, *_grads(out, params)])
    _close(results[0], results[1])
    # ``supports`` still forms the former masked powers.
    time_emb = model.time_embeddings(x)
    torch.manual_seed(5)
    supports = model.supports(x, time_emb)
    torch.manual_seed(5)
    _close(supports, reference_supports(model, x, time_emb))


# ------------------------------------------------------------------------------- products
def test_diffusion_graphs__repeated_and_partial_backward_passes_give_the_formed_gradients() -> None:
    dyn, sta = _graph_set(2, 6, 2, 1)
    assert dyn is not None and sta is not None
    signal = torch.randn(2, 3, 6, 4, requires_grad=True)

    def loss(graphs: DiffusionGraphs) -> torch.Tensor:
        terms = graphs.diffuse(signal)
        terms += graphs.diffuse(torch.tanh(terms[0]))  # chained: a second use of the graphs
        return sum(((1 + i) * t.square()).sum() for i, t in enumerate(terms))

    want = torch.autograd.grad(loss(DiffusionGraphs(2, dyn.detach(), sta.detach())), [signal])
    formed = torch.autograd.grad(
        _loss_formed(dyn, sta, signal), [signal, dyn, sta]
    )  # the same loss through the formed powers
    _close(list(want), [formed[0]])
    out = loss(DiffusionGraphs(2, dyn, sta))
    # A pass reaching the products but not the graphs, then complete passes.
    (only_signal,) = torch.autograd.grad(out, [signal], retain_graph=True)
    _close(only_signal, formed[0])
    for _ in range(2):
        grads = torch.autograd.grad(out, [signal, dyn, sta], retain_graph=True)
        _close(list(grads), list(formed))


def _loss_formed(dyn: torch.Tensor, sta: torch.Tensor, signal: torch.Tensor) -> torch.Tensor:
    """The loss of the test above with the formed masked powers."""
    powers = _formed(dyn, sta, 2)

    def diffuse(x: torch.Tensor) -> list[torch.Tensor]:
        return [
            torch.einsum("bij,btjd->btid" if p.dim() == 3 else "ij,btjd->btid", p, x)
            for p in powers
        ]

    terms = diffuse(signal)
    terms += diffuse(torch.tanh(terms[0]))
    return sum(((1 + i) * t.square()).sum() for i, t in enumerate(terms))


def test_diffusion_graphs__without_gradients_use_plain_products() -> None:
    dyn, sta = _graph_set(2, 6, 2, 1)
    signal = torch.randn(2, 3, 6, 4)
    with torch.no_grad():
        new = DiffusionGraphs(2, dyn, sta).diffuse(signal)
        old = [
            torch.einsum("bij,btjd->btid" if p.dim() == 3 else "ij,btjd->btid", p, signal)
            for p in _formed(dyn, sta, 2)
        ]
    assert not any(t.requires_grad for t in new)
    _close(new, old)
