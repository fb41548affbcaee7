"""Longest monotone chains of matched sample pairs: both fibres are walked in one direction."""

from __future__ import annotations

import bisect

import numpy as np


def monotone(pairs: np.ndarray) -> np.ndarray:
    """Keep the longest chain of pairs strictly increasing in both of the first two columns."""
    return pairs[monotone_index(pairs)]


def monotone_index(pairs: np.ndarray) -> np.ndarray:
    """Row indices of the longest chain strictly increasing in columns 0 and 1, in order."""
    n = len(pairs)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    # Sorting ties in column 0 by decreasing column 1 makes a strictly increasing run of
    # column 1 also strictly increasing in column 0 (the classic 2D longest-chain trick).
    order = np.lexsort((-pairs[:, 1], pairs[:, 0]))
    # The walk runs on Python numbers: indexing numpy scalars cost most of its time.
    second = pairs[:, 1].astype(np.float64).tolist()
    tails: list[int] = []
    tail_vals: list[float] = []
    prev = [-1] * n
    for i in order.tolist():
        value = second[i]
        pos = bisect.bisect_left(tail_vals, value)
        if pos > 0:
            prev[i] = tails[pos - 1]
        if pos == len(tails):
            tails.append(i)
            tail_vals.append(value)
        else:
            tails[pos] = i
            tail_vals[pos] = value
    chain = []
    i = tails[-1]
    while i >= 0:
        chain.append(i)
        i = prev[i]
    return np.array(chain[::-1], dtype=np.int64)
