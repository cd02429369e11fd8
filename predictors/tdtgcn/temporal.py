"""The temporal parts of TDTGCN's MSTSF block (paper Sec. IV-A, left of the TDTGCN figure).

* :func:`dominant_periods` and :class:`FFTPeriodBlock`: the FFT top-``k`` periods with a 2-D CNN
  over the period-reshaped series, fused by the amplitudes' softmax (after TimesNet).
* :func:`wavelet_band_operators` and :class:`DWTBands`: the discrete wavelet decomposition as
  frame-aligned band channels.

Every tensor is laid out ``(batch, channels, nodes, frames)`` unless said otherwise.
"""

from __future__ import annotations

import warnings

import numpy as np
import pywt
import torch
from torch import nn

__all__ = [
    "DWTBands",
    "FFTPeriodBlock",
    "candidate_periods",
    "dominant_periods",
    "wavelet_band_operators",
]


# ------------------------------------------------------------------------------- FFT
def candidate_periods(frames: int) -> tuple[int, ...]:
    """The distinct periods ``frames // f`` of the frequencies ``f = 1 .. frames // 2``."""
    return tuple(sorted({frames // f for f in range(1, frames // 2 + 1)}, reverse=True))


def dominant_periods(x: torch.Tensor, k_top: int) -> tuple[torch.Tensor, torch.Tensor]:
    """The ``k_top`` dominant FFT frequencies of a series and their periods (TimesNet).

    The DC term is left out; the period of frequency ``f`` of a ``T``-frame series is
    ``T // f``.

    Args:
        x: Series along the last axis. # (..., T), T >= 2
        k_top: Frequencies kept (capped at ``T // 2``).

    Returns:
        ``(periods, amplitudes)``, each ``(..., k)``, strongest first; periods are int64.
    """
    frames = x.shape[-1]
    amp = torch.fft.rfft(x, dim=-1).abs()[..., 1 : frames // 2 + 1]  # (..., T // 2)
    k = min(k_top, amp.shape[-1])
    values, index = torch.topk(amp, k, dim=-1)  # (..., k)
    return frames // (index + 1), values


class FFTPeriodBlock(nn.Module):
    """FFT multi-period 2-D convolution of the MSTSF block (Sec. IV-A; TimesNet's TimesBlock).

    Per sample and sector, the ``k_top`` dominant frequencies of the channel-averaged amplitude
    spectrum are found (:func:`dominant_periods`); the series is zero-padded to a multiple of
    each period ``p``, reshaped to ``(T / p) x p`` and passed through a 2-D CNN (two convolutions
    with a GELU between them, shared by all periods), and the reshaped-back outputs are summed
    with the softmax of the ``k_top`` amplitudes as weights. Unlike TimesNet, the periods are
    chosen per sample and sector rather than per batch, so a forecast does not depend on the
    other windows of its batch: the weights of the periods not chosen are 0, and the CNN of a
    period is run on the series that chose it (those with weight 0 would add exact zeros).

    Args:
        channels: Channels in and out.
        frames: Series length ``T >= 2``.
        k_top: Dominant frequencies.
        kernel: 2-D convolution kernel (odd).
    """

    period_slot: torch.Tensor

    def __init__(self, channels: int, frames: int, k_top: int, kernel: int) -> None:
        super().__init__()
        if frames < 2:
            raise ValueError(f"the FFT block needs at least 2 frames, got {frames}")
        self.frames = frames
        self.k_top = k_top
        self.periods = candidate_periods(frames)
        lookup = torch.tensor([self.periods.index(frames // f) for f in range(1, frames // 2 + 1)])
        self.register_buffer("period_slot", lookup, persistent=False)  # frequency-1 -> slot
        pad = kernel // 2
        self.conv = nn.Sequential(
            nn.Conv2d(channels, channels, kernel, padding=pad),
            nn.GELU(),
            nn.Conv2d(channels, channels, kernel, padding=pad),
        )

    def period_weights(self, x: torch.Tensor) -> torch.Tensor:
        """Softmax amplitude weight of every candidate period per sample and sector.

        Args:
            x: # (B, C, N, T)

        Returns:
            # (B, N, len(periods)), rows summing to 1.
        """
        amp = torch.fft.rfft(x, dim=-1).abs().mean(1)[..., 1 : self.frames // 2 + 1]  # (B, N, F)
        k = min(self.k_top, amp.shape[-1])
        values, index = torch.topk(amp, k, dim=-1)  # (B, N, k)
        weights = torch.softmax(values, dim=-1)  # (B, N, k)
        slots = self.period_slot[index]  # (B, N, k)
        out = x.new_zeros(*amp.shape[:2], len(self.periods))
        return out.scatter_add(-1, slots, weights)  # (B, N, P)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``x`` (B, C, N, T) -> the fused multi-period features (B, C, N, T)."""
        b, c, n, t = x.shape
        weights = self.period_weights(x).reshape(b * n, -1)  # (B N, P)
        flat = x.permute(0, 2, 1, 3).reshape(b * n, c, t)  # (B N, C, T)
        out = x.new_zeros(b * n, c, t)  # (B N, C, T)
        for slot, p in enumerate(self.periods):
            chosen = torch.nonzero(weights[:, slot] > 0).squeeze(1)  # (M,) series with weight
            if chosen.numel() == 0:
                continue
            m, rows = chosen.numel(), -(-t // p)
            padded = nn.functional.pad(flat[chosen], (0, rows * p - t))  # (M, C, rows p)
            grid = padded.reshape(m, c, rows, p)  # (M, C, rows, p)
            y = self.conv(grid).reshape(m, c, rows * p)[..., :t]  # (M, C, T)
            out = out.index_add(0, chosen, weights[chosen, slot, None, None] * y)
        return out.reshape(b, n, c, t).permute(0, 2, 1, 3)  # (B, C, N, T)


# ------------------------------------------------------------------------------- DWT
def wavelet_band_operators(frames: int, wavelet: str, levels: int) -> np.ndarray:
    """Linear operators mapping a series to each wavelet band, back on the frame grid.

    Band ``0`` is the approximation ``cA_L``, band ``l`` (``1..L``) the detail ``cD_{L+1-l}``
    (PyWavelets' ``wavedec`` order). Each operator is the multilevel DWT (``mode=
    "periodization"``), all other bands zeroed, and the inverse DWT, cropped to ``frames``: the
    bands are the multi-resolution parts of the series and sum to it exactly. Built by applying
    PyWavelets to the unit vectors, so the torch side is an exact, differentiable matrix product.

    Args:
        frames: Series length ``T >= 1``.
        wavelet: A PyWavelets discrete wavelet.
        levels: Levels ``L >= 1`` (capped at ``pywt.dwt_max_level``, at least 1).

    Returns:
        # (L' + 1, T, T) float32 with ``bands[b] = ops[b] @ x``.
    """
    w = pywt.Wavelet(wavelet)
    levels = max(1, min(levels, pywt.dwt_max_level(frames, w.dec_len)))
    ops = np.zeros((levels + 1, frames, frames))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # "level too high" on very short windows
        for i in range(frames):
            unit = np.zeros(frames)
            unit[i] = 1.0
            coeffs = pywt.wavedec(unit, w, mode="periodization", level=levels)
            for band in range(levels + 1):
                kept = [c if j == band else np.zeros_like(c) for j, c in enumerate(coeffs)]
                ops[band, :, i] = pywt.waverec(kept, w, mode="periodization")[:frames]
    return ops.astype(np.float32)


class DWTBands(nn.Module):
    """Discrete wavelet decomposition as extra channels (MSTSF block, Sec. IV-A).

    Every channel is split into its ``L + 1`` frame-aligned bands
    (:func:`wavelet_band_operators`), giving ``C (L + 1)`` channels, which a learned 1x1
    convolution (``mix``) maps back to ``C``. :meth:`set_identity` makes ``mix`` the sum of the
    bands, so the block returns its input exactly (perfect reconstruction).

    Args:
        channels: Channels ``C``.
        frames: Series length.
        wavelet: PyWavelets wavelet name.
        levels: Decomposition levels (capped, see :func:`wavelet_band_operators`).
    """

    operators: torch.Tensor

    def __init__(self, channels: int, frames: int, wavelet: str, levels: int) -> None:
        super().__init__()
        ops = wavelet_band_operators(frames, wavelet, levels)
        self.register_buffer("operators", torch.from_numpy(ops))  # (L + 1, T, T)
        self.num_bands = ops.shape[0]
        self.mix = nn.Conv2d(channels * self.num_bands, channels, kernel_size=1)

    def bands(self, x: torch.Tensor) -> torch.Tensor:
        """``x`` (B, C, N, T) -> its bands (B, C, L + 1, N, T), summing to ``x`` over axis 2."""
        return torch.einsum("lst,bcnt->bclns", self.operators, x)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``x`` (B, C, N, T) -> ``mix`` of its bands (B, C, N, T)."""
        b, c, n, t = x.shape
        return self.mix(self.bands(x).reshape(b, c * self.num_bands, n, t))

    @torch.no_grad()
    def set_identity(self) -> None:
        """Sets ``mix`` to the per-channel sum of the bands (the block then returns its input)."""
        c = self.mix.out_channels
        weight = torch.zeros_like(self.mix.weight)  # (C, C (L + 1), 1, 1)
        for ch in range(c):
            weight[ch, ch * self.num_bands : (ch + 1) * self.num_bands] = 1.0
        self.mix.weight.copy_(weight)
        assert self.mix.bias is not None
        self.mix.bias.zero_()
