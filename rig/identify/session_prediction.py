"""The model's prediction of a recorded session: the simulation that starts from the state
measured in the recording, driven by the recording's own waveform in the phase it played, so
that what it predicts can be set beside what was measured over the same stretch."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from rig.identify.initial import local_state
from rig.identify.measured import angle_signal, displacement_signal, lattice_edges
from rig.model import RigModel
from rig.recording.layout import MAINS_PHASE_KEY
from rig.session_data import SessionData
from rig.waveforms import SwitchingWaveform

STATE_SPAN_S = 0.03  # half-width of the local fits that give θ, θ̇, y, ẏ at the start [s]


@dataclass(frozen=True)
class SessionPrediction:
    """Where and how to simulate a session: from `start_s` (session time) for `duration_s`,
    from `initial` (y [m], ẏ [m/s], θ [rad], θ̇ [rad/s], i [A]), with `switching` playing
    from its point 0 at `start_s`."""

    start_s: float
    duration_s: float
    initial: np.ndarray
    switching: SwitchingWaveform
    measured_turns: float  # net turns the encoder saw over the same stretch
    output_on_s: float  # when the waveform started playing, from the relay signal's edges
    mains_phase_at_on_rad: float | None  # the mains phase then, where the recording knows it

    def model(self, model: RigModel) -> RigModel:
        """`model` with its supply in the phase it had at the prediction's start (where the
        recording says; the fate of a flick can turn on it), else as it is."""
        if self.mains_phase_at_on_rad is None:
            return model
        omega = 2 * math.pi * model.values["supply.frequency"]
        phase = self.mains_phase_at_on_rad + omega * (self.start_s - self.output_on_s)
        return model.with_values({"supply.phase": math.remainder(phase, 2 * math.pi)})


def _event_time(session: SessionData, kind: str) -> float | None:
    times = [event.time for event in session.events if event.kind == kind]
    return min(times) if times else None


def predict_session(
    session: SessionData, waveform: SwitchingWaveform, after_on_s: float = 0.0
) -> SessionPrediction:
    """The prediction of `session` from the first moment `after_on_s` after output-on at
    which the waveform switches off (then the solenoid's current is 0, which nothing
    measures); the waveform's phase is taken from the recorded relay signal's first rise
    after output-on, and the prediction runs until output-off."""
    on = _event_time(session, "output_on")
    if on is None:
        raise ValueError("the session has no output_on event: nothing was driven to predict")
    angle = angle_signal(session)
    off = _event_time(session, "output_off")
    end = min(off if off is not None else math.inf, float(angle.time[-1]))
    levels, rate = np.asarray(waveform.levels), waveform.point_rate
    zero = on
    if session.switching is not None and len(session.switching.time) > 2:
        # The relay signal's first rise after the command, on the lattice of the generator's
        # points fitted to all its edges: far finer than the signal's sampling.
        times, edges, _, _ = lattice_edges(session.switching.time, session.switching.level, rate)
        rises = times[1:][(edges[1:] == 1) & (times[1:] >= on)]
        if len(rises):
            zero = float(rises[0])
    n = len(levels)
    falls = np.flatnonzero((levels == 0) & (np.roll(levels, 1) == 1))
    if not len(falls):
        raise ValueError("the waveform never switches off: no start with the current at 0")
    first = math.ceil((on + after_on_s - zero) * rate)
    cycle, within = divmod(first, n)
    later = falls[falls >= within]
    k = cycle * n + int(later[0] if len(later) else falls[0] + n)
    start = zero + k / rate
    if start + 1.0 > end:
        raise ValueError(f"the session's driven stretch ends at {end:.1f} s, before a "
                         f"prediction from {start:.1f} s could show anything")
    theta, theta_dot = local_state(angle, start, STATE_SPAN_S, 0.0)
    y = y_dot = 0.0
    if session.displacement is not None and np.isfinite(session.displacement.displacement).any():
        laser = displacement_signal(session, 1000.0)
        good = np.isfinite(laser.value)  # out of range: no reading
        laser = replace(laser, time=laser.time[good], value=laser.value[good])
        y, y_dot = local_state(laser, start, STATE_SPAN_S, 0.0)
    rolled = SwitchingWaveform(np.roll(levels, -(k % n)), rate, label=waveform.label)
    measured = np.interp([start, end], angle.time, angle.value)
    return SessionPrediction(
        start_s=start,
        duration_s=end - start,
        initial=np.array([y, y_dot, theta, theta_dot, 0.0]),
        switching=rolled,
        measured_turns=float((measured[1] - measured[0]) / (2 * math.pi)),
        output_on_s=zero,
        mains_phase_at_on_rad=(float(session.metadata[MAINS_PHASE_KEY])
                               if MAINS_PHASE_KEY in session.metadata else None),
    )
