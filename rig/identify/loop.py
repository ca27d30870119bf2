"""The loop that closes the model on the data: fit, look at the residual, add the best
supported effect, refit, and keep it only if it predicts held-out data better.

Each round:
1. residual analysis of the current fit. A residual that is white AND at the instruments'
   noise floor (within `settled_floor_ratio`) has nothing left to explain: the loop stops.
   Whiteness alone does not stop it: a small real effect can hide in a residual that looks
   white but sits above the floor, and the tests below are what guard against adding noise;
2. screen every physical candidate not yet in the model (`screening`); the significant ones
   whose one-step estimate explains at least `min_heldout_gain` of the residual (less could
   not be kept, step 3), most explanatory first, up to `refits_per_round`, are added
   through the term interface and refitted with all the other free parameters;
3. each refit is judged on the held-out windows (their initial states fitted, nothing else):
   the drop of the weighted squared error must be positive, and the old residual's
   projection on the change the effect makes there must be beyond chance (one-sided,
   Newey–West variance; `heldout_comparison`) at `heldout_alpha` and remove at least
   `min_heldout_gain` of the held-out error, AND the BIC on the fit
   windows (with the effective sample size, N over the residual's variance inflation) must
   fall. The best such effect is kept;
4. if no physical effect is kept and the residual is not white, the generic dictionary is
   screened the same way (physics first: a named effect says more than a fitted form).
The loop stops when nothing passes (as it must once the residual is white) or at
`max_effects`. Structure then left is described, not explained away (`residuals.describe`)."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.stats import chi2, norm

from rig.config.rig import RigConfig
from rig.identify.effects import Effect
from rig.identify.equation_error import initial_parameters
from rig.identify.evaluation import Point
from rig.identify.fitting import (
    FitResult,
    ParameterVector,
    Problem,
    integrated_lags,
    model_parameter,
)
from rig.identify.metrics import FreeRun, error_summary, free_run_summary, free_runs
from rig.identify.residuals import Analysis, analyse, collect, describe
from rig.identify.screening import Candidate, Screen, screen
from rig.identify.settings import IdentifySettings
from rig.identify.solver import bartlett_long_run
from rig.identify.study import Study, build_study, initial_states
from rig.identify.windows import make_windows
from rig.model import RigModel
from rig.session_data import SessionData

Progress = Callable[[str], None]
STATE_ITERATIONS = 10  # per window; its few states converge fast from a local fit
SHORT_HORIZON_S = 0.3  # [s] the first, short windows of a driven fit
REPAIR_ITERATIONS = 10
# A window the base model cannot follow at all in a free experiment (a hand on the
# pendulum, a knock the record does not mark) is left out of the fit and of the held-out
# set, so it cannot bias the rest: its residual's RMS is above this many times the median
# window's and above POOR_FLOORS noise floors (weights). Said in the report
# (`windows.left_out`).
POOR_FACTOR = 5.0
POOR_FLOORS = 5.0


@dataclass
class AddedEffect:
    effect: Effect
    parameters: tuple[str, ...]  # local names fitted
    candidate: Candidate


@dataclass
class Stage:
    """A fitted model: the fit, its held-out evaluation and its error figures."""

    fit: FitResult
    effects: list[AddedEffect]
    heldout_point: Point
    heldout_residuals: list[np.ndarray]
    errors: dict[str, dict[str, object]]
    analyses: dict[str, Analysis]
    free_runs: list[FreeRun] = field(default_factory=list)  # over held-out stretches
    # The own values (sensor zeros, mains phase) of the sessions held out whole, fitted with
    # their windows' states: `FitResult.table()` entries.
    heldout_sessions: dict[str, dict[str, float | str]] = field(default_factory=dict)

    def with_free_run(self, study: Study) -> Stage:
        """This stage with its free-run validation (`metrics.free_runs`) over the held-out
        windows' stretches, in `errors["heldout"]["free_run"]`."""
        runs = free_runs(study, self.heldout_point, study.heldout_windows)
        errors = {**self.errors, "heldout": {**self.errors["heldout"],
                                              "free_run": free_run_summary(runs)}}
        return replace(self, errors=errors, free_runs=runs)

    @property
    def params(self) -> ParameterVector:
        return self.fit.params

    def heldout_sse(self) -> np.ndarray:
        return np.array([float(np.dot(r, r)) for r in self.heldout_residuals])

    @property
    def inflation(self) -> float:
        return float(np.mean([a.inflation for a in self.analyses.values()]))


@dataclass
class Trial:
    """One refitted candidate and the verdict on it."""

    candidate: Candidate
    stage: Stage | None
    heldout_gain: float  # mean drop of the weighted squared error per held-out window
    heldout_t: float  # the held-out projection statistic (z)
    heldout_p: float
    delta_bic: float
    accepted: bool
    reason: str
    strength_sigmas: float = 0.0  # the fitted strength's distance from its null [std. errors]

    def summary(self) -> dict[str, object]:
        return {"effect": self.candidate.effect.name, "heldout_mean_gain": self.heldout_gain,
                "heldout_t": self.heldout_t, "heldout_p": self.heldout_p,
                "delta_bic": self.delta_bic, "strength_sigmas": self.strength_sigmas,
                "kept": self.accepted, "reason": self.reason}


@dataclass
class Round:
    candidates: list[Candidate]
    trials: list[Trial]
    kept: str | None
    seconds: float
    passes: int


@dataclass
class Identification:
    study: Study
    before: Stage
    after: Stage
    rounds: list[Round]
    stop_reason: str
    unexplained: list[dict[str, object]]
    seconds: float
    settings: IdentifySettings
    final_model: RigModel = field(repr=False, default=None)  # type: ignore[assignment]
    config: RigConfig | None = None  # the rig config it started from (None: a plain pendulum)


class Identifier:
    def __init__(self, study: Study, settings: IdentifySettings,
                 progress: Progress | None = None) -> None:
        self.study = study
        self.settings = settings
        self.progress = progress or (lambda _: None)

    # ------------------------------------------------------------------ stages
    def stage(self, fit: FitResult, effects: list[AddedEffect]) -> Stage:
        study, horizon = self.study, self.settings.prediction_horizon_s
        heldout_point = carried_states(study, fit.point, study.heldout_windows)
        held_own = ParameterVector(study.nuisance_parameters(fit.point.model, heldout=True),
                                   {})
        if held_own.free:
            # Sessions held out whole: their sensor zeros and mains phase are theirs, fitted
            # with the states (the phase from its equation-error grid: the cost has a basin
            # every π).
            if study.setup.experiment == "driven":
                heldout_point = initial_parameters(study, heldout_point, held_own,
                                                   sessions=study.session_runs(heldout=True))
            held = study.problem.fit(heldout_point, held_own, study.heldout_windows,
                                     STATE_ITERATIONS)
            heldout_point, heldout_residuals = held.point, held.residuals
            heldout_sessions = held.table()
        else:
            heldout_sessions = {}
            heldout_point, heldout_residuals = study.problem.fit_states(
                heldout_point, study.heldout_windows, STATE_ITERATIONS)
        errors: dict[str, dict[str, object]] = {
            "fit": error_summary(study, fit.point, fit.which, fit.residuals, horizon),
            "heldout": error_summary(study, heldout_point, study.heldout_windows,
                                     heldout_residuals, horizon),
        }
        signals = collect(study, fit.point, fit.which)
        analyses = {name: analyse(s) for name, s in signals.items()}
        return Stage(fit, effects, heldout_point, heldout_residuals, errors, analyses,
                     heldout_sessions=heldout_sessions)

    def fit(self, point: Point, params: ParameterVector, what: str,
            iterations: int | None = None) -> FitResult:
        self.progress(f"fitting {what}")

        def report(iteration: int, cost: float) -> None:
            self.progress(f"fitting {what}: iteration {iteration}, cost {cost:.6g}")

        return self.study.problem.fit(point, params, self.study.fit_windows,
                                      iterations or self.settings.max_iterations, report)

    def white(self, stage: Stage) -> bool:
        return all(a.white(self.settings.white_fraction) for a in stage.analyses.values())

    def settled(self, stage: Stage) -> bool:
        """White and at the noise floor in every signal: nothing left for an effect."""
        ratio = self.settings.settled_floor_ratio
        return self.white(stage) and all(
            analysis.rms <= ratio * max(run.signals[name].floor for run in self.study.runs)
            for name, analysis in stage.analyses.items())

    # ------------------------------------------------------------------ base
    def base(self, point: Point) -> Stage:
        study = self.study
        params = study.base_parameters(point.model)
        if study.setup.experiment == "driven":
            self.progress("first estimate by equation error along the measured motion")
            point = initial_parameters(study, point, params)
            point = self._short_horizon(point, params)
        self.progress("fitting the initial states of the windows")
        point, _ = study.problem.fit_states(point, study.fit_windows, STATE_ITERATIONS)
        point = repaired(study, point, study.fit_windows)
        if len(study.evaluator.signals) > 1:
            # Weigh each signal by what is left of it once the states fit, not by its floor
            # alone: a signal the model cannot yet follow must not swamp the other.
            residuals = collect(study, point, study.fit_windows)
            for name, series in residuals.items():
                floor = max(run.signals[name].floor for run in study.runs)
                rms = float(np.sqrt(np.mean(series.residual**2)))
                study.evaluator.sigma[name] = max(floor, min(rms, 10.0 * floor))
        fit = self._repair_fit(self.fit(point, params, "the base model"))
        stage = self.stage(fit, [])
        # Free experiments only: in a driven session the windows the base model follows
        # worst are where a missing effect of the forcing shows most (a saturating coil at
        # the largest currents), evidence that must stay in.
        if study.setup.experiment != "driven" and self._leave_out_poor(stage):
            fit = self._repair_fit(self.fit(fit.point, params, "the base model without the "
                                            "windows it cannot follow"))
            stage = self.stage(fit, [])
        return stage

    def _leave_out_poor(self, stage: Stage) -> bool:
        """Mark the windows the base model cannot follow at all (POOR_FACTOR, POOR_FLOORS)
        as left out; whether any was. Fit and held-out windows are judged alike, each
        against its own set's median, while enough of both remain."""
        study, marked = self.study, False
        for which, residuals in ((stage.fit.which, stage.fit.residuals),
                                 (study.heldout_windows, stage.heldout_residuals)):
            rms = np.array([float(np.sqrt(np.mean(r**2))) if len(r) else 0.0
                            for r in residuals])
            limit = max(POOR_FACTOR * float(np.median(rms)), POOR_FLOORS)
            poor = [w for w, value in zip(which, rms, strict=True) if value > limit]
            if poor and len(which) - len(poor) >= 2:
                for w in poor:
                    study.windows[w].left_out = (
                        f"the model cannot follow it: residual {rms[which.index(w)]:.3g} "
                        f"noise floors RMS, {rms[which.index(w)] / np.median(rms):.3g}× "
                        "the median window's")
                marked = True
        return marked

    def _repair_fit(self, fit: FitResult) -> FitResult:
        """Refit once more if some window had to be restarted after the fit: from a
        converged fit with a few windows moved, a few iterations settle the rest."""
        point = repaired(self.study, fit.point, fit.which)
        if point is fit.point:
            return fit
        return self.fit(point, fit.params, "after restarting poor windows", REPAIR_ITERATIONS)

    def _short_horizon(self, point: Point, params: ParameterVector) -> Point:
        """Continuation: fit on short windows first (prediction error over a short horizon,
        where a poor start cannot make the trajectory wander off), then hand the parameters
        to the full windows."""
        study = self.study
        windows = make_windows(study.runs, SHORT_HORIZON_S, at_closings=True)
        evaluator = study.evaluator.derived(windows=windows)
        problem = Problem(evaluator, study.setup.state_indices)
        short = point.with_states(initial_states(study.runs, windows, study.setup,
                                                 point.offsets, point.model,
                                                 self.settings.windows.initial_fit_span_s))
        self.progress(f"fitting on {len(windows)} short windows first")
        short, _ = problem.fit_states(short, range(len(windows)), STATE_ITERATIONS)
        fitted = problem.fit(short, params, list(range(len(windows))), STATE_ITERATIONS * 2)
        study.evaluator.simulations += evaluator.simulations
        return params.apply(point, fitted.x)

    def _with_mains_again(self, kept: Stage) -> FitResult | None:
        """The kept model refitted from each session's mains phase and frequency estimated
        again by equation error, now with the effect in. The first estimate was made with
        the effect missing: an equation that does not hold blurs the local phases the
        frequency is read from, and a wrong peak of their periodogram puts a session's mains
        in another basin of the cost, which no local step leaves (an on-state drop missing
        put a 50 Hz session at 49.86 Hz, and the fit with the drop found stayed 3.8 times
        its noise floor there). Which peak wins turned on rounding: the same data gave
        50.000 Hz on another floating-point path."""
        mains = ParameterVector([f for f in kept.params.free
                                 if f.per_session and f.kind == "dynamics"],
                                kept.params.ties)
        if not mains.free:
            return None
        self.progress("estimating each session's mains again with the effect in")
        point = initial_parameters(self.study, kept.fit.point, mains, zeros=False)
        point, _ = self.study.problem.fit_states(point, self.study.fit_windows,
                                                 STATE_ITERATIONS)
        point = repaired(self.study, point, self.study.fit_windows)
        try:
            return self._repair_fit(self.fit(point, kept.params,
                                             "the model kept, its mains estimated again"))
        except ValueError:
            return None

    # ------------------------------------------------------------------ candidates
    def _candidate_point(self, stage: Stage, candidate: Candidate) -> tuple[Point,
                                                                           ParameterVector]:
        effect = candidate.effect
        values = {**effect.null_values(self.study.ranges), **candidate.shapes,
                  **candidate.step}
        point = stage.fit.point
        model = effect.apply(point.model, values)
        names = (*candidate.strength, *candidate.shapes)
        free = []
        for name in names:
            scale = abs(values[name]) or abs(effect.probe.get(name, 0.0)) or None
            free.append(model_parameter(model, effect.qualified(name), scale))
        params = stage.params.with_extra(free)
        params.ties.update(self.study.ties)
        return replace(point, model=model), params

    def trial(self, stage: Stage, candidate: Candidate) -> Trial:
        point, params = self._candidate_point(stage, candidate)
        try:
            if self.study.setup.experiment == "driven":
                # Nearly linear in the forces: a robust start for the effect's strength,
                # estimated together with the global forces already fitted (each session's
                # mains held where the fit put it). Those absorbed what they could of the
                # effect while it was missing: held there, an on-state drop found 0.1 V
                # where the truth was 1.1 V, and the refit stayed in that valley.
                fitted = set(stage.params.names)
                new = ParameterVector([f for f in params.free if f.name not in fitted
                                       or (f.kind == "dynamics" and not f.per_session)],
                                      params.ties)
                point = initial_parameters(self.study, point, new, phases=1, zeros=False)
            # The windows' states were fitted to the model without the effect: refit them
            # first (window by window, cheap) so the joint fit starts with the effect in.
            point, _ = self.study.problem.fit_states(point, self.study.fit_windows,
                                                     STATE_ITERATIONS)
            point = repaired(self.study, point, self.study.fit_windows)
            # A trial only has to tell whether the effect helps; the one kept is polished.
            iterations = self.settings.trial_iterations
            fit = self.fit(point, params, f"with {candidate.effect.name}", iterations)
            fit = self._repair_fit(fit)
        except ValueError as error:
            return Trial(candidate, None, 0.0, 0.0, 1.0, math.inf, False,
                         f"refit failed: {error}")
        effects = [*stage.effects, AddedEffect(candidate.effect, (*candidate.strength,
                                                                  *candidate.shapes),
                                               candidate)]
        new = self.stage(fit, effects)
        mean, t_value, p_value = heldout_comparison(self.study, stage, new)
        n_eff = stage.fit.residual_count / max(stage.inflation, 1.0)
        added = len(params.free) - len(stage.params.free)
        delta_bic = float(n_eff * math.log(max(new.fit.cost, 1e-300) / stage.fit.cost)
                          + added * math.log(n_eff))
        share = mean * len(stage.heldout_residuals) / max(float(stage.heldout_sse().sum()),
                                                          1e-300)
        passed_heldout = mean > 0 and p_value < self.settings.heldout_alpha
        reasons = []
        if not passed_heldout:
            reasons.append(f"held-out error did not drop beyond chance (p = {p_value:.3g})")
        elif share < self.settings.min_heldout_gain:
            passed_heldout = False
            reasons.append(f"held-out error dropped by only {100 * share:.2g} %")
        if delta_bic >= 0:
            reasons.append(f"BIC does not agree (ΔBIC = {delta_bic:+.1f})")
        sigmas = fit_strength_sigmas(fit, candidate, self.study)
        distinct = sigmas > self.settings.min_strength_sigmas
        if not distinct:
            reasons.append(f"its fitted strength is within {sigmas:.3g} standard errors of "
                           "its null")
        accepted = passed_heldout and delta_bic < 0 and distinct
        reason = "; ".join(reasons) if reasons else (
            f"held-out error dropped by {100 * share:.2g} % (p = {p_value:.2g}), ΔBIC = "
            f"{delta_bic:+.1f}, strength {sigmas:.3g} standard errors from its null")
        return Trial(candidate, new, mean, t_value, p_value, delta_bic, accepted, reason,
                     sigmas)

    def worth_refitting(self, stage: Stage, candidate: Candidate) -> bool:
        """Significant, and its one-step estimate explains at least `min_heldout_gain` of the
        residual's sum of squares: an effect that explains less could not be kept, so its
        refit (the loop's costliest step) is skipped, and the report says why."""
        if not candidate.significant:
            return False
        needed = self.settings.min_heldout_gain * 2.0 * stage.fit.cost
        if candidate.explained >= needed:
            return True
        candidate.note = (f"significant, but explains {candidate.explained:.3g} of the "
                          f"residual's {2.0 * stage.fit.cost:.3g} at one step (below "
                          f"min_heldout_gain): not refitted")
        return False

    def round(self, stage: Stage, present: set[str]) -> tuple[Round, Stage | None]:
        start = time.perf_counter()
        settings = self.settings
        pool = tuple(e for e in self.study.candidates if e.name not in present)
        self.progress(f"screening {len(pool)} candidate effects")
        candidates, passes = screen(self.study, stage.fit, pool, settings.screen_alpha)
        chosen = [c for c in candidates if self.worth_refitting(stage, c)][
            : settings.refits_per_round]
        trials = [self.trial(stage, c) for c in chosen]
        if not any(t.accepted for t in trials) and not self.white(stage):
            generic = [e for e in self.study.generic if e.name not in present]
            if generic:
                self.progress("screening the generic dictionary")
                screen_ = Screen(self.study, stage.fit)
                found = [screen_.generic(e, settings.screen_alpha,
                                         settings.generic_max_features) for e in generic]
                passes += screen_.passes
                candidates += found
                best = max((c for c in found if self.worth_refitting(stage, c)),
                           key=lambda c: c.explained, default=None)
                if best is not None:
                    trials.append(self.trial(stage, best))
        kept = [t for t in trials if t.accepted]
        best_trial = max(kept, key=lambda t: t.heldout_gain, default=None)
        record = Round(candidates, trials, best_trial.candidate.effect.name if best_trial
                       else None, time.perf_counter() - start, passes)
        return record, best_trial.stage if best_trial else None

    # ------------------------------------------------------------------ the loop
    def run(self, point: Point) -> Identification:
        start = time.perf_counter()
        before = self.base(point)
        stage, rounds = before, []
        present: set[str] = set()
        stop = f"reached the maximum of {self.settings.max_effects} effects"
        for _ in range(self.settings.max_effects):
            if self.settled(stage):
                stop = "the residual is white and at the instruments' noise floor"
                break
            record, better = self.round(stage, present)
            rounds.append(record)
            if better is None:
                stop = ("no candidate effect improves the held-out prediction significantly"
                        + (" (the residual is white)" if self.white(stage) else ""))
                break
            present.add(record.kept or "")
            self.progress(f"kept {record.kept}")
            # Converge the kept model fully before looking for more, so that a later
            # candidate is not credited with what more iterations would have found anyway.
            polished = self.fit(better.fit.point, better.params, "the model kept")
            if self.study.setup.experiment == "driven":
                restarted = self._with_mains_again(better)
                if restarted is not None and restarted.cost < polished.cost:
                    polished = restarted
            stage = self.stage(polished, better.effects) if polished.cost < better.fit.cost \
                else better
        before, stage = before.with_free_run(self.study), stage.with_free_run(self.study)
        unexplained = []
        if not self.white(stage):
            for name, analysis in stage.analyses.items():
                floor = max(run.signals[name].floor for run in self.study.runs)
                described = describe(analysis, floor)
                if described is not None:
                    unexplained.append(described)
        result = Identification(self.study, before, stage, rounds, stop, unexplained,
                                time.perf_counter() - start, self.settings)
        result.final_model = final_model(self.study, stage)
        return result


def carried_states(study: Study, point: Point, which: list[int]) -> Point:
    """Start windows `which` from where the fitted window before each of them ends (its
    simulation run to its end): a far better first guess than a local fit of the data,
    which a relay closing at the window's start makes poor for the velocities."""
    ev = study.evaluator
    states = point.states.copy()
    conduction = ev.conduction(point)
    targets = set(which)
    by_end = {(w.run, w.t1): k for k, w in enumerate(ev.windows) if k not in targets}
    for w in which:
        window = ev.windows[w]
        before = by_end.get((window.run, window.t0))
        if before is None:
            continue
        previous = ev.windows[before]
        try:
            end = ev.simulate_window(ev.model_for(point.model, previous.run,
                                                  point.session(previous.run)), previous,
                                     ev.initial_state(point, before), conduction[previous.run],
                                     np.array([previous.t1]))
        except (ValueError, ZeroDivisionError, FloatingPointError, OverflowError):
            continue
        if np.all(np.isfinite(end[0, :4])):
            states[w, :4] = end[0, :4]
    return point.with_states(states)


def repaired(study: Study, point: Point, which: list[int]) -> Point:
    """Windows whose states fell into a poor local minimum (a residual far above the
    others') restarted from where the window before them ends, kept where that is better."""
    residuals = study.evaluator.residuals(point, which)
    if residuals is None:
        return point
    rms = np.array([float(np.sqrt(np.mean(r**2))) for r in residuals])
    poor = [w for w, value in zip(which, rms, strict=True) if value > 3.0 * np.median(rms)]
    if not poor:
        return point
    trial, _ = study.problem.fit_states(carried_states(study, point, poor), poor,
                                        STATE_ITERATIONS)
    after = study.evaluator.residuals(trial, poor)
    if after is None:
        return point
    states = point.states.copy()
    for w, r in zip(poor, after, strict=True):
        if float(np.sqrt(np.mean(r**2))) < rms[which.index(w)]:
            states[w] = trial.states[w]
    return point.with_states(states)


def heldout_comparison(study: Study, old: Stage, new: Stage) -> tuple[float, float, float]:
    """Does `new` predict the held-out windows better than `old` beyond chance? With δ the
    change of the held-out residual (old − new), the old residual's projection on it, δᵀr_old,
    is ‖δ‖² when the new model's change is real and zero-mean noise when it was fitted to
    noise (the held-out noise is independent of the fit). Its standard error is the
    Newey–West long-run estimate of δ_t r_new,t (what is left once the change is in, so the
    change itself does not inflate it), within windows and signals; one-sided normal p.
    Returns (mean gain of the weighted squared error per window, statistic, p)."""
    ev = study.evaluator
    which = study.heldout_windows
    segments = [ev.segments(ev.windows[w]) for w in which]
    lags = [integrated_lags([r[seg[k][0]:seg[k][1]] for r, seg in zip(new.heldout_residuals,
                                                                       segments, strict=True)])
            for k in range(len(ev.signals))]
    projection, variance, gain = 0.0, 0.0, 0.0
    for r_old, r_new, seg in zip(old.heldout_residuals, new.heldout_residuals, segments,
                                 strict=True):
        change = r_old - r_new
        projection += float(np.dot(change, r_old))
        gain += float(np.dot(r_old, r_old) - np.dot(r_new, r_new))
        for k, (lo, hi) in enumerate(seg):
            if hi > lo:
                scores = (change[lo:hi] * r_new[lo:hi])[:, None]
                variance += float(bartlett_long_run(scores, lags[k])[0, 0])
    if variance <= 0:
        return gain / len(which), (math.inf if gain > 0 else 0.0), float(gain <= 0)
    statistic = projection / math.sqrt(variance)
    return gain / len(which), statistic, float(norm.sf(statistic))


def strength_sigmas(delta: np.ndarray, stderr: np.ndarray, covariance: np.ndarray) -> float:
    """How many standard errors a fitted strength lies from its null, `delta` = value − null
    over its parameters: the Wald distance δᵀC⁻¹δ, C the parameters' covariance rescaled to
    the reported `stderr` (their correlations kept), given as the normal deviate of the
    same tail probability (for one parameter |δ| / stderr). No strength parameters (a
    structural effect): infinite. An undetermined strength (a stderr not finite or zero):
    zero."""
    if delta.size == 0:
        return math.inf
    if not np.all(np.isfinite(stderr) & (stderr > 0)) or not np.all(np.isfinite(delta)):
        return 0.0
    if delta.size == 1:
        return float(abs(delta[0]) / stderr[0])
    spread = np.sqrt(np.maximum(np.diag(covariance), 0.0))
    if not np.all(spread > 0):
        return 0.0
    scaled = covariance / np.outer(spread, spread) * np.outer(stderr, stderr)
    try:
        wald = float(delta @ np.linalg.solve(scaled, delta))
    except np.linalg.LinAlgError:
        return 0.0
    return float(norm.isf(0.5 * chi2.sf(wald, delta.size)))


def fit_strength_sigmas(fit: FitResult, candidate: Candidate, study: Study) -> float:
    """`strength_sigmas` of a candidate's strength parameters in its refit."""
    effect = candidate.effect
    null = effect.null_values(study.ranges)
    names = fit.params.names
    index = [names.index(effect.qualified(name)) for name in candidate.strength]
    delta = np.array([fit.x[i] - null[name] for i, name in zip(index, candidate.strength,
                                                                strict=True)])
    return strength_sigmas(delta, fit.stderr[index], fit.covariance.matrix[np.ix_(index,
                                                                                  index)])


def final_model(study: Study, stage: Stage) -> RigModel:
    """The identified model: the set-up's model with each kept effect applied through the
    term interface, at the fitted values (what the last stage fitted)."""
    return stage.fit.point.model


def identify(
    sessions: list[tuple[str, SessionData]],
    experiment: str,
    config: RigConfig | None,
    settings: IdentifySettings | None = None,
    free: tuple[str, ...] = (),
    fixed: tuple[str, ...] = (),
    values: dict[str, float] | None = None,
    point_rate: float | None = None,
    progress: Progress | None = None,
) -> Identification:
    """Identify a model of `experiment` from named sessions (see the module docstring).
    `config` None: a plain pendulum (free decay only). `free`/`fixed`: model parameters to
    fit beyond / hold among the experiment's defaults; `values`: model values to set first;
    `point_rate`: the switching waveform's [points/s], to place its edges exactly."""
    settings = settings or IdentifySettings()
    study, point = build_study(sessions, experiment, config, settings, free, fixed, values,
                               point_rate)
    return replace(Identifier(study, settings, progress).run(point), config=config)
