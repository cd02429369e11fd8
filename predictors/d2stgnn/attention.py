"""The inherent block's self-attention with its keys projected once (D2STGNN, Shao et al.).

The inherent model attends over the GRU states of the input frames, then, auto-regressively,
from every new forecast state over all states so far. ``nn.MultiheadAttention`` called with the
whole key sequence at each forecast step projects every key and value again and keeps a copy of
each for the backward pass. Here the module's own weights are applied directly:

* :func:`attend_sequence`: the self-attention over the input frames, exactly the module's
  (its packed ``q, k, v`` projection and ``scaled_dot_product_attention``, the same dropout),
  also returning the projected keys and values, per head, as a :class:`KeyCache`.
* :func:`attend_new_key`: one forecast step, a query of one frame that is also the newest key:
  only it is projected; its scores against the cached keys are element-wise products summed
  over the head channels (no batched ``(1 x d) @ (d x L)`` products), then softmax, dropout of
  the weights (the same draws as the module's: weights laid out ``(rows, heads, 1, keys)``),
  the weighted sum of the values and the output projection.

The same numbers as ``attention(query, keys, keys, need_weights=False)[0]``, up to float
round-off.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import nn

__all__ = ["KeyCache", "attend_new_key", "attend_sequence"]


class KeyCache(NamedTuple):
    """Projected keys and values so far, per head.

    Attributes:
        keys: Of the input frames. # (rows, heads, frames, head_dim)
        values: Of the input frames. # (rows, heads, frames, head_dim)
        new_keys: Of the forecast states, or None before the first. # (rows, heads, s, head_dim)
        new_values: Likewise. # (rows, heads, s, head_dim)
    """

    keys: torch.Tensor
    values: torch.Tensor
    new_keys: torch.Tensor | None = None
    new_values: torch.Tensor | None = None


def _dropout_p(attention: nn.MultiheadAttention) -> float:
    return attention.dropout if attention.training else 0.0


def attend_sequence(
    attention: nn.MultiheadAttention, keys: torch.Tensor
) -> tuple[torch.Tensor, KeyCache]:
    """Self-attention of a sequence over itself, as ``attention(keys, keys, keys)``.

    Args:
        attention: A sequence-first module without masks, bias_k / bias_v or zero attention.
        keys: The sequence. # (frames, rows, hidden)

    Returns:
        ``(output (frames, rows, hidden), cache of its projected keys and values)``.
    """
    t, r, e = keys.shape
    h = attention.num_heads
    qkv = nn.functional.linear(
        keys, attention.in_proj_weight, attention.in_proj_bias
    )  # (t, rows, 3 e)
    q, k, v = qkv.view(t, r, 3, h, e // h).permute(2, 1, 3, 0, 4)  # (rows, heads, t, hd) each
    k, v = k.contiguous(), v.contiguous()
    out = nn.functional.scaled_dot_product_attention(q, k, v, dropout_p=_dropout_p(attention))
    out = out.permute(2, 0, 1, 3).reshape(t * r, e)  # (t rows, hidden), frame-major
    out = attention.out_proj(out).view(t, r, e)
    return out, KeyCache(k, v)


def attend_new_key(
    attention: nn.MultiheadAttention, new_key: torch.Tensor, cache: KeyCache
) -> tuple[torch.Tensor, KeyCache]:
    """Attention from one new frame over the cached keys and itself.

    As ``attention(new_key, all_keys, all_keys)`` with ``all_keys`` the cached frames followed
    by ``new_key``.

    Args:
        attention: The module of :func:`attend_sequence`.
        new_key: The query, appended to the keys. # (1, rows, hidden)
        cache: The keys and values so far.

    Returns:
        ``(output (1, rows, hidden), cache with the new key and value appended)``.
    """
    _, r, e = new_key.shape
    h = attention.num_heads
    d = e // h
    qkv = nn.functional.linear(
        new_key[0], attention.in_proj_weight, attention.in_proj_bias
    )  # (rows, 3e)
    q, k, v = qkv.view(r, 3, h, 1, d).unbind(1)  # (rows, heads, 1, hd) each
    new_keys = k if cache.new_keys is None else torch.cat([cache.new_keys, k], dim=2)
    new_values = v if cache.new_values is None else torch.cat([cache.new_values, v], dim=2)
    scale = 1.0 / d**0.5
    scores = torch.cat(
        [(q * cache.keys).sum(dim=-1), (q * new_keys).sum(dim=-1)], dim=-1
    )  # (rows, heads, frames + s)
    weights = torch.softmax(scores * scale, dim=-1)[:, :, None]  # (rows, heads, 1, keys)
    weights = nn.functional.dropout(weights, _dropout_p(attention), training=attention.training)
    frames = cache.keys.shape[2]
    out = weights[:, :, 0, :frames, None] * cache.values  # (rows, heads, frames, hd)
    out = out.sum(dim=2) + (weights[:, :, 0, frames:, None] * new_values).sum(dim=2)
    out = attention.out_proj(out.reshape(r, e))  # (rows, hidden)
    return out[None], KeyCache(cache.keys, cache.values, new_keys, new_values)
