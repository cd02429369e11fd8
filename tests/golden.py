"""What the golden tests share: exact metric values and a hash of an episode's trace."""

from __future__ import annotations

import dataclasses
import hashlib
import math
from typing import Any

import numpy as np


def exact_hex(value: Any) -> Any:
    """A metric exactly: floats as ``float.hex`` ("nan" for NaN), lists and tuples element by
    element, anything else as it is."""
    if isinstance(value, list | tuple):
        return [exact_hex(v) for v in value]
    if isinstance(value, float):
        return "nan" if math.isnan(value) else float(value).hex()
    return value


def trace_sha256(trace: Any, skip: tuple[str, ...] = ()) -> str:
    """SHA-256 of every field of a trace dataclass (name, then bytes), but those in ``skip``."""
    digest = hashlib.sha256()
    for field in dataclasses.fields(trace):
        if field.name in skip:
            continue
        value = getattr(trace, field.name)
        digest.update(field.name.encode())
        digest.update(
            np.ascontiguousarray(value).tobytes()
            if isinstance(value, np.ndarray)
            else repr(value).encode()
        )
    return digest.hexdigest()
