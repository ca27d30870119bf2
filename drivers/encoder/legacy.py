"""The thesis sketch's line stream (`legacy-a7`, thesis table A.7), decoded exactly.

What the sketch prints, once per loop pass (about 370 per second says the thesis; 320 on
simavr), on an ATmega328 where `int`
is 16 bits:

    Serial.print(mins()); " "; Serial.print(secs()); " "; Serial.print(tim()); " ";
    Serial.print(dataOut); ""; " "; Serial.println(val); Serial.print(" ");

so the stream is `M S T C V\\r\\n M S T C V\\r\\n ...`: every line after the first starts with
the stray space of the pass before. The time fields come from the sketch's helpers:

- `seconds()`: `int s = 2*3600 + 0*60 + 0; s = s + millis()/1000;` is 16-bit, so it wraps to
  negative after 25568 s (7.1 h) and repeats every 65536 s;
- `secs()` = `seconds() % 60`, `mins()` = `seconds() / 60 % 60` (C division: negative when `s`
  is), each calling `millis()` again;
- `tim()`: `int tix = millis(); tix = abs(tix % 1000);` keeps only the low 16 bits of
  `millis()`, so it equals `millis() % 1000` only until 32.768 s and then drifts from it.

`mins()`, `secs()` and `tim()` read the clock at slightly different times (in that order), so at
a second or minute boundary a line can mix the old and the new second; the decoder allows that
within `glitch_ms` after the boundary.

Decoding: a line counts only when it is exactly ` M S T C V\\r` between two line feeds (the
stream's first line may lack the leading space), with no leading zeros, every field in range,
and a clock that moves forward by at most `max_step_ms` from the previous good line; the time
is the `millis()` value behind `tim()`, reconstructed in full (unwrapped). `millis()` is the
Arduino core's count of 1.024 ms Timer0 overflows with the missing milliseconds added in whole
steps, so it skips one value in about 42 and pins the board's time to within 1.024 ms; the
decoder uses both. A first line that fails, or that the next line contradicts, is the tail of
a line the port opened in: its bytes are the preamble, not a line.

Around each 32.768 s turn of the 16-bit `tix`, millis() = B - d and B + d print the same line;
millis() never returns B - 1, and the neighbours decide the rest (a line the bytes leave
undecided is dropped, and counted). After a bad line both of its neighbours are dropped too:
garbage or a cut can splice two lines into one that still looks well formed. A splice of
pieces of two lines takes the place of at least two, so the lines around it are more than two
line periods apart; the decoder learns the period (a least-squares fit over the last seconds)
and drops a line off that pace with the line after it. `dropped` counts the lines lost: the
rejected ones, and those missing without a trace between two samples, from the board time
between them in line periods. After `resync_lines` consecutive lines that agree with each
other but not with the old clock (a board reset, a long outage) the decoder re-anchors on them.

Limits, said plainly: the format has no checksum. A flipped digit or bytes lost inside one line
can produce a well-formed, plausible line, and no decoder can tell. The count of lines lost in
a gap assumes a steady pace: the sketch's own pace changes a little with the number of digits
it prints (a few percent, on simavr), so a gap of tens of lines can be miscounted by one or
two. The board's `millis()` wrap after 49.7 days is not handled (an Uno resets whenever the
port is opened). At start the hour is unknown: the decoder takes the earliest uptime that fits,
which is right when the board was reset less than an hour before its first line.
"""

from __future__ import annotations

import numba
import numpy as np

from drivers.encoder.samples import EncoderSamples

PROTOCOL = "legacy-a7"
COUNTS_PER_REV = 1024  # the sketch clocks 10 of the AEAT-6012's 12 bits
A3_FULL_SCALE = 1023
SKETCH_START_SECONDS = 2 * 3600  # initialHours = 02 in the sketch
SKETCH_LINE_PERIOD_US = 2703  # about 370 loop passes per second (thesis 3.4)

# Parser phases within a line. The first line of a stream may lack the stray space (a board that
# has just started prints none before its first line).
_FIRST_LEAD, _LEAD, _FIELD_START, _AFTER_MINUS, _DIGITS, _ZERO, _CR, _BAD = range(8)

# Decoder state (one int64 array, so the compiled kernel keeps it between calls).
(
    _PHASE,
    _FIELD,
    _VALUE,
    _NEGATIVE,
    _DIGIT_COUNT,
    _F0,
    _F1,
    _F2,
    _F3,
    _F4,
    _LINE_NO,
    _ANCHORED,
    _TENTATIVE,
    _LAST_MS,
    _CLOCK_BEFORE_MS,
    _PENDING,
    _P_MS,
    _P_ALT_MS,
    _PREV_MS,
    _P_COUNT,
    _P_A3,
    _P_LINE,
    _P_END,
    _P_QUARANTINED,
    _PREV_BAD,
    _STREAK_RESET,
    _STREAK_RESET_MS,
    _STREAK_GAP,
    _STREAK_GAP_MS,
    _OFFSET_MS,
    _LAST_OUT_MS,
    _LAST_OUT_US,
    _LAST_OUT_LINE,
    _DROPPED,
    _DROPPED_SINCE_OUT,
    _PERIOD_NS,
    _PACE_PHASE_US,
    _LOCAL_PERIOD_US,
    _PREAMBLE,
    _POSITION,
    _RESYNCS,
    _STATE_SIZE,
) = range(42)

# Kernel parameters.
(
    _MAX_STEP_MS,
    _RESYNC_LINES,
    _MAX_COUNT,
    _GLITCH_MS,
    _START_SECONDS,
    _UPTIME_HINT_MS,
    _SKIPS,
    _PARAM_SIZE,
) = range(8)

_HOUR_PATTERN_SECONDS = 65536  # the printed (mins, secs) pattern repeats with the 16-bit wrap
_NO_LIMIT = np.int64(1) << 62
# The line period is a least-squares fit of board time against line periods over the samples
# handed out, fading over about _PACE_MEMORY_LINES of them (so it follows the board over a few
# seconds), started as if _PERIOD_PRIOR_LINES samples had come at the configured period.
_PERIOD_PRIOR_LINES = 16
_PACE_MEMORY_LINES = 4096
# The fit's sums (weight, Σk, Σt, Σk², Σkt), with k in periods and t in µs relative to the
# last sample handed out.
_FIT_N, _FIT_K, _FIT_T, _FIT_KK, _FIT_KT, _FIT_SIZE = range(6)
# Line times are smoothed over about this many adjacent lines into the phase of the pace, and
# their steps over this many into the local period (which follows the sketch's pace as the
# number of digits it prints changes).
_PACE_PHASE_SMOOTHING = 4
_LOCAL_PERIOD_SMOOTHING = 16
# Of two millis() that print the same line, one is taken only if it lies this much nearer the
# time its neighbours imply [µs]; else the line is dropped (the bytes cannot tell).
_CANDIDATE_MARGIN_US = 1000


@numba.njit(cache=True)
def _int16(value: int) -> int:
    value &= 0xFFFF
    return value - 65536 if value >= 32768 else value


@numba.njit(cache=True)
def _c_rem(a: int, b: int) -> int:
    """C's `%` for b > 0: the remainder takes the sign of `a`."""
    r = abs(a) % b
    return -r if a < 0 else r


@numba.njit(cache=True)
def _c_div(a: int, b: int) -> int:
    """C's `/` for b > 0: truncation toward zero."""
    q = abs(a) // b
    return -q if a < 0 else q


@numba.njit(cache=True)
def _sketch_mins(whole_seconds: int, start_seconds: int) -> int:
    s = _int16(start_seconds + whole_seconds)
    return _c_rem(_c_div(s, 60), 60)


@numba.njit(cache=True)
def _sketch_secs(whole_seconds: int, start_seconds: int) -> int:
    return _c_rem(_int16(start_seconds + whole_seconds), 60)


@numba.njit(cache=True)
def _sketch_tim(millis: int) -> int:
    return abs(_c_rem(_int16(millis), 1000))


@numba.njit(cache=True)
def _timer0_overflows(millis: int) -> int:
    """The Timer0 overflows behind `millis`: the Arduino core (16 MHz) counts overflows of
    1.024 ms and adds the missing 3/125 ms per overflow in whole steps, so millis() =
    ov + ⌊3·ov/125⌋ (and skips one value about every 42 ms)."""
    overflows = 125 * millis // 128
    while overflows + 3 * overflows // 125 > millis:
        overflows -= 1
    while overflows + 1 + 3 * (overflows + 1) // 125 <= millis:
        overflows += 1
    return overflows


@numba.njit(cache=True)
def _is_millis(value: int, skips: int) -> bool:
    """Whether millis() ever returns `value` (on an Uno one value in about 42 never comes;
    a board whose millis() counts every millisecond returns all)."""
    if skips == 0:
        return True
    overflows = _timer0_overflows(value)
    return overflows + 3 * overflows // 125 == value


@numba.njit(cache=True)
def _board_us(millis: int, skips: int) -> int:
    """When the board's clock showed `millis`, to within one Timer0 overflow (1.024 ms) on an
    Uno: from millis() alone it would be off by 0..2 ms, most of a line period [µs]. On a
    board that counts every millisecond, the start of that millisecond."""
    if skips == 0:
        return 1000 * millis
    return 1024 * _timer0_overflows(millis)


@numba.njit(cache=True)
def _millis_in_second(second: int, tim: int, floor: int, skips: int) -> int:
    """Smallest millis() in [1000·second, 1000·second + 999], at least `floor`, for which the
    sketch prints `tim`; -1 if none. tim = |int16(m) % 1000| fixes m modulo 1000 on each side
    of a 32768 boundary, so there are at most four candidates, less those millis() skips
    (at each 32.768 s turn it skips the value just before it, one of the mirror images)."""
    base = 1000 * second
    best = -1
    first_block = base // 65536
    for block in range(first_block, first_block + 2):
        for residue in ((tim + 65536 * block) % 1000, (65536 * block - tim) % 1000):
            m = base + (residue - base) % 1000
            fits = m >= floor and _sketch_tim(m) == tim and _is_millis(m, skips)
            if fits and (best < 0 or m < best):
                best = m
    return best


@numba.njit(cache=True)
def _match_time(
    first_second: int,
    last_second: int,
    mins: int,
    secs: int,
    tim: int,
    floor: int,
    ceiling: int,
    params: np.ndarray,
) -> int:
    """Earliest millis() in [floor, ceiling], with its whole second in [first_second,
    last_second], that makes the sketch print (mins, secs, tim); -1 if none."""
    start = params[_START_SECONDS]
    for k in range(max(first_second, 0), last_second + 1):
        same = _sketch_mins(k, start) == mins and _sketch_secs(k, start) == secs
        straddled = (
            k >= 1
            and _sketch_mins(k - 1, start) == mins
            and (_sketch_secs(k, start) == secs or _sketch_secs(k - 1, start) == secs)
        )
        if not (same or straddled):
            continue
        m = _millis_in_second(k, tim, floor, params[_SKIPS])
        if m < 0 or m > ceiling:
            continue
        if same or m - 1000 * k < params[_GLITCH_MS]:
            return m
        # A straddle is only possible just after the boundary; try the next second.
    return -1


@numba.njit(cache=True)
def _extend_streak(
    state: np.ndarray,
    params: np.ndarray,
    count_at: int,
    ms_at: int,
    fresh_floor: int,
    mins: int,
    secs: int,
    tim: int,
) -> bool:
    """Grow one reading of a run of off-clock lines: continue it if this line follows the
    last within `max_step_ms`, else restart it at the earliest fit from `fresh_floor`.
    True when the run is long enough to re-anchor on."""
    max_step = params[_MAX_STEP_MS]
    m = -1
    if state[count_at] > 0:
        ref = state[ms_at]
        m = _match_time(
            ref // 1000, (ref + max_step) // 1000, mins, secs, tim, ref + 1, ref + max_step, params
        )
    if m >= 0:
        state[count_at] += 1
    else:
        m = _match_time(
            fresh_floor // 1000,
            fresh_floor // 1000 + _HOUR_PATTERN_SECONDS,
            mins,
            secs,
            tim,
            fresh_floor,
            _NO_LIMIT,
            params,
        )
        state[count_at] = 1 if m >= 0 else 0
    state[ms_at] = m
    return state[count_at] >= params[_RESYNC_LINES]


@numba.njit(cache=True)
def _resync_streak(state: np.ndarray, params: np.ndarray, mins: int, secs: int, tim: int) -> None:
    """A well-formed line off the clock: a splice, or the board restarted, or bytes were lost
    for longer than `max_step_ms`. Lines that agree with each other under one of the last two
    readings (a board restarted at uptime 0, or a clock that ran on) re-anchor the clock after
    `resync_lines` of them. A clock that ran on keeps device time (and the gap is counted in
    lines); after a restart device time continues from the last sample handed out, since the
    decoder cannot know how long the board was away (the host clock does)."""
    anchor = -1
    if _extend_streak(
        state, params, _STREAK_RESET, _STREAK_RESET_MS, params[_UPTIME_HINT_MS], mins, secs, tim
    ):
        anchor = state[_STREAK_RESET_MS]
    if (
        _extend_streak(state, params, _STREAK_GAP, _STREAK_GAP_MS, state[_LAST_MS], mins, secs, tim)
        and anchor < 0
    ):
        anchor = state[_STREAK_GAP_MS]
    if anchor >= 0:
        if anchor + state[_OFFSET_MS] <= state[_LAST_OUT_MS]:
            state[_LAST_OUT_LINE] = -1  # the clock went back: the gap is not in the stream
        state[_LAST_MS] = anchor
        state[_OFFSET_MS] = max(state[_OFFSET_MS], state[_LAST_OUT_MS] + 1 - anchor)
        state[_STREAK_RESET] = 0
        state[_STREAK_GAP] = 0
        state[_RESYNCS] += 1


@numba.njit(cache=True)
def _count_dropped(state: np.ndarray, lines: int) -> None:
    state[_DROPPED] += lines
    state[_DROPPED_SINCE_OUT] += lines


@numba.njit(cache=True)
def _discard_pending(state: np.ndarray) -> None:
    """Forget the line waiting to be handed out: the stream's first line counts as preamble
    bytes (the port opened inside it), a later one as dropped."""
    if state[_PENDING] == 0:
        return
    state[_PENDING] = 0
    if state[_P_LINE] == 0:
        state[_PREAMBLE] = state[_P_END]
    else:
        _count_dropped(state, 1)


@numba.njit(cache=True)
def _line_time(state: np.ndarray, params: np.ndarray) -> tuple[int, int]:
    """The millis() behind the line just parsed, and a second candidate when the line is
    ambiguous; (-1, -1) when the line is out of range or off the clock."""
    mins, secs, tim = state[_F0], state[_F1], state[_F2]
    count, a3 = state[_F3], state[_F4]
    in_range = (
        -59 <= mins <= 59
        and -59 <= secs <= 59
        and 0 <= tim <= 999
        and 0 <= count <= params[_MAX_COUNT]
        and 0 <= a3 <= A3_FULL_SCALE
    )
    if not in_range:
        return -1, -1
    m = -1
    ceiling = _NO_LIMIT
    if state[_ANCHORED] == 1:
        last = state[_LAST_MS]
        # The line before may really have been its later candidate. Two loop passes never
        # read the same millis(), so the clock must move on.
        ceiling = max(last, state[_P_ALT_MS]) + params[_MAX_STEP_MS]
        m = _match_time(last // 1000, ceiling // 1000, mins, secs, tim, last + 1, ceiling, params)
        if state[_PENDING] == 1 and state[_TENTATIVE] == 0:
            # Maybe the line before jumped ahead of the clock (a splice of pieces of two lines)
            # and this one did not: then that one goes, and this one follows the clock. Near a
            # 16-bit turn of tix this line may also fit after the jump (at the mirror image of
            # its time): the reading that leaves fewer lines missing wins.
            before = state[_CLOCK_BEFORE_MS]
            pending_jumped = _periods(state, 1000 * (state[_P_MS] - before)) > 2
            if m < 0 or pending_jumped:
                before_ceiling = min(before + params[_MAX_STEP_MS], state[_P_MS] - 1)
                m_before = _match_time(
                    before // 1000,
                    before_ceiling // 1000,
                    mins,
                    secs,
                    tim,
                    before + 1,
                    before_ceiling,
                    params,
                )
                # Lines missing: one period is the step after a good line, two after a splice
                # (it took one line's place).
                if m_before >= 0 and (
                    m < 0
                    or _periods(state, 1000 * (m_before - before)) - 2
                    < _periods(state, 1000 * (m - last)) - 1
                ):
                    _discard_pending(state)
                    state[_LAST_MS] = before
                    state[_PREV_MS] = -1
                    state[_PREV_BAD] = 1
                    m = m_before
                    ceiling = before_ceiling
        if m < 0:
            if state[_TENTATIVE] == 0:
                _resync_streak(state, params, mins, secs, tim)
                return -1, -1
            # The clock rests on one line only, and this one contradicts it: most likely that
            # line was the tail of one the port opened in. Start the clock afresh here.
            _discard_pending(state)
            state[_ANCHORED] = 0
            ceiling = _NO_LIMIT
    fresh = m < 0
    if fresh:
        floor = params[_UPTIME_HINT_MS]
        last_second = floor // 1000 + _HOUR_PATTERN_SECONDS
        m = _match_time(floor // 1000, last_second, mins, secs, tim, floor, _NO_LIMIT, params)
        if m < 0:
            return -1, -1
    state[_ANCHORED] = 1
    state[_TENTATIVE] = 1 if fresh else 0
    state[_CLOCK_BEFORE_MS] = state[_LAST_MS]
    state[_LAST_MS] = m
    state[_STREAK_RESET] = 0
    state[_STREAK_GAP] = 0
    # Around each 32.768 s turn of the 16-bit `tix`, two millis() values of one second print
    # the same `tim` (and just after a second boundary the fields may straddle it); the next
    # line decides between the candidates.
    alt = _match_time(
        m // 1000, m // 1000 + 1, mins, secs, tim, m + 1, min(ceiling, m + 2000), params
    )
    return m, alt


@numba.njit(cache=True)
def _periods(state: np.ndarray, span_us: int) -> int:
    """`span_us` of board time in line periods, rounded."""
    period_ns = state[_PERIOD_NS]
    return (2000 * span_us + period_ns) // (2 * period_ns)


@numba.njit(cache=True)
def _start_pace_fit(fit: np.ndarray, period_ns: int) -> None:
    """The fit as if _PERIOD_PRIOR_LINES samples had come `period_ns` apart before this one."""
    fit[:] = 0.0
    for k in range(-_PERIOD_PRIOR_LINES, 1):
        t_us = k * period_ns / 1000
        fit[_FIT_N] += 1.0
        fit[_FIT_K] += k
        fit[_FIT_T] += t_us
        fit[_FIT_KK] += k * k
        fit[_FIT_KT] += k * t_us


@numba.njit(cache=True)
def _add_to_pace_fit(fit: np.ndarray, periods: int, gap_us: int) -> int:
    """Add a sample `periods` line periods and `gap_us` after the last one (the new origin);
    returns the fitted period [ns]."""
    n, sk, st = fit[_FIT_N], fit[_FIT_K], fit[_FIT_T]
    fade = 1.0 - 1.0 / _PACE_MEMORY_LINES
    fit[_FIT_KK] = fade * (fit[_FIT_KK] - 2 * periods * sk + periods * periods * n)
    fit[_FIT_KT] = fade * (fit[_FIT_KT] - gap_us * sk - periods * st + periods * gap_us * n)
    fit[_FIT_K] = fade * (sk - periods * n)
    fit[_FIT_T] = fade * (st - gap_us * n)
    fit[_FIT_N] = fade * n + 1.0
    n, sk, st, skk, skt = fit[_FIT_N], fit[_FIT_K], fit[_FIT_T], fit[_FIT_KK], fit[_FIT_KT]
    return round(1000 * (n * skt - sk * st) / (n * skk - sk * sk))


@numba.njit(cache=True)
def _count_gap(
    state: np.ndarray, fit: np.ndarray, millis: int, next_ms: int, line: int, skips: int
) -> None:
    """Before handing out the sample of `line` at `millis` (the board's own clock), the line
    after it being at `next_ms`: count the lines lost since the last sample from the board
    time between them, where the rejected lines seen undercount them (a run of lost bytes
    takes whole lines with it, line feeds and all), and refit the line pace. Each side of a
    gap is timed by the lines next to it (a phase of the pace), not by one line alone: one
    line's Timer0 overflow leaves its time uncertain by 1.024 ms, most of half a period."""
    period_us = state[_LOCAL_PERIOD_US]
    half = 512 if skips else 500
    board_us = _board_us(millis, skips) + half  # the middle of its overflow
    after_us = (board_us + _board_us(next_ms, skips) + half - period_us) // 2
    if state[_LAST_OUT_LINE] >= 0:
        # Adjacent lines are a period apart but for a line lost without a trace: measured from
        # the last line itself, that holds however far off the period still is.
        if line == state[_LAST_OUT_LINE] + 1:
            periods = max(_periods(state, board_us - state[_LAST_OUT_US]), 1)
        else:
            periods = max(_periods(state, after_us - state[_PACE_PHASE_US]), 1)
        if periods - 1 > state[_DROPPED_SINCE_OUT]:
            state[_DROPPED] += periods - 1 - state[_DROPPED_SINCE_OUT]
        predicted_us = state[_PACE_PHASE_US] + period_us
        if periods == 1:
            state[_PACE_PHASE_US] = (
                predicted_us + (board_us - predicted_us) // _PACE_PHASE_SMOOTHING
            )
            step_us = board_us - state[_LAST_OUT_US]
            state[_LOCAL_PERIOD_US] += (step_us - period_us) // _LOCAL_PERIOD_SMOOTHING
        else:
            state[_PACE_PHASE_US] = (
                after_us  # across a gap the pace may have wandered: start afresh
            )
        state[_PERIOD_NS] = _add_to_pace_fit(fit, periods, board_us - state[_LAST_OUT_US])
    else:
        _start_pace_fit(fit, state[_PERIOD_NS])
        state[_PACE_PHASE_US] = after_us
        state[_LOCAL_PERIOD_US] = state[_PERIOD_NS] // 1000
    state[_DROPPED_SINCE_OUT] = 0
    state[_LAST_OUT_US] = board_us
    state[_LAST_OUT_LINE] = line


@numba.njit(cache=True)
def _hand_out_pending(
    state: np.ndarray, fit: np.ndarray, m: int, m_alt: int, out: np.ndarray, n: int, skips: int
) -> int:
    """The line after the pending one is good (at `m`, or maybe `m_alt`): hand the pending
    line out unless it came after a bad line, its time stays ambiguous, or it is off the line
    pace. Returns the new output count."""
    pending_ms = state[_P_MS]
    other = state[_P_ALT_MS]
    prev_ms = state[_PREV_MS]
    if 0 <= other < m:
        # Lines come at a steady pace: the time the neighbours imply is their midpoint, or one
        # line period before the next line when the one before is unknown.
        if prev_ms >= 0:
            twice_expected_us = _board_us(prev_ms, skips) + _board_us(m, skips)
        else:
            twice_expected_us = 2 * _board_us(m, skips) - state[_PERIOD_NS] // 500
        first_off = abs(2 * _board_us(pending_ms, skips) - twice_expected_us)
        other_off = abs(2 * _board_us(other, skips) - twice_expected_us)
        if abs(first_off - other_off) < 2 * _CANDIDATE_MARGIN_US:
            # The bytes cannot tell (neighbours mirror-symmetric about a 16-bit turn). Without
            # this line's time the next one cannot be checked against the pace: drop it too.
            _count_dropped(state, 1)
            state[_PREV_MS] = -1
            state[_PREV_BAD] = 1
            return n
        if other_off < first_off:
            pending_ms = other
    state[_PREV_MS] = pending_ms
    if state[_P_QUARANTINED] == 1:
        _count_dropped(state, 1)
        return n
    # Lines missing between good lines without a trace (no line feed left of them) mean bytes
    # were lost across line ends, and the line that took their place may be a splice of two
    # well-formed pieces: then this line's neighbours are more than two periods apart (or,
    # with the one before unknown, the next is more than one period on). Drop it, and the
    # next line as well, which may be the splice instead.
    before_ms, periods = (prev_ms, 2) if prev_ms >= 0 else (pending_ms, 1)
    next_ms = m
    before_us = _board_us(before_ms, skips)
    if _periods(state, _board_us(m, skips) - before_us) != periods:
        next_ms = m_alt  # the next line may itself be at its other candidate
    if next_ms < 0 or _periods(state, _board_us(next_ms, skips) - before_us) != periods:
        _count_dropped(state, 1)
        state[_PREV_BAD] = 1
        return n
    _count_gap(state, fit, pending_ms, next_ms, state[_P_LINE], skips)
    out[n, 0] = pending_ms + state[_OFFSET_MS]
    state[_LAST_OUT_MS] = out[n, 0]
    out[n, 1] = state[_P_COUNT]
    out[n, 2] = state[_P_A3]
    out[n, 3] = state[_P_LINE]
    out[n, 4] = state[_P_END]
    return n + 1


@numba.njit(cache=True)
def _end_of_line(
    state: np.ndarray, fit: np.ndarray, params: np.ndarray, end: int, out: np.ndarray, n: int
) -> int:
    """Classify the line that just ended at stream index `end`; hand out the line before it if
    both its neighbours are good. Returns the new output count."""
    line = state[_LINE_NO]
    state[_LINE_NO] += 1
    m, alt = (-1, -1)
    if state[_PHASE] == _CR:
        m, alt = _line_time(state, params)
    if m < 0:
        if line == 0:
            state[_PREAMBLE] = end  # the port opened inside this line: not a line of its own
            return n
        _count_dropped(state, 1)
        if state[_PENDING] == 1:
            _count_dropped(state, 1)
            state[_PENDING] = 0
        state[_PREV_BAD] = 1
        state[_PREV_MS] = -1
        return n
    if state[_PENDING] == 1:
        n = _hand_out_pending(state, fit, m, alt, out, n, params[_SKIPS])
    state[_PENDING] = 1
    state[_P_MS] = m
    state[_P_ALT_MS] = alt
    state[_P_COUNT] = state[_F3]
    state[_P_A3] = state[_F4]
    state[_P_LINE] = line
    state[_P_END] = end
    state[_P_QUARANTINED] = state[_PREV_BAD]
    state[_PREV_BAD] = 0
    return n


@numba.njit(cache=True)
def _store_field(state: np.ndarray) -> None:
    value = -state[_VALUE] if state[_NEGATIVE] == 1 else state[_VALUE]
    state[_F0 + state[_FIELD]] = value


@numba.njit(cache=True)
def _decode_lines(
    data: np.ndarray, state: np.ndarray, fit: np.ndarray, params: np.ndarray, out: np.ndarray
) -> int:
    """Run the line parser over `data`; good lines go to `out` rows (millis, count, a3, line,
    stream index of the line feed). Returns the number of rows written."""
    n = 0
    position = state[_POSITION]
    for i in range(data.shape[0]):
        c = data[i]
        if c == 10:  # '\n'
            n = _end_of_line(state, fit, params, position + i, out, n)
            state[_PHASE] = _LEAD
            state[_FIELD] = 0
            continue
        phase = state[_PHASE]
        if phase == _FIRST_LEAD:
            if c == 32:
                state[_PHASE] = _FIELD_START
                continue
            phase = _FIELD_START  # no stray space before a board's very first line
        is_digit = 48 <= c <= 57
        if phase == _LEAD:
            state[_PHASE] = _FIELD_START if c == 32 else _BAD
        elif phase == _FIELD_START:
            state[_NEGATIVE] = 0
            state[_VALUE] = 0
            state[_DIGIT_COUNT] = 1
            if c == 45 and state[_FIELD] <= 1:  # '-' only in mins and secs
                state[_NEGATIVE] = 1
                state[_PHASE] = _AFTER_MINUS
            elif c == 48:
                state[_PHASE] = _ZERO
            elif is_digit:
                state[_VALUE] = c - 48
                state[_PHASE] = _DIGITS
            else:
                state[_PHASE] = _BAD
        elif phase == _AFTER_MINUS:
            if 49 <= c <= 57:  # no "-0"
                state[_VALUE] = c - 48
                state[_PHASE] = _DIGITS
            else:
                state[_PHASE] = _BAD
        elif phase in (_DIGITS, _ZERO):
            if is_digit and phase == _DIGITS and state[_DIGIT_COUNT] < 4:
                state[_VALUE] = state[_VALUE] * 10 + (c - 48)
                state[_DIGIT_COUNT] += 1
            elif c == 32 and state[_FIELD] < 4:
                _store_field(state)
                state[_FIELD] += 1
                state[_PHASE] = _FIELD_START
            elif c == 13 and state[_FIELD] == 4:  # '\r'
                _store_field(state)
                state[_PHASE] = _CR
            else:
                state[_PHASE] = _BAD
        elif phase == _CR:
            state[_PHASE] = _BAD
    state[_POSITION] = position + data.shape[0]
    return n


@numba.njit(cache=True)
def _uno_never_prints(millis: np.ndarray) -> int:
    count = 0
    for value in millis:
        if not _is_millis(value, 1):
            count += 1
    return count


def millis_skip_test(millis: np.ndarray) -> tuple[int, float]:
    """Stamps decoded without assuming the Uno's skipping: (how many of them an Uno's millis()
    never returns, how many a board that counts every millisecond would show on average).
    An Uno shows none; the other kind about one stamp in 42."""
    values = np.asarray(millis, dtype=np.int64)
    return int(_uno_never_prints(values)), len(values) * 3 / 128


class LegacyLineDecoder:
    """Incremental decoder of the legacy line stream: feed it bytes as they come."""

    protocol = PROTOCOL
    counts_per_rev = COUNTS_PER_REV

    def __init__(
        self,
        max_step_ms: int = 2000,
        resync_lines: int = 3,
        glitch_ms: int = 3,
        switching_threshold: int = 512,
        uptime_hint_ms: int = 0,
        line_period_us: int = SKETCH_LINE_PERIOD_US,
        millis_skips: bool = True,
    ) -> None:
        self._params = np.zeros(_PARAM_SIZE, dtype=np.int64)
        self._params[_MAX_STEP_MS] = max_step_ms
        self._params[_RESYNC_LINES] = resync_lines
        self._params[_MAX_COUNT] = COUNTS_PER_REV - 1
        self._params[_GLITCH_MS] = glitch_ms
        self._params[_START_SECONDS] = SKETCH_START_SECONDS
        self._params[_UPTIME_HINT_MS] = uptime_hint_ms
        self._params[_SKIPS] = 1 if millis_skips else 0
        self._state = np.zeros(_STATE_SIZE, dtype=np.int64)
        self._state[_PHASE] = _FIRST_LEAD
        self._state[_PREV_MS] = -1
        self._state[_LAST_OUT_MS] = -1
        self._state[_LAST_OUT_LINE] = -1
        self._state[_PERIOD_NS] = 1000 * line_period_us
        self._state[_LOCAL_PERIOD_US] = line_period_us
        self._fit = np.zeros(_FIT_SIZE, dtype=np.float64)
        self._switching_threshold = switching_threshold

    def feed(self, data: bytes) -> EncoderSamples:
        """Decode `data`, the next bytes of the stream. A good line is handed out one line
        later, once the line after it shows it was not next to a bad one. `dropped` counts
        the lines lost in these bytes: rejected lines, and whole lines missing between two
        samples by the device time between them."""
        array = np.frombuffer(data, dtype=np.uint8)
        rows = np.empty((len(data) // 12 + 2, 5), dtype=np.int64)
        self._state[_DROPPED] = 0
        n = _decode_lines(array, self._state, self._fit, self._params, rows)
        rows = rows[:n]
        return EncoderSamples.from_rows(
            rows,
            seconds_per_tick=1e-3,
            switching=rows[:, 2] >= self._switching_threshold,
            dropped=int(self._state[_DROPPED]),
        )

    @property
    def lines_seen(self) -> int:
        """Lines ended so far, good or bad, the first (maybe partial) one included; the
        `sequence` of a good line is its index among them (0 for the first)."""
        return int(self._state[_LINE_NO])

    @property
    def resyncs(self) -> int:
        """Times the decoder re-anchored its clock on a run of lines that agreed."""
        return int(self._state[_RESYNCS])

    @property
    def preamble_bytes(self) -> int:
        """Bytes of a partial first line (the port opened inside it), not counted as a line."""
        return int(self._state[_PREAMBLE])

    @property
    def line_period_s(self) -> float:
        """The sketch's loop period as learned from adjacent good lines [s, board clock]."""
        return float(self._state[_PERIOD_NS] * 1e-9)


def sketch_line(
    count: int,
    a3: int,
    millis_mins: int,
    millis_secs: int | None = None,
    millis_tim: int | None = None,
) -> bytes:
    """The bytes one loop pass of the sketch prints, including the stray space that ends it
    (the reference encoder, for tests and twins). The three helpers read `millis()` at
    `millis_mins` <= `millis_secs` <= `millis_tim` (all equal by default)."""
    millis_secs = millis_mins if millis_secs is None else millis_secs
    millis_tim = millis_secs if millis_tim is None else millis_tim
    mins = _sketch_mins(millis_mins // 1000, SKETCH_START_SECONDS)
    secs = _sketch_secs(millis_secs // 1000, SKETCH_START_SECONDS)
    tim = _sketch_tim(millis_tim)
    return f"{mins} {secs} {tim} {count} {a3}\r\n ".encode("ascii")
