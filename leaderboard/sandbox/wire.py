"""The replies of a policy's process: a JSON header and raw float64 arrays, never pickles.

What a policy's process sends is parsed here, every length checked, so that nothing it sends
is executed by the evaluator (:mod:`leaderboard.sandbox.host`).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["MAX_REPLY_BYTES", "pack", "unpack"]

#: The largest reply accepted from a policy's process (an (N, 5) float64 array is 40·N bytes).
MAX_REPLY_BYTES = 1 << 26


def pack(header: Mapping[str, Any], arrays: Mapping[str, NDArray[Any]] | None = None) -> bytes:
    """A reply: 4-byte header length, a JSON header, then each array's float64 bytes."""
    chunks, metas = [], []
    for name, array in (arrays or {}).items():
        data = np.ascontiguousarray(array, dtype="<f8")
        metas.append([name, list(data.shape)])
        chunks.append(data.tobytes())
    head = json.dumps({**header, "arrays": metas}).encode()
    return len(head).to_bytes(4, "little") + head + b"".join(chunks)


def unpack(data: bytes) -> tuple[dict[str, Any], dict[str, NDArray[np.float64]]]:
    """Parse a :func:`pack`-ed reply, checking every length.

    Raises:
        ValueError: if the bytes are not a well-formed reply.
    """
    size = int.from_bytes(data[:4], "little")
    header = json.loads(data[4 : 4 + size].decode("utf-8"))
    if not isinstance(header, dict) or not isinstance(header.get("arrays"), list):
        raise ValueError("the header is not a JSON object with an 'arrays' list")
    arrays, offset = {}, 4 + size
    for meta in header.pop("arrays"):
        name, shape = meta
        if not isinstance(name, str) or not all(isinstance(d, int) and 0 <= d < 2**31 for d in shape):
            raise ValueError(f"bad array entry {meta!r}")
        nbytes = 8 * math.prod(shape)
        if offset + nbytes > len(data):
            raise ValueError("the arrays are shorter than their header says")
        arrays[name] = np.frombuffer(data, "<f8", math.prod(shape), offset).reshape(shape).copy()
        offset += nbytes
    if offset != len(data):
        raise ValueError("trailing bytes after the arrays")
    return header, arrays
