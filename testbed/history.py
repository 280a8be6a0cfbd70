"""Histories that grow by one row per step (robot paths) kept compact:
float64 rows in one buffer that doubles when full, 8 bytes a value instead of a Python object
(a float, a tuple or a two-element array, 50-130 bytes) each."""
from __future__ import annotations

import numpy as np


class Rows:
    def __init__(self, width: int, capacity: int = 256):
        self._buf = np.empty((max(capacity, 1), width))
        self._n = 0

    def __len__(self) -> int:
        return self._n

    def append(self, *values: float) -> None:
        if self._n == len(self._buf):
            grown = np.empty((2 * len(self._buf), self._buf.shape[1]))
            grown[:self._n] = self._buf
            self._buf = grown
        self._buf[self._n] = values
        self._n += 1

    def array(self) -> np.ndarray:
        """The rows so far, a copy (n x width)."""
        return self._buf[:self._n].copy()
