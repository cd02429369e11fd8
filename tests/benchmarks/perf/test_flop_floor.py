"""``benchmarks.perf.flop_floor``: FLOP counts of products and convolutions against hand counts."""

from __future__ import annotations

import math

import pytest
import torch
from torch import nn

from benchmarks.perf.flop_floor import ProductFlopCounter, gemm_peak_gflops, step_flops


def test_counter__linear_forward_is_two_m_k_n() -> None:
    layer = nn.Linear(5, 3)
    x = torch.randn(7, 5)
    assert step_flops(lambda: layer(x)) == 2 * 7 * 5 * 3  # 210: one addmm


def test_counter__linear_training_step_adds_input_and_weight_gradients() -> None:
    layer = nn.Linear(5, 3)
    x = torch.randn(7, 5, requires_grad=True)
    # forward 210, grad of x (7x3 @ 3x5) 210, grad of the weight (3x7 @ 7x5) 210
    assert step_flops(lambda: layer(x).sum().backward()) == 630


def test_counter__element_wise_work_is_not_counted() -> None:
    x = torch.randn(50, 50)
    assert step_flops(lambda: torch.relu(x) * torch.sigmoid(x) + x.softmax(-1)) == 0


def test_counter__bmm_and_matrix_vector() -> None:
    a, b, v = torch.randn(2, 3, 4), torch.randn(2, 4, 5), torch.randn(4)
    assert step_flops(lambda: torch.bmm(a, b)) == 2 * 2 * 3 * 4 * 5  # 240
    assert step_flops(lambda: a[0] @ v) == 2 * 3 * 4  # 24


def test_counter__convolution_counts_every_output_multiply_add() -> None:
    conv = nn.Conv2d(2, 4, kernel_size=(1, 3))
    x = torch.randn(1, 2, 5, 7)  # output (1, 4, 5, 5): 100 elements, 2 * 3 products each
    assert step_flops(lambda: conv(x)) == 2 * 100 * 6  # 1,200
    x.requires_grad_(True)
    # forward 1,200, then the input and the weight gradients 1,200 each
    assert step_flops(lambda: conv(x).sum().backward()) == 3 * 1200


def test_counter__first_layer_backward_skips_the_input_gradient() -> None:
    conv = nn.Conv2d(2, 4, kernel_size=(1, 3))
    x = torch.randn(1, 2, 5, 7)  # no gradient wanted for x: only the weight's
    assert step_flops(lambda: conv(x).sum().backward()) == 2 * 1200


def test_counter__grouped_convolution_counts_its_channels_per_group() -> None:
    conv = nn.Conv2d(4, 4, kernel_size=1, groups=2, bias=False)
    x = torch.randn(1, 4, 3, 3)  # 36 outputs, 2 input channels each
    assert step_flops(lambda: conv(x)) == 2 * 36 * 2


def test_counter__transposed_convolution_spreads_every_input_element() -> None:
    conv = nn.ConvTranspose2d(2, 4, kernel_size=3)
    x = torch.randn(1, 2, 5, 5)  # 50 inputs, each into 4 channels x 9 taps
    assert step_flops(lambda: conv(x)) == 2 * 50 * 36  # 3,600
    grouped = nn.ConvTranspose2d(4, 6, kernel_size=(1, 2), stride=(1, 2), groups=2)
    y = torch.randn(2, 4, 3, 5, requires_grad=True)  # 120 inputs, each into 3 x 2
    assert step_flops(lambda: grouped(y)) == 2 * 120 * 6  # 1,440
    assert step_flops(lambda: grouped(y).sum().backward()) == 3 * 1440


@pytest.mark.filterwarnings("ignore:Sparse CSR tensor support is in beta state")
def test_counter__sparse_operand_counts_its_non_zeros() -> None:
    dense = torch.zeros(6, 6)
    dense[0, 1] = dense[2, 3] = dense[4, 4] = dense[5, 0] = 1.0
    features = torch.randn(6, 9)
    for sparse in (dense.to_sparse(), dense.to_sparse_csr()):
        assert step_flops(lambda s=sparse: torch.sparse.mm(s, features)) == 2 * 4 * 9  # 72


def test_counter__sampled_product_counts_non_zeros_times_the_inner_size() -> None:
    pattern = torch.eye(4).to_sparse_csr()
    a, b = torch.randn(4, 3), torch.randn(3, 4)
    assert step_flops(lambda: torch.sparse.sampled_addmm(pattern, a, b)) == 2 * 4 * 3


def test_counter__keeps_a_count_per_operator() -> None:
    a, b = torch.randn(3, 4), torch.randn(4, 2)
    with ProductFlopCounter() as counter:
        a @ b
        torch.bmm(a[None], b[None])
    assert dict(counter.flops) == {"aten.mm": 48, "aten.bmm": 48}
    assert counter.total == 96


def test_gemm_peak__is_a_positive_finite_rate() -> None:
    peak = gemm_peak_gflops(size=128, repeats=3)
    assert math.isfinite(peak) and peak > 0
