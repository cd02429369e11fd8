"""STSGCN (Song et al., AAAI 2020): the localized graph, the reference computation, shapes,
learning, the package pipeline, sizes and construction errors."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

import predictors
from predictors.graph_ops import num_parameters
from predictors.neural import default_adjacency
from predictors.stsgcn import STSGCN, EmbeddedSTSGCN, STSGCNConfig, STSGCNEmbedConfig
from predictors.stsgcn.model import localized_adjacency
from tests.predictors.helpers import gaussian_adjacency as _adjacency
from tests.predictors.helpers import random_dataset as _random
from tests.predictors.test_train import overfit_loss_drop

SMALL = STSGCNConfig(embedding_channels=8, hidden_channels=8, output_hidden=16, dropout=0.0)
SMALL_FIELDS = {"embedding_channels": 8, "hidden_channels": 8, "output_hidden": 16}


# ------------------------------------------------------------------ the localized graph
TWO_NODES = np.array([[0.0, 0.5], [0.0, 0.0]])  # asymmetric: 0 -> 1 weighted 0.5, node 1 no row


def test_stsgcn__localized_adjacency_of_a_two_node_graph_is_the_hand_written_matrix():
    # Node i of frame k is row k * 2 + i: A (+ self-loops) on the diagonal blocks, I beside.
    expected = np.array(
        [
            [1.0, 0.5, 1.0, 0.0, 0.0, 0.0],
            [0.0, 1.0, 0.0, 1.0, 0.0, 0.0],
            [1.0, 0.0, 1.0, 0.5, 1.0, 0.0],
            [0.0, 1.0, 0.0, 1.0, 0.0, 1.0],
            [0.0, 0.0, 1.0, 0.0, 1.0, 0.5],
            [0.0, 0.0, 0.0, 1.0, 0.0, 1.0],
        ]
    )
    np.testing.assert_array_equal(localized_adjacency(TWO_NODES), expected)
    without_loops = np.array(
        [
            [0.0, 0.5, 1.0, 0.0, 0.0, 0.0],
            [0.0, 0.0, 0.0, 1.0, 0.0, 0.0],
            [1.0, 0.0, 0.0, 0.5, 1.0, 0.0],
            [0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            [0.0, 0.0, 1.0, 0.0, 0.0, 0.5],
            [0.0, 0.0, 0.0, 1.0, 0.0, 0.0],
        ]
    )
    np.testing.assert_array_equal(localized_adjacency(TWO_NODES, self_loops=False), without_loops)
    # A diagonal already in A is overwritten by 1 (the reference's construct_adj).
    np.testing.assert_array_equal(
        localized_adjacency(np.array([[0.3]])), [[1, 1, 0], [1, 1, 1], [0, 1, 1]]
    )


def test_stsgcn__model_uses_the_row_normalised_localized_graph_and_a_mask_on_its_edges():
    model = STSGCN(SMALL, 2, 1, 12, 2, TWO_NODES)
    row = [1 / 2.5, 1 / 2, 1 / 3.5, 1 / 3, 1 / 2.5, 1 / 2]  # 1 / rowsum of the matrix above
    raw = localized_adjacency(TWO_NODES)
    expected = torch.tensor(raw * np.array(row)[:, None], dtype=torch.float32)
    torch.testing.assert_close(model.localized, expected)
    torch.testing.assert_close(model.localized.sum(dim=1), torch.ones(6))
    assert model.mask is not None
    torch.testing.assert_close(model.mask, torch.tensor(raw != 0, dtype=torch.float32))
    torch.testing.assert_close(model.adjacency(), expected)  # the mask starts as the identity map
    model(torch.randn(3, 12, 2, 1)).square().mean().backward()
    assert model.mask.grad is not None
    off_graph = torch.from_numpy(raw == 0)
    assert model.mask.grad[off_graph].abs().max() == 0.0  # entries off the graph stay 0
    assert model.mask.grad[~off_graph].abs().min() > 0.0
    plain = STSGCN(dataclasses.replace(SMALL, learnable_mask=False), 2, 1, 12, 2, TWO_NODES)
    assert plain.mask is None and "mask" not in plain.state_dict()
    torch.testing.assert_close(plain.adjacency(), expected)


def _reference_style_forward(model: STSGCN, x: torch.Tensor) -> torch.Tensor:
    """The reference's loops: one STSGCM per window, one output layer per horizon step."""
    n = model.num_nodes
    adjacency = model.adjacency()
    h = torch.relu(model.input_layer(x))  # (B, T, N, C)
    for layer in model.layers:
        assert layer.temporal_emb is not None and layer.spatial_emb is not None
        h = h + layer.temporal_emb[:, None, :] + layer.spatial_emb  # (T, C), (N, C)
        outputs = []
        for w in range(h.shape[1] - 2):
            z = h[:, w : w + 3].reshape(h.shape[0], 3 * n, -1)  # (B, 3N, C)
            crops = []
            for gcn in layer.gcns:
                g = w if gcn.weight.shape[0] > 1 else 0
                z = (adjacency @ z) @ gcn.weight[g] + gcn.bias[g]
                lhs, rhs = z.chunk(2, dim=-1)
                z = lhs * torch.sigmoid(rhs)
                crops.append(z[:, n : 2 * n])
            outputs.append(torch.stack(crops).max(dim=0).values)  # (B, N, C')
        h = torch.stack(outputs, dim=1)  # (B, T - 2, N, C')
    flat = h.transpose(1, 2).reshape(h.shape[0], n, -1)  # (B, N, T_out * C')
    out = model.output
    steps = []
    for k in range(model.horizon):
        hidden = torch.relu(flat @ out.weight1[k] + out.bias1[k])
        steps.append(hidden @ out.weight2[k] + out.bias2[k])  # (B, N)
    return torch.stack(steps, dim=1)


@pytest.mark.parametrize("individual", [True, False])
def test_stsgcn__matches_the_reference_window_and_horizon_loops(individual):
    torch.manual_seed(0)
    config = dataclasses.replace(STSGCNConfig(), individual_modules=individual)
    model = STSGCN(config, 5, 3, 12, 4, _adjacency(5)).eval()
    with torch.no_grad():
        model.mask.mul_(torch.rand_like(model.mask) + 0.5)  # type: ignore[union-attr]
        x = torch.randn(2, 12, 5, 3)
        torch.testing.assert_close(model(x), _reference_style_forward(model, x))
    # Individual modules: 10, 8, 6, 4 STSGCMs; sharing: one per layer.
    expected_groups = [10, 8, 6, 4] if individual else [1, 1, 1, 1]
    assert [layer.gcns[0].weight.shape[0] for layer in model.layers] == expected_groups
    assert all(len(layer.gcns) == 3 for layer in model.layers)


def test_stsgcn__information_flows_only_along_edges():
    # Nodes 0 -> 1 linked one way (row 1 aggregates node 0), node 2 isolated: a change at
    # node 0 reaches node 1 but never node 2 (and not node 0 from node 1's side).
    torch.manual_seed(0)
    a = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    model = STSGCN(SMALL, 3, 1, 12, 2, a).eval()
    x = torch.randn(1, 12, 3, 1)
    x2 = x.clone()
    x2[:, :, 0] += 1.0
    delta = (model(x2) - model(x)).abs()[0]  # (horizon, nodes)
    assert delta[:, 0].max() > 1e-4 and delta[:, 1].max() > 1e-4
    assert delta[:, 2].max() == 0.0
    x3 = x.clone()
    x3[:, :, 1] += 1.0
    assert (model(x3) - model(x)).abs()[0, :, 0].max() == 0.0


# ------------------------------------------------------------------ shapes and learning
@pytest.mark.parametrize("num_nodes", [1, 6, 24, 29])
@pytest.mark.parametrize("batch", [1, 3])
def test_stsgcn__output_shape_for_several_sector_counts(num_nodes, batch):
    torch.manual_seed(0)
    model = STSGCN(STSGCNConfig(), num_nodes, 3, 12, 15, _adjacency(num_nodes))
    x = torch.randn(batch, 12, num_nodes, 3)
    for train in (True, False):
        model.train(train)
        with torch.no_grad():
            y = model(x)
        assert y.shape == (batch, 15, num_nodes)
        assert y.dtype == torch.float32
        assert torch.isfinite(y).all()


@pytest.mark.parametrize(("num_layers", "input_frames"), [(1, 3), (1, 4), (2, 5), (4, 9), (4, 20)])
def test_stsgcn__accepts_every_input_long_enough_for_its_layers(num_layers, input_frames):
    torch.manual_seed(0)
    config = dataclasses.replace(SMALL, num_layers=num_layers)
    model = STSGCN(config, 4, 2, input_frames, 3, _adjacency(4))
    assert model.output.weight1.shape[1] == (input_frames - 2 * num_layers) * 8
    assert model(torch.randn(2, input_frames, 4, 2)).shape == (2, 3, 4)


@pytest.mark.parametrize(("num_layers", "input_frames"), [(1, 2), (1, 1), (4, 8), (4, 3)])
def test_stsgcn__too_short_input_is_refused(num_layers, input_frames):
    config = dataclasses.replace(SMALL, num_layers=num_layers)
    with pytest.raises(ValueError, match=rf"input_frames={input_frames} is too short.*at least"):
        STSGCN(config, 4, 1, input_frames, 3, _adjacency(4))


def test_stsgcn__overfits_one_tiny_batch():
    torch.manual_seed(0)
    model = STSGCN(SMALL, 5, 3, 12, 15, default_adjacency(5))
    assert overfit_loss_drop(model, _random(5, seed=1), steps=250) < 0.1


def test_stsgcn__eval_output_of_a_sample_does_not_depend_on_the_batch():
    torch.manual_seed(0)
    model = STSGCN(SMALL, 6, 2, 12, 4, _adjacency(6)).eval()
    x = torch.randn(5, 12, 6, 2)
    with torch.no_grad():
        batched = model(x)
        for i in range(5):
            torch.testing.assert_close(model(x[i : i + 1])[0], batched[i])
        other = x.clone()
        other[1:] = torch.randn(4, 12, 6, 2) * 10.0
        torch.testing.assert_close(model(other)[0], batched[0])


def test_stsgcn__same_seed_gives_identical_outputs():
    x = torch.randn(3, 12, 6, 1, generator=torch.Generator().manual_seed(1))
    outputs = []
    for _ in range(2):
        torch.manual_seed(123)
        model = STSGCN(SMALL, 6, 1, 12, 5, _adjacency(6))
        outputs.append(model(x))
    torch.testing.assert_close(outputs[0], outputs[1], rtol=0, atol=0)
    torch.manual_seed(124)
    assert not torch.equal(STSGCN(SMALL, 6, 1, 12, 5, _adjacency(6))(x), outputs[0])


@pytest.mark.parametrize("activation", ["glu", "relu"])
def test_stsgcn__initial_forecast_depends_on_the_input(activation):
    # The variance-keeping initialisation of the graph convolutions: with the nn.Linear
    # default (or the reference's near-zero one) the 12 stacked layers pass ~1e-6 of the input.
    torch.manual_seed(0)
    model = STSGCN(STSGCNConfig(activation=activation), 6, 3, 12, 15, _adjacency(6)).eval()
    with torch.no_grad():
        h = torch.relu(model.input_layer(torch.randn(12, 16, 6, 3)))  # (frames, batch, N, C)
        first = h.std().item()
        for layer in model.layers:
            h = layer(h, model.adjacency())
        assert h.std().item() > 0.3 * first  # the signal does not vanish through the STSGCLs
        assert model(torch.randn(16, 12, 6, 3)).std(dim=0).mean() > 5e-3


def test_stsgcn__every_parameter_receives_a_gradient():
    torch.manual_seed(0)
    config = dataclasses.replace(SMALL, activation="relu")
    for cfg in (SMALL, config):
        model = STSGCN(cfg, 4, 2, 12, 3, _adjacency(4))
        model(torch.randn(3, 12, 4, 2)).square().mean().backward()
        for name, parameter in model.named_parameters():
            assert parameter.grad is not None and parameter.grad.abs().sum() > 0, name


# ------------------------------------------------------------------ the package pipeline


# ------------------------------------------------------------------ sizes and errors
def test_stsgcn__published_defaults_and_parameter_count():
    config = STSGCNConfig()
    assert (config.embedding_channels, config.hidden_channels, config.output_hidden) == (
        64,
        64,
        128,
    )
    assert (config.num_layers, config.gcn_layers, config.activation) == (4, 3, "glu")
    assert config.individual_modules and config.learnable_mask
    assert config.temporal_embedding and config.spatial_embedding
    assert config.min_input_frames() == 9 and config.output_frames(12) == 4
    model = STSGCN(config, 24, 3, 12, 15, _adjacency(24))
    count = num_parameters(model)
    print(f"STSGCN default parameters at N=24, F=3, 12 -> 15: {count:,}")
    # input 3*64+64; 10+8+6+4 = 28 STSGCMs x 3 GLU layers (64 -> 128); temporal embeddings
    # (12+10+8+6) x 64; spatial 4 x 24 x 64; mask 72^2; 15 output nets (4*64 -> 128 -> 1).
    expected = 256 + 28 * 3 * (64 * 128 + 128) + 36 * 64 + 4 * 24 * 64 + 72**2
    expected += 15 * (256 * 128 + 128 + 128 + 1)
    assert count == expected == 1_208_143
    embedded = EmbeddedSTSGCN(STSGCNEmbedConfig(), 24, 3, 12, 15, _adjacency(24))
    assert embedded.backbone.input_layer.in_features == 3 + 1 + 16


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("embedding_channels", 0),
        ("hidden_channels", -1),
        ("num_layers", 0),
        ("gcn_layers", 0),
        ("output_hidden", 2.5),
        ("activation", "tanh"),
        ("individual_modules", 1),
        ("learnable_mask", "yes"),
        ("temporal_embedding", None),
        ("spatial_embedding", 0),
        ("dropout", 1.0),
        ("dropout", True),
    ],
)
def test_stsgcn__invalid_config_names_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        dataclasses.replace(STSGCNConfig(), **{field: value})


def test_stsgcn__invalid_embed_kernels_and_unknown_options_are_refused():
    with pytest.raises(ValueError, match="embed_kernels"):
        STSGCNEmbedConfig(embed_kernels=0)
    with pytest.raises(ValueError, match="num_layers"):
        predictors.make("stsgcn", num_layers=0)
    with pytest.raises(ValueError, match="unknown option"):
        predictors.make("stsgcn+embed", filters=(64, 64))


def test_stsgcn__wrong_input_shape_is_refused():
    model = STSGCN(SMALL, 4, 2, 12, 3, _adjacency(4))
    with pytest.raises(ValueError, match="expected input"):
        model(torch.randn(2, 11, 4, 2))


# ------------------------------------------------------------------ threads
def test_stsgcn__workspace_buffers_are_per_thread_and_reused_within_one():
    import threading

    from predictors.stsgcn.localized import Workspace

    workspace, like = Workspace(), torch.zeros(1)
    mine = workspace.get("y", (4, 5), like)
    assert workspace.get("y", (2, 5), like).data_ptr() == mine.data_ptr()  # reused
    theirs: list[torch.Tensor] = []
    thread = threading.Thread(target=lambda: theirs.append(workspace.get("y", (4, 5), like)))
    thread.start()
    thread.join()
    assert theirs[0].data_ptr() != mine.data_ptr()  # another thread: its own buffer


def test_stsgcn__concurrent_calls_from_threads_equal_calls_in_turn():
    from concurrent.futures import ThreadPoolExecutor

    torch.manual_seed(0)
    n = 40
    model = STSGCN(SMALL, n, 1, 12, 5, _adjacency(n)).eval()
    seeds = [torch.Generator().manual_seed(s) for s in range(8)]
    inputs = [torch.randn(8, 12, n, 1, generator=g) for g in seeds]
    with torch.no_grad():
        in_turn = [model(x) for x in inputs]
        with ThreadPoolExecutor(max_workers=4) as pool:
            together = list(pool.map(model, inputs * 3))
    for i, out in enumerate(together):
        torch.testing.assert_close(out, in_turn[i % len(inputs)], rtol=0, atol=0)


def test_stsgcn__a_copied_or_pickled_model_gives_the_same_outputs():
    import copy
    import pickle

    torch.manual_seed(0)
    model = STSGCN(SMALL, 6, 1, 12, 5, _adjacency(6)).eval()
    x = torch.randn(2, 12, 6, 1)
    expected = model(x)
    for other in (copy.deepcopy(model), pickle.loads(pickle.dumps(model))):
        torch.testing.assert_close(other(x), expected, rtol=0, atol=0)
