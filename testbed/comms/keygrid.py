"""A set of integer grid keys (cell or voxel indices) held as one byte per key of a box.

A talker remembers every edge cell and anchor voxel it ever sent; as Python sets of tuples
that is ~150 bytes a key and grows with everything seen, tens of MiB per robot over a long
warehouse mission. Here the keys inside a box (the world and a margin) are a numpy bool grid,
fixed in size, and the few outside it a Python set: the same membership as a set, bounded by
the box."""
from __future__ import annotations

from collections.abc import Iterable

import numpy as np


class KeyGrid:
    def __init__(self, lo: Iterable[int], shape: Iterable[int]):
        self.lo = np.asarray(list(lo), dtype=np.int64)
        self.shape = np.asarray(list(shape), dtype=np.int64)
        if self.lo.shape != self.shape.shape or (self.shape <= 0).any():
            raise ValueError("lo and shape need one positive size per dimension")
        self.grid = np.zeros(tuple(self.shape), bool)
        self.outside: set[tuple[int, ...]] = set()

    @classmethod
    def covering(cls, lo_m: Iterable[float], hi_m: Iterable[float], cell_m: float) -> "KeyGrid":
        """The keys floor(p / cell_m) of the points p in the box [lo_m, hi_m]."""
        lo = np.floor(np.asarray(list(lo_m), float) / cell_m).astype(np.int64)
        hi = np.floor(np.asarray(list(hi_m), float) / cell_m).astype(np.int64)
        return cls(lo, hi - lo + 1)

    def _keys(self, keys) -> np.ndarray:
        if isinstance(keys, (set, frozenset, list, tuple)) and not isinstance(keys, np.ndarray):
            keys = list(keys)
        return np.asarray(keys, dtype=np.int64).reshape(-1, len(self.lo))

    def _inside(self, keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        local = keys - self.lo
        return ((local >= 0) & (local < self.shape)).all(axis=1), local

    def contains(self, keys) -> np.ndarray:
        """Per key (rows of an N x d array, or an iterable of d-tuples): whether it is held."""
        keys = self._keys(keys)
        inside, local = self._inside(keys)
        out = np.zeros(len(keys), bool)
        out[inside] = self.grid[tuple(local[inside].T)]
        if self.outside:
            out[~inside] = [k in self.outside for k in map(tuple, keys[~inside].tolist())]
        return out

    def missing(self, keys) -> set[tuple[int, ...]]:
        """The keys not held, as a set of tuples of ints (set difference keys - self)."""
        keys = self._keys(keys)
        return set(map(tuple, keys[~self.contains(keys)].tolist()))

    def add(self, keys) -> None:
        keys = self._keys(keys)
        inside, local = self._inside(keys)
        self.grid[tuple(local[inside].T)] = True
        self.outside.update(map(tuple, keys[~inside].tolist()))

    def __contains__(self, key) -> bool:
        return bool(self.contains([key])[0])

    def __len__(self) -> int:
        return int(np.count_nonzero(self.grid)) + len(self.outside)
