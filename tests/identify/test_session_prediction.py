"""The model's prediction of a recorded session: from the state measured after a flick, with
the session's waveform in the phase it played and the mains in its phase, it follows what
happened. The session is made by the simulator with a flick the prediction is not told
about, and measured as an encoder and a laser would (quantised, noisy, at their rates)."""

from __future__ import annotations

import math

import numpy as np

from rig.config.rig import RigConfig
from rig.identify.session_prediction import predict_session
from rig.model import RigModel, Simulation, simulate
from rig.recording.layout import MAINS_PHASE_KEY
from rig.session_data import AngleStream, DisplacementStream, Event, SessionData, SwitchingStream
from rig.waveforms import square

ON_S, FLICK_AFTER_ON_S, FLICK = 0.7, 0.6, 30.0  # output-on [session s], the flick [s, rad/s]
DURATION_S = 5.0  # driven
MAINS_PHASE = 2.1  # at output-on [rad]


def _truth(model: RigModel) -> tuple[np.ndarray, np.ndarray]:
    """(t, states) from output-on: the waveform from its point 0, the flick, at 5 kHz."""
    wave = square(4.0, points_per_period=6)
    simulation = Simulation(model, initial=model.rest_state())
    edges, levels = wave.edges(DURATION_S)
    changes = sorted([(float(t), 0, float(v)) for t, v in zip(edges, levels, strict=True)]
                     + [(FLICK_AFTER_ON_S, 1, FLICK)])
    grid = np.arange(0.0, DURATION_S, 1 / 5000)
    parts = []
    for at, kick, value in changes:
        if at > simulation.time:
            parts.append(simulation.advance(at, grid[(grid > simulation.time) & (grid <= at)]))
        if kick:
            simulation.kick(value)
        else:
            simulation.set_relay(value > 0)
    parts.append(simulation.advance(DURATION_S, grid[grid > simulation.time]))
    return grid[1:], np.concatenate(parts)  # from the first step on


def _measured(t: np.ndarray, states: np.ndarray, level: np.ndarray) -> SessionData:
    """As recorded from half a second before output-on (at rest, relay off)."""
    rng = np.random.default_rng(7)
    lead = np.arange(-2500, 0) / 5000
    t = np.concatenate((lead, t))
    states = np.concatenate((np.repeat(states[:1], len(lead), axis=0), states))
    level = np.concatenate((np.zeros(len(lead)), level))
    session_t = t + ON_S
    encoder = np.cumsum(rng.integers(12, 16, len(t) // 12))  # about 370 Hz, jittered; 12 bits
    encoder = encoder[encoder < len(t)]
    counts = np.floor(states[encoder, 2] / (2 * np.pi) * 4096).astype(np.int64)
    angle = (counts + 0.5) * 2 * np.pi / 4096
    laser = slice(None, None, 2)  # 2.5 kHz, 1 µm noise
    y = states[laser, 0] + rng.normal(0, 1e-6, len(session_t[laser]))
    return SessionData(
        angle=AngleStream(session_t[encoder], session_t[encoder], counts % 4096, angle, 4096),
        switching=SwitchingStream(session_t[encoder], level[encoder].astype(np.uint8)),
        displacement=DisplacementStream(session_t[laser], session_t[laser],
                                        np.zeros(len(y), np.int64), y,
                                        np.zeros(len(y), np.int64)),
        events=[Event(ON_S - 0.004, "output_on"), Event(ON_S + DURATION_S, "output_off")],
        metadata={MAINS_PHASE_KEY: repr(MAINS_PHASE)},
    )


def test_the_prediction_follows_the_session_it_predicts() -> None:
    base = RigModel.from_config(RigConfig())
    driven = base.with_values({"supply.phase": MAINS_PHASE})  # the mains phase at t=0=on
    t, states = _truth(driven)
    wave = square(4.0, points_per_period=6)
    session = _measured(t, states, np.asarray(wave.level_at(t)))

    plan = predict_session(session, wave, after_on_s=FLICK_AFTER_ON_S + 0.4)
    assert abs(plan.output_on_s - ON_S) < 2e-4  # from the relay edges' lattice (370 Hz)
    assert plan.start_s >= ON_S + FLICK_AFTER_ON_S + 0.4
    true_start = np.array([np.interp(plan.start_s - ON_S, t, states[:, j]) for j in range(5)])
    assert abs(plan.initial[3] - true_start[3]) < 0.02 * abs(true_start[3])  # θ̇
    assert abs(plan.initial[2] - true_start[2]) < 3e-3  # θ
    assert abs(plan.initial[0] - true_start[0]) < 2e-5  # y [m]

    horizon = 1.5
    predicted = simulate(plan.model(base), plan.switching, horizon, sample_rate=5000,
                         initial=plan.initial)
    truth = np.interp(plan.start_s - ON_S + predicted.t, t, states[:, 2])
    assert (truth[-1] - truth[0]) / (2 * np.pi) > 1.0  # it rotates: a prediction that can miss
    # Within a quarter radian over 1.5 s of turning (about 40 rad): the state it starts from
    # is measured, not known.
    assert np.abs(predicted.theta - truth).max() < 0.25
    assert plan.model(base).values["supply.phase"] == math.remainder(
        MAINS_PHASE + 2 * math.pi * base.values["supply.frequency"] * (plan.start_s
                                                                       - plan.output_on_s),
        2 * math.pi)
    assert math.isclose(plan.measured_turns, (np.interp(ON_S + DURATION_S - 1 / 1000, t + ON_S,
                        states[:, 2]) - true_start[2]) / (2 * np.pi), abs_tol=0.01)

