"""sbsim's stochastic convection "shuffle" (spec §2.6), vectorised and exact in distribution.

After every solve sbsim walks each room's air CVs in row-major order; with probability p it pairs
the CV with one candidate drawn uniformly from the room CVs at squared offset <= `distance` (a
radius of sqrt(5) CVs for distance 5, the CV itself included), shuffles the list of pairs, and swaps
the pairs' temperatures one after another.

Here the draws come from a `numpy.random.Generator` instead of Python's `random`, so the draw order
differs from sbsim, but the distribution of the result is the same: sequential swaps in a random
order equal swaps applied in rounds, where a round applies every pending swap that comes before all
pending swaps sharing a CV with it (swaps on disjoint CVs commute).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sbdata.sim.floorplan import FloorPlan


@dataclass(frozen=True)
class ShuffleTable:
    """Candidate partners per room CV. `cells` are flat grid indices in row-major order."""

    cells: np.ndarray  # (N,) int32 flat index of each room CV
    candidates: np.ndarray  # (N, K) int32 flat index of partner candidates, valid ones first
    counts: np.ndarray  # (N,) number of valid candidates (>= 1: the CV itself)


def build_shuffle_table(fp: FloorPlan, distance: int) -> ShuffleTable:
    """Candidates for every air CV: same-room CVs at squared offset <= `distance` in a [-d, d) window."""
    h, w = fp.shape
    zone = fp.zone_id
    cells = np.flatnonzero(zone.ravel() >= 0).astype(np.int32)
    rows, cols = np.divmod(cells, w)
    own = zone.ravel()[cells]
    offsets = [
        (di, dj)
        for di in range(-distance, distance)
        for dj in range(-distance, distance)
        if di * di + dj * dj <= distance
    ]
    cand = np.full((len(cells), len(offsets)), -1, np.int32)
    for k, (di, dj) in enumerate(offsets):
        r, c = rows + di, cols + dj
        ok = (r >= 0) & (r < h) & (c >= 0) & (c < w)
        ok[ok] = zone[r[ok], c[ok]] == own[ok]
        cand[ok, k] = r[ok] * w + c[ok]
    # Valid candidates first, keeping sbsim's scan order (row offset, then column offset).
    order = np.argsort(cand < 0, axis=1, kind="stable")
    cand = np.take_along_axis(cand, order, axis=1)
    counts = (cand >= 0).sum(axis=1).astype(np.int32)
    return ShuffleTable(cells=cells, candidates=cand, counts=counts)


def shuffle_room_air(temp: np.ndarray, table: ShuffleTable, p: float, rng: np.random.Generator) -> None:
    """Apply one shuffle to a flat (H*W,) temperature grid in place."""
    n = len(table.cells)
    if p <= 0 or n == 0:
        return
    chosen = np.arange(n) if p >= 1 else np.flatnonzero(rng.random(n) <= p)
    pick = (rng.random(len(chosen)) * table.counts[chosen]).astype(np.int32)
    a = table.cells[chosen]
    b = table.candidates[chosen, pick]
    real = a != b  # a CV paired with itself swaps nothing and commutes with everything
    a, b = a[real], b[real]
    # A uniformly random order of the swaps: random keys, ties broken by position (unique keys).
    shift = max(int(len(a)).bit_length(), 1)
    key = (rng.integers(0, 1 << (62 - shift), len(a), dtype=np.int64) << shift) + np.arange(len(a))
    big = np.iinfo(np.int64).max
    first = np.full(temp.shape[0], big, np.int64)  # smallest pending key touching each CV
    while len(a):
        first[b] = big
        first[a] = key  # every CV starts at most one swap, so these writes never collide
        np.minimum.at(first, b, key)
        ready = (first[a] == key) & (first[b] == key)
        ra, rb = a[ready], b[ready]
        temp[ra], temp[rb] = temp[rb], temp[ra]
        pending = ~ready
        a, b, key = a[pending], b[pending], key[pending]
