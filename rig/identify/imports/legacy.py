"""Importing the thesis's own captures: the Arduino's text (CoolTerm files of the table A.7
sketch) and the laser's raw byte stream, decoded with the drivers' decoders, put on one clock
and turned into a session.

- Angle: counts of the 10-bit read-out, unwrapped. The encoder's zero is wherever its magnet
  sat, so the rest angle is estimated from the data (midpoints of successive turning points)
  and reported with its standard error; the identification refines it as an offset anyway.
- Displacement: digits → millimetres from the start of the measuring range (range from the
  instrument config or an option), minus the laser's zero (an option, else the median of the
  first second: the support at rest before a run). Sample times are index / measuring rate.
- Time of the Arduino's lines: from their millisecond stamps and line numbers, on the
  loop's steady pace (`pacing`); the board's kind (an Uno's millis() that skips a value in
  42, or one that counts every ms) told from the stamps themselves (`board_kind`).
- Clock: the two captures start at unrelated moments; `alignment.align` finds the offset and
  rate between them from the coil's 100 Hz ripple and the support's acceleration steps at
  relay openings, searched about the captures' start difference (or the user's offset). The
  session is put on the laser's clock (a quartz; the Uno's ceramic resonator is off by up to
  ±0.5 %).
- Waveform (optional): the generator's point file and point rate give the exact switching
  edges; they are aligned on the sampled switching signal and written as exact edges."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drivers.encoder import AngleUnwrapper, LegacyLineDecoder, millis_skip_test
from drivers.ild1700 import BinaryValueDecoder, digits_to_mm, flags_of
from rig.identify.imports.alignment import GIVEN_OFFSET_SPAN_S, Alignment, align
from rig.identify.imports.pacing import paced_times
from rig.identify.initial import rest_level
from rig.identify.measured import Signal, switching_edges
from rig.session_data import (
    LASER_OK,
    AngleStream,
    DisplacementStream,
    SessionData,
    SwitchingStream,
)
from rig.waveforms import SwitchingWaveform

LEGACY_COUNTS_PER_REV = 1024
EXACT_EDGE_PAIR_S = 1e-6  # an exact edge is written as two samples this far apart


@dataclass
class LaserSettings:
    measuring_range_mm: float = 20.0
    rate_hz: float = 2500.0  # values per second on the wire
    zero_mm: float | None = None  # reading (from SMR) at the support's rest
    direction: int = 1  # +1 if the reading grows as the support goes up
    smr_first_valid: int = 161
    emr_last_valid: int = 16207


@dataclass
class ImportReport:
    """What the import found and assumed, for the user and the session metadata."""

    notes: dict[str, object] = field(default_factory=dict)

    def metadata(self) -> dict[str, str]:
        """The notes as session metadata: strings as they are, anything else as JSON."""
        return {f"import_{k}": v if isinstance(v, str) else json.dumps(v)
                for k, v in self.notes.items()}


@dataclass
class ArduinoCapture:
    stamps: np.ndarray  # [s] the board's millis() clock, as printed
    time: np.ndarray  # [s] the lines' times on that clock, finer than the stamps (`pacing`)
    counts: np.ndarray
    switching: np.ndarray
    dropped: int


# Fewer stamps than this many an Uno would never print, expected of a board that counts every
# millisecond, leave the board's kind undecided (an Uno is assumed, and said).
BOARD_TEST_MIN_EXPECTED = 10.0


def board_kind(data: bytes) -> tuple[bool, str]:
    """Whether the board's millis() skips a value about every 42 ms (an Uno's Timer0) or
    counts every millisecond, from the capture itself: decoded without assuming either, an
    Uno's stamps never show the values it skips, the other kind's show one in 42. Returns
    (skips, what the test saw)."""
    stamps = np.round(1e3 * LegacyLineDecoder(millis_skips=False).feed(data).device_time_s)
    impossible, expected = millis_skip_test(stamps)
    seen = f"{impossible} of {len(stamps)} stamps are values an Uno's millis() skips"
    if expected < BOARD_TEST_MIN_EXPECTED:
        return True, f"assumed an Uno (too few lines to tell: {seen})"
    if impossible < 0.2 * expected:
        return True, f"millis() skips, as an Uno's ({seen}; {expected:.0f} expected otherwise)"
    return False, f"millis() counts every millisecond ({seen}, as such a board shows)"


def read_arduino_text(path: str | Path, switching_threshold: int = 512,
                      report: ImportReport | None = None) -> ArduinoCapture:
    data = Path(path).read_bytes()
    skips, seen = board_kind(data)
    if report is not None:
        report.notes["arduino_board"] = seen
    decoder = LegacyLineDecoder(switching_threshold=switching_threshold, millis_skips=skips)
    samples = decoder.feed(data)
    if len(samples) < 10:
        raise ValueError(f"{path}: fewer than 10 good lines of the legacy sketch's format "
                         f"({decoder.lines_seen} lines seen)")
    return ArduinoCapture(samples.device_time_s,
                          paced_times(samples.device_time_s, samples.sequence),
                          samples.counts, samples.switching, samples.dropped)


@dataclass
class LaserCapture:
    index: np.ndarray  # place of each value in the output sequence (broken ones counted)
    digits: np.ndarray
    flags: np.ndarray
    dropped: int


def read_laser_bytes(path: str | Path, settings: LaserSettings) -> LaserCapture:
    decoder = BinaryValueDecoder()
    data = Path(path).read_bytes()
    values = decoder.feed(data + b"\x80\x00" * 7)  # pad values let the last ones out
    keep = values.stream_end < len(data)
    digits = values.digits[keep]
    if len(digits) < 10:
        raise ValueError(f"{path}: fewer than 10 laser values in the binary format")
    flags = flags_of(digits, values.suspect[keep], settings.smr_first_valid,
                     settings.emr_last_valid)
    # A file has no receive times to tell how many values a stretch of junk replaced: its
    # bytes are taken as the sensor's, two per value (right for bytes garbled, not added).
    lost = values.junk_bytes[keep] // 2
    index = values.sample_index[keep] + np.cumsum(lost)
    return LaserCapture(index, digits, flags, int(lost.sum()))


def _angle(capture: ArduinoCapture, time: np.ndarray, report: ImportReport) -> AngleStream:
    unwrapper = AngleUnwrapper(LEGACY_COUNTS_PER_REV, 0.0, 1)
    raw = unwrapper.convert(capture.counts)
    resolution = 2 * math.pi / LEGACY_COUNTS_PER_REV
    rest, rest_error = rest_level(Signal("angle", time, raw, resolution / math.sqrt(12),
                                         resolution))
    report.notes["angle_rest_rad"] = rest
    report.notes["angle_rest_stderr_rad"] = rest_error
    return AngleStream(time, capture.stamps.copy(), capture.counts.astype(np.int64), raw - rest,
                       LEGACY_COUNTS_PER_REV)


def _displacement(capture: LaserCapture, settings: LaserSettings, time: np.ndarray,
                  report: ImportReport) -> DisplacementStream:
    distance = digits_to_mm(capture.digits.astype(float), settings.measuring_range_mm)
    good = capture.flags == LASER_OK
    zero = settings.zero_mm
    if zero is None:
        first = good & (time <= time[0] + 1.0)
        if not first.any():
            raise ValueError("no good laser value in the first second to take the zero from; "
                             "give the laser's zero")
        zero = float(np.median(distance[first]))
        report.notes["laser_zero_mm"] = f"{zero:.4f} (median of the first second)"
    else:
        report.notes["laser_zero_mm"] = f"{zero:.4f} (given)"
    millimetres = settings.direction * (distance - zero)
    metres = np.where(good, millimetres * 1e-3, np.nan)
    return DisplacementStream(time, capture.index / settings.rate_hz,
                              capture.digits.astype(np.int64), metres,
                              capture.flags.astype(np.int64))


def align_waveform(waveform: SwitchingWaveform, time: np.ndarray, level: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, dict[str, float]]:
    """Exact edges of the looped waveform placed on the sampled switching signal: the loop
    position by the best agreement of levels, then a straight line through the matched
    edges (start and clock rate)."""
    n, rate = len(waveform.levels), waveform.point_rate
    loop = n / rate
    levels = waveform.levels.astype(np.int8)
    observed = (level > 0).astype(np.int8)
    best_shift, best_agreement = 0, -1.0
    relative = time - time[0]
    for shift in range(n):
        index = (np.floor(relative * rate).astype(np.int64) + shift) % n
        agreement = float(np.mean(levels[index] == observed))
        if agreement > best_agreement:
            best_shift, best_agreement = shift, agreement
    start = time[0] - best_shift / rate
    cycles = math.ceil((time[-1] - start) / loop) + 1
    edge_t, edge_l = waveform.edges(cycles * loop)
    edge_t = edge_t + start
    seen_t, seen_l = switching_edges(time, level)
    matched, reference = [], []
    for t, lev in zip(seen_t[1:], seen_l[1:], strict=True):
        k = int(np.argmin(np.abs(edge_t - t)))
        if edge_l[k] == lev and abs(edge_t[k] - t) < 1.5 / rate + 2 * np.median(np.diff(time)):
            matched.append(t)
            reference.append(edge_t[k])
    if len(matched) < 2:
        raise ValueError("the waveform file does not match the recorded switching signal")
    design = np.column_stack([np.ones(len(reference)), np.array(reference) - start])
    (origin, scale), *_ = np.linalg.lstsq(design, np.array(matched), rcond=None)
    exact = origin + scale * (edge_t - start)
    inside = (exact > time[0]) & (exact < time[-1])
    first_level = int(edge_l[max(int(np.searchsorted(exact, time[0], side="right")) - 1, 0)])
    info = {"agreement": best_agreement, "matched_edges": float(len(matched)),
            "rate_ppm": 1e6 * (scale - 1.0)}
    return np.concatenate(([time[0]], exact[inside])), np.concatenate(
        ([first_level], edge_l[inside])), info


def exact_switching(edge_times: np.ndarray, edge_levels: np.ndarray) -> SwitchingStream:
    """A switching stream that carries exact edges: each edge as the old level just before
    it and the new level at it."""
    times = [edge_times[0]]
    levels = [int(edge_levels[0])]
    for t, level in zip(edge_times[1:], edge_levels[1:], strict=True):
        times += [t - EXACT_EDGE_PAIR_S, t]
        levels += [1 - int(level), int(level)]
    return SwitchingStream(np.array(times), np.array(levels, dtype=np.uint8))


def import_legacy(
    arduino: str | Path | None,
    laser: str | Path | None,
    laser_settings: LaserSettings,
    waveform: SwitchingWaveform | None = None,
    max_offset_s: float = 30.0,
    switching_threshold: int = 512,
    arduino_clock_ppm: float | None = None,
    offset_s: float | None = None,
    relay: str | None = None,
) -> tuple[SessionData, ImportReport, Alignment | None]:
    """A session from legacy captures (either alone, or both, aligned).
    `arduino_clock_ppm`: how fast the board's clock runs [ppm], for an Arduino capture
    alone (with the laser capture the alignment measures it; the import reports it as
    `arduino_clock_ppm`, for the board's other captures). `offset_s`: how much later the
    Arduino capture started than the laser's [s], when the user knows it (to within
    `GIVEN_OFFSET_SPAN_S`); else the offset is searched within `max_offset_s` of the captures
    starting together. `relay`: "ideal" or "current-zero" when the user knows the relay's
    kind, else told from the data."""
    if arduino is None and laser is None:
        raise ValueError("give the Arduino text, the laser bytes, or both")
    if waveform is not None and arduino is None:
        raise ValueError("the waveform is placed on the Arduino's switching signal: give the "
                         "Arduino capture with it")
    if arduino_clock_ppm is not None and (arduino is None or laser is not None):
        raise ValueError("the Arduino's clock rate applies to an Arduino capture alone; with "
                         "the laser capture the alignment measures it")
    report = ImportReport()
    arduino_capture = (read_arduino_text(arduino, switching_threshold, report) if arduino
                       else None)
    laser_capture = read_laser_bytes(laser, laser_settings) if laser else None
    alignment = None
    angle_time = laser_time = None
    if arduino_capture is not None:
        angle_time = arduino_capture.time.copy()  # the board's clock
        report.notes["arduino_lines_dropped"] = arduino_capture.dropped
        if arduino_clock_ppm is not None:
            angle_time /= 1.0 + 1e-6 * arduino_clock_ppm
            report.notes["arduino_clock_ppm"] = f"{arduino_clock_ppm:g} (given)"
        elif laser is None:
            report.notes["arduino_clock_ppm"] = (
                "0 (assumed: the board's resonator can be off by up to ±0.5 %, which scales "
                "every time and rate; measure it on a capture with the laser)")
    if laser_capture is not None:
        laser_time = laser_capture.index / laser_settings.rate_hz
        report.notes["laser_values_dropped"] = laser_capture.dropped
    if arduino_capture is not None and laser_capture is not None:
        assert angle_time is not None and laser_time is not None
        edge_t, edge_l = switching_edges(angle_time, arduino_capture.switching)
        metres = digits_to_mm(laser_capture.digits.astype(float),
                              laser_settings.measuring_range_mm) * 1e-3
        metres = np.where(laser_capture.flags == LASER_OK, metres, np.nan)
        grid = np.full(int(laser_capture.index.max()) + 1, np.nan)
        grid[laser_capture.index] = metres
        # Laser time 0 is its first value, Arduino time runs from the board's reset: the
        # offset is near the difference between the captures' starts (or the user's).
        start_after_laser = 0.0 if offset_s is None else offset_s
        centre = start_after_laser - float(angle_time[0])
        span = max_offset_s if offset_s is None else GIVEN_OFFSET_SPAN_S
        alignment = align(edge_t, edge_l, grid, laser_settings.rate_hz, span, centre,
                          arduino_end=float(angle_time[-1]), relay=relay)
        report.notes["alignment"] = alignment.as_dict()
        report.notes["arduino_clock_ppm"] = alignment.arduino_clock_ppm
        report.notes["arduino_clock_stderr_ppm"] = alignment.rate_stderr_ppm
        angle_time = alignment.arduino_to_laser(angle_time)
    start = min(t[0] for t in (angle_time, laser_time) if t is not None)
    data = SessionData(metadata={"source": "legacy import"})
    if arduino_capture is not None:
        assert angle_time is not None
        angle_time = angle_time - start
        data.angle = _angle(arduino_capture, angle_time, report)
        if waveform is not None:
            times, levels, info = align_waveform(waveform, angle_time,
                                                 arduino_capture.switching)
            data.switching = exact_switching(times, levels)
            data.metadata["switching_edges"] = "exact"
            report.notes["waveform"] = info
        else:
            data.switching = SwitchingStream(angle_time.copy(),
                                             arduino_capture.switching.astype(np.uint8))
    if laser_capture is not None:
        assert laser_time is not None
        data.displacement = _displacement(laser_capture, laser_settings, laser_time - start,
                                          report)
    if waveform is not None:
        data.metadata["waveform_point_rate_hz"] = repr(waveform.point_rate)
    data.metadata.update(report.metadata())
    return data, report, alignment
