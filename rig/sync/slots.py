"""Placing a counter-less fixed-rate stream's samples after its decoder lost count (the ILD1700:
noise replaced an unknown number of values with junk, or the port was reopened after an
unplug while the sensor kept measuring).

The sensor's crystal kept ticking, so sample i was still taken at T0 + i·dt: what is unknown is
how many slots k the junk (or the gap) spanned. It shows in the receive times: numbered as if
no slot was lost, every sample after the break arrives k·dt later against the clock fit than
before it (a step in the receive-minus-device offset), and no sample can arrive before it was
sent. So k is the step of the floor of the arrival times over the samples after the break,
in slots; the floor of a short stretch sits a little high (few of its reads were prompt), so
between breaks close together each count is bounded by the later, longer stretches too (the
counts only grow along the stream). The samples after a break are held until `settle_s` of
them have arrived and the count is clear (the floor near a whole number of slots; on a busy
host no read may be prompt for a while), or `max_hold_s` has passed, then handed out with
their slots; until the fit has a line, a break costs no slot. The floor after a break is
compared with the floor just before it, on the same line, so the line's offset cancels; its
slope error does not (tens of ppm over the seconds held: a tenth of a slot at 2.5 kHz)."""

from __future__ import annotations

import itertools
from collections import deque
from dataclasses import dataclass

import numpy as np

from rig.sync.online import OnlineClockSync


@dataclass(frozen=True)
class Settled:
    """The next `count` samples given to `SlotResync.update`, in order, placed."""

    count: int
    device_s: np.ndarray  # slot · period
    synced_ns: np.ndarray  # the clock fit's host-epoch ns
    lost: np.ndarray  # int64, slots found empty just before each sample


# A floor step this far from a whole number of slots is not decided yet (if more receive times
# can come): a step's floor is measured to about a tenth of a slot when some reads were prompt.
AMBIGUOUS_SLOTS = 0.25


@dataclass(frozen=True)
class _Plan:
    index: np.ndarray
    receive_ns: np.ndarray
    bounds: list[int]  # [first, ...] of each stretch between breaks, then the end
    base: np.ndarray  # slots as if no break lost any
    steps: np.ndarray  # slots lost before each stretch, cumulative
    clear: bool  # the last stretch's count is clear


class SlotResync:
    def __init__(
        self,
        period_s: float,
        sync: OnlineClockSync,
        *,
        settle_s: float = 2.0,
        max_hold_s: float = 8.0,
    ) -> None:
        """`settle_s`, `max_hold_s`: receive-time spans (the unit of `receive_ns`, in s)."""
        if not (period_s > 0 and 0 < settle_s <= max_hold_s):
            raise ValueError("period_s must be > 0 and 0 < settle_s <= max_hold_s")
        self.period_s = period_s
        self.sync = sync
        self.settle_s = settle_s
        self.max_hold_s = max_hold_s
        self.breaks = 0  # breaks settled so far
        self._last_slot: int | None = None  # slot of the last sample handed out
        self._last_index: int | None = None  # its index as the decoder numbered it
        self._held: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        # The least-delayed sample of each piece placed over the last `settle_s`: (device s,
        # receive ns). The floor before a break is measured on them, against the same line
        # as the floor after it, so the line's own offset error cancels.
        self._recent: deque[tuple[float, int]] = deque()

    @property
    def holding(self) -> bool:
        return bool(self._held)

    def update(
        self, index: np.ndarray, receive_ns: np.ndarray, resync: np.ndarray
    ) -> list[Settled]:
        """Take the decoder's numbering (`index`, restarting is a break too), receive times and
        break marks of the next samples; return what can be placed now."""
        index = np.asarray(index, dtype=np.int64)
        receive_ns = np.asarray(receive_ns, dtype=np.int64)
        resync = np.asarray(resync, dtype=bool).copy()
        if not len(index):
            return []
        previous = self._held[-1][0][-1] if self._held else self._last_index
        if previous is not None and index[0] <= previous:
            resync[0] = True  # renumbered from scratch (a new decoder)
        resync[1:] |= np.diff(index) <= 0
        out: list[Settled] = []
        if not self._held:
            first_break = int(np.argmax(resync)) if resync.any() else len(index)
            if first_break:
                out.append(self._place(index[:first_break], receive_ns[:first_break]))
            index, receive_ns, resync = (a[first_break:] for a in (index, receive_ns, resync))
            if not len(index):
                return out
        self._held.append((index, receive_ns, resync))
        held_receive = np.concatenate([part[1] for part in self._held])
        held_resync = np.concatenate([part[2] for part in self._held])
        last_break = int(np.flatnonzero(held_resync)[-1])
        settled_span = (held_receive[-1] - held_receive[last_break]) * 1e-9
        held_span = (held_receive[-1] - held_receive[0]) * 1e-9
        if held_span >= self.max_hold_s or (settled_span >= self.settle_s and self._plan().clear):
            out.extend(self.flush())
        return out

    def flush(self) -> list[Settled]:
        """Place what is held with what is known now (the stream ended, or held too long)."""
        if not self._held:
            return []
        plan = self._plan()
        self._held = []
        self.breaks += len(plan.bounds) - 1
        shift = np.repeat(plan.steps, np.diff(plan.bounds))
        return [self._finish(plan.index, plan.base + shift, plan.receive_ns)]

    def _plan(self) -> _Plan:
        """The slots of what is held, as far as the receive times tell now."""
        index, receive_ns, resync = (
            np.concatenate([part[k] for part in self._held]) for k in range(3)
        )
        starts = np.flatnonzero(resync)
        if starts[0] != 0:
            starts = np.concatenate([[0], starts])
        bounds = [*starts.tolist(), len(index)]
        # Slots as if the breaks lost nothing: consecutive across breaks, as numbered within.
        base = np.empty(len(index), dtype=np.int64)
        next_slot = 0 if self._last_slot is None else self._last_slot + 1
        for first, stop in itertools.pairwise(bounds):
            base[first:stop] = next_slot + index[first:stop] - index[first]
            next_slot = int(base[stop - 1]) + 1
        steps = np.zeros(len(bounds) - 1, dtype=np.int64)
        clear = True
        if self.sync.ready and self._recent:
            step_ns = self.period_s * (1.0 + self.sync.skew_ppm * 1e-6) * 1e9
            floors = np.minimum.reduceat(
                self._late_ns(base * self.period_s, receive_ns), bounds[:-1]
            )
            recent = np.array(self._recent)
            before = float(self._late_ns(recent[:, 0], recent[:, 1].astype(np.int64)).min())
            slots = (floors - before) / step_ns
            counts = np.round(slots).astype(np.int64)
            # Each count is at most any later one (slots are only ever lost), never negative.
            steps = np.maximum(np.minimum.accumulate(counts[::-1])[::-1], 0)
            # The last stretch's floor halfway between two counts: no read since the break
            # was prompt enough to tell (a busy host); more receive times may.
            clear = abs(slots[-1] - counts[-1]) <= AMBIGUOUS_SLOTS
        return _Plan(index, receive_ns, bounds, base, steps, clear)

    def _late_ns(self, device_s: np.ndarray, receive_ns: np.ndarray) -> np.ndarray:
        """Receive time above the current line (the sync's transport delay taken out)."""
        mapped = self.sync.to_host_ns(device_s)
        return receive_ns - mapped - self.sync.transport_delay_s * 1e9

    def _place(self, index: np.ndarray, receive_ns: np.ndarray) -> Settled:
        """Samples that continue the numbering: slots follow the decoder's index."""
        if self._last_slot is None or self._last_index is None:
            slots = index - index[0]
        else:
            slots = self._last_slot + index - self._last_index
        return self._finish(index, slots, receive_ns)

    def _finish(self, index: np.ndarray, slots: np.ndarray, receive_ns: np.ndarray) -> Settled:
        previous = slots[0] - 1 if self._last_slot is None else self._last_slot
        lost = np.diff(np.concatenate([[previous], slots])) - 1
        device_s = slots * self.period_s
        synced = self.sync.update(device_s, receive_ns)
        self._last_slot, self._last_index = int(slots[-1]), int(index[-1])
        least = int(np.argmin(self._late_ns(device_s, receive_ns)))
        self._recent.append((float(device_s[least]), int(receive_ns[least])))
        while len(self._recent) > 1 and self._recent[0][1] < receive_ns[-1] - self.settle_s * 1e9:
            self._recent.popleft()
        return Settled(len(index), device_s, synced, lost)
