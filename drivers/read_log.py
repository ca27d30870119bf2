"""Which read delivered which byte of a stream, so decoded samples can be tagged with the host
time of their read and their offset in it (NIDAS-style, docs/instruments.md §6)."""

from __future__ import annotations

import numpy as np

_KEEP_READS = 256  # a sample is handed out at most a few reads after it arrived


class ReadLog:
    """Stream positions count bytes from the first one logged."""

    def __init__(self) -> None:
        self._starts = np.zeros(0, dtype=np.int64)
        self._times = np.zeros(0, dtype=np.int64)
        self._next_start = 0

    def record(self, length: int, host_time_ns: int) -> None:
        """Log a read of `length` bytes that finished at `host_time_ns`."""
        if length <= 0:
            return
        self._starts = np.append(self._starts[-_KEEP_READS:], self._next_start)
        self._times = np.append(self._times[-_KEEP_READS:], host_time_ns)
        self._next_start += length

    def tag(self, stream_index: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(host_time_ns, byte_offset) of the reads holding bytes `stream_index`."""
        if len(stream_index) == 0:
            return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
        if len(self._starts) == 0 or stream_index.min() < self._starts[0]:
            raise ValueError("a sample's byte is older than the reads still logged")
        read = np.searchsorted(self._starts, stream_index, side="right") - 1
        return self._times[read], stream_index - self._starts[read]
