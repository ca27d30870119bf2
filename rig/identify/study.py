"""Everything an identification works on, built once from the sessions: the prepared runs,
their windows (fit and held-out), the evaluator, the starting point and the base parameter
set, and the superset model.

The models fitted are real models built through the term interface: the set-up's model, then
each kept effect applied. Screening needs the sensitivity to every candidate at once, so it
works on the superset model: the current model with every candidate dynamics effect of the
library added at its null (where it contributes exactly nothing). The superset's terms are
fixed, so it is compiled once; screening a candidate only changes its values. Relay and
sensor candidates need no compile and are added as terms when tried."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rig.config.rig import RigConfig
from rig.identify.effects import LIBRARY, Effect, SignalRanges, effects_for, is_dynamics
from rig.identify.evaluation import OFFSET_COLUMN, STATE_OF_SIGNAL, Evaluator, Point
from rig.identify.experiments import Setup, make_setup, session_step
from rig.identify.fitting import (
    FreeParameter,
    ParameterVector,
    Problem,
    model_parameter,
    offset_parameter,
)
from rig.identify.initial import (
    local_state,
    plain_losses,
    rest_level,
    small_swing_omega,
    smoothed,
)
from rig.identify.measured import Run, prepare_run
from rig.identify.settings import IdentifySettings
from rig.identify.windows import (
    Window,
    WindowPlan,
    assign_holdout,
    make_windows,
    plan_windows,
    signal_within,
)
from rig.model import RigModel
from rig.session_data import SessionData


@dataclass
class Study:
    setup: Setup
    runs: list[Run]
    windows: list[Window]
    evaluator: Evaluator
    problem: Problem
    holdout: str
    ranges: SignalRanges
    candidates: tuple[Effect, ...]  # physical, in library order
    generic: tuple[Effect, ...]
    ties: dict[str, str]  # qualified tied parameter -> its source
    superset: RigModel  # every dynamics candidate at its null (values refreshed per use)
    plan: WindowPlan  # the stretches fitted, those left out, the window length

    @property
    def fit_windows(self) -> list[int]:
        return [k for k, w in enumerate(self.windows) if not w.heldout and not w.left_out]

    @property
    def heldout_windows(self) -> list[int]:
        return [k for k, w in enumerate(self.windows) if w.heldout and not w.left_out]

    def session_runs(self, heldout: bool = False) -> list[int]:
        """The sessions that have fit windows (or, `heldout`, those held out whole)."""
        fitted = {w.run for w in self.windows if not w.heldout}
        return [k for k in range(len(self.runs)) if (k in fitted) != heldout]

    def offset_parameters(self, heldout: bool = False) -> list[FreeParameter]:
        """The sensor offsets of the sessions that have fit windows (or, `heldout`, of the
        sessions held out whole: nuisance there, fitted with the held-out windows' states)."""
        return [offset_parameter(k, self.runs[k].name, signal,
                                 self.runs[k].signals[signal].floor * 10)
                for k in self.session_runs(heldout) for signal in self.setup.signals]

    def session_parameters(self, model: RigModel, heldout: bool = False
                           ) -> list[FreeParameter]:
        """Each session's own model values (`Setup.per_session`), for the same sessions as
        `offset_parameters`."""
        return [model_parameter(model, name, session=(k, self.runs[k].name),
                                step=session_step(name, self.runs[k].end))
                for k in self.session_runs(heldout) for name in self.setup.per_session]

    def nuisance_parameters(self, model: RigModel, heldout: bool = False
                            ) -> list[FreeParameter]:
        return [*self.session_parameters(model, heldout), *self.offset_parameters(heldout)]

    def superset_of(self, model: RigModel) -> RigModel:
        """The superset model with the values of `model` (which holds the set-up's terms,
        kept effects and perhaps relay or sensor terms the superset lacks)."""
        changed = {k: v for k, v in model.values.items()
                   if k in self.superset.values and self.superset.values[k] != v}
        superset = self.superset.with_values(changed) if changed else self.superset
        for term in model.terms:
            if all(t.name != term.name for t in superset.terms):
                superset = superset.with_term(term, {p.name: model.values[term.qualified(p)]
                                                     for p in term.parameters})
        return superset

    def base_parameters(self, model: RigModel) -> ParameterVector:
        free = [model_parameter(model, name) for name in self.setup.free]
        return ParameterVector([*free, *self.nuisance_parameters(model)], self.ties)


def _ranges(runs: list[Run], offsets: np.ndarray) -> SignalRanges:
    theta_span = thetadot = y_min = y_max = ydot = 0.0
    for k, run in enumerate(runs):
        if "angle" in run.signals:
            signal = run.signals["angle"]
            t, v = smoothed(signal)
            theta_span = max(theta_span, float(np.ptp(v)))
            thetadot = max(thetadot, float(np.quantile(np.abs(np.gradient(v, t)), 0.99)))
        if "displacement" in run.signals:
            signal = run.signals["displacement"]
            t, v = smoothed(signal, 0.01)
            y = v - offsets[k, OFFSET_COLUMN["displacement"]]
            y_min, y_max = min(y_min, float(y.min())), max(y_max, float(y.max()))
            ydot = max(ydot, float(np.quantile(np.abs(np.gradient(v, t)), 0.99)))
    return SignalRanges(theta_span, thetadot, y_min, y_max, ydot)


def superset_model(model: RigModel, effects: tuple[Effect, ...],
                   ranges: SignalRanges) -> tuple[RigModel, dict[str, str]]:
    """The model with every dynamics effect at its null, and the ties of all candidates."""
    ties: dict[str, str] = {}
    for effect in effects:
        if is_dynamics(effect):
            model = effect.apply(model, effect.null_values(ranges))
        ties.update({effect.qualified(k): v for k, v in effect.ties.items()})
    return model, ties


def initial_states(runs: list[Run], windows: list[Window], setup: Setup, offsets: np.ndarray,
                   model: RigModel, span: float) -> np.ndarray:
    """Each window's first-guess state from local fits of its data at its start (a signal
    held still there is pinned at its level when simulated: `Evaluator.initial_state`)."""
    states = np.zeros((len(windows), 5))
    states[:, 2] = model.hanging_angle if setup.experiment != "free-vibration" else 0.0
    for w, window in enumerate(windows):
        run = runs[window.run]
        for signal, fit_span in (("angle", span), ("displacement", span / 2)):
            if signal not in run.signals:
                continue
            position = STATE_OF_SIGNAL[signal]
            states[w, position:position + 2] = local_state(
                run.signals[signal], window.t0, fit_span,
                offsets[window.run, OFFSET_COLUMN[signal]])
    return states


def build_study(
    sessions: list[tuple[str, SessionData]],
    experiment: str,
    config: RigConfig | None,
    settings: IdentifySettings,
    free: tuple[str, ...] = (),
    fixed: tuple[str, ...] = (),
    values: dict[str, float] | None = None,
    point_rate: float | None = None,
) -> tuple[Study, Point]:
    """The study of some sessions of one experiment, and its starting point."""
    if not sessions:
        raise ValueError("give at least one session")
    window_s = {"free-decay": settings.windows.free_decay_s,
                "free-vibration": settings.windows.free_vibration_s,
                "driven": settings.windows.driven_s}[experiment]
    # The plain pendulum's model depends on its frequency, so prepare the angle first.
    signals = ("angle",) if experiment == "free-decay" else (
        ("displacement",) if experiment == "free-vibration" else ("angle", "displacement"))
    runs = [prepare_run(data, name, signals, settings.displacement_rate_hz, point_rate)
            for name, data in sessions]
    plan = plan_windows(runs, window_s, experiment == "driven", experiment != "driven",
                        settings.windows.min_windows)
    # First guesses of a free experiment from each run's longest free stretch (not across
    # its gaps, nor from a hand's motion); a driven run's from all of it.
    longest = [None if experiment == "driven" else
               max((s for s in plan.stretches if s.run == k), key=lambda s: s.t1 - s.t0,
                   default=None) for k in range(len(runs))]
    free_part = [{s: (signal_within(run.signals[s], stretch.t0, stretch.t1) if stretch else
                      run.signals[s]) for s in signals}
                 for run, stretch in zip(runs, longest, strict=True)]
    rests = [{s: rest_level(part[s]) for s in signals} for part in free_part]
    plain_omega = None
    if config is None and experiment == "free-decay":
        plain_omega = small_swing_omega(free_part[0]["angle"], rests[0]["angle"][0])
    setup = make_setup(experiment, config, plan.length, plain_omega, free, fixed, values)
    model = setup.model
    if setup.plain is not None:
        c, sigma = plain_losses(free_part[0]["angle"], rests[0]["angle"][0], plain_omega,
                                setup.plain.inertia)
        model = model.with_values({"viscous_theta.c": c, "coulomb.sigma_theta": sigma})
    offsets = np.zeros((len(runs), 2))
    for k, rest in enumerate(rests):
        if "angle" in rest:
            offsets[k, 0] = rest["angle"][0] - model.hanging_angle
        if "displacement" in rest:
            offsets[k, 1] = rest["displacement"][0]
    windows = make_windows(runs, plan.length, experiment == "driven", plan)
    holdout = assign_holdout(windows, len(runs), settings.holdout, settings.holdout_every)
    ranges = _ranges(runs, offsets)
    # The config's effects (an earlier identification's) are in the model already.
    candidates = tuple(e for e in effects_for(experiment) if e.name not in setup.effects)
    generic = tuple(e for e in effects_for(experiment, generic=True)
                    if e.name not in setup.effects)
    superset, ties = superset_model(model, (*candidates, *generic), ranges)
    ties.update({LIBRARY[name].qualified(k): v for name in setup.effects
                 for k, v in LIBRARY[name].ties.items()})
    sigma = {s: max(run.signals[s].floor for run in runs) for s in signals}
    evaluator = Evaluator(runs, windows, signals, setup.tolerances, sigma, ties)
    problem = Problem(evaluator, setup.state_indices)
    study = Study(setup, runs, windows, evaluator, problem, holdout, ranges, candidates,
                  generic, ties, superset, plan)
    states = initial_states(runs, windows, setup, offsets, model,
                            settings.windows.initial_fit_span_s)
    sessions = tuple({name: model.values[name] for name in setup.per_session} for _ in runs)
    return study, Point(model, offsets, states, sessions)
