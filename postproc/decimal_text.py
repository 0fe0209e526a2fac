"""Fixed-point decimal text of number arrays by table look-up: the same characters as
``"%.{d}f" % v`` for each value, without formatting each float on its own.

A value already rounded to d decimals (what the writers print) is an integer count n of
10^-d units; its text is the sign, n // 10^d, a point and n % 10^d zero-padded to d digits.
Both parts come from small tables indexed by the array, so a batch costs a few numpy
indexing passes and one join. Values the tables cannot give exactly (not finite, too large,
or not within a quarter unit of the last printed place, where the rounding is a float
question) make the batch fall back to %-formatting, so the text is always printf's.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

#: Integer parts the tables cover: |v| < INT_LIMIT.
INT_LIMIT = 100_000


def decimal_pieces(values: np.ndarray, decimals: int, after: str = "") -> tuple[np.ndarray, np.ndarray] | None:
    """(heads, tails): object arrays of values' shape whose concatenation heads + tails is
    ``"%.{decimals}f" % v + after`` for each value v; None when a value is outside what the
    tables give exactly (see the module note): the caller then formats with %."""
    v = np.asarray(values, dtype=float)
    if decimals < 1 or not np.all(np.isfinite(v)):
        return None
    scale = 10**decimals
    scaled = v * scale
    n = np.rint(scaled)
    if np.any(np.abs(scaled - n) > 0.25) or np.any(np.abs(n) >= INT_LIMIT * scale):
        return None
    n = np.abs(n).astype(np.int64)
    whole, part = np.divmod(n, scale)
    integers = _integers(int(whole.max(initial=0)) + 1)
    # printf keeps the sign of a negative value that rounds to zero ("-0.000"): signbit, not n
    return integers[np.signbit(v).astype(np.intp), whole], _fractions(decimals, after)[part]


@lru_cache(maxsize=8)
def _integers_up_to(top: int) -> np.ndarray:
    return _frozen(np.array([[f"{k}." for k in range(top)], [f"-{k}." for k in range(top)]], dtype=object))


def _integers(top: int) -> np.ndarray:
    """(2, >= top) object array: "k." and "-k." for k below at least top (a power of two above 1024)."""
    return _integers_up_to(max(1024, 1 << (top - 1).bit_length()))


@lru_cache(maxsize=64)
def _fractions(decimals: int, after: str) -> np.ndarray:
    """(10^decimals,) object array: k zero-padded to `decimals` digits, then `after`."""
    return _frozen(np.array([f"{k:0{decimals}d}{after}" for k in range(10**decimals)], dtype=object))


def _frozen(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False  # shared by every batch: read only
    return a


def text_block(columns: list, n: int, sep: str = "\n") -> str:
    """n text rows joined by sep (none after the last), each the concatenation of the columns' pieces:
    a column is a string (the same in every row) or an object array (n,) of strings."""
    if n == 0:
        return ""
    table = np.empty((n, len(columns) + 1), dtype=object)
    for k, c in enumerate(columns):
        table[:, k] = c
    table[:, -1] = sep
    table[-1, -1] = ""
    return "".join(table.ravel().tolist())
