"""The identification report: DIR/report.json (the figures) and DIR/report.md (the same for a
person, with PNG plots)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from rig.identify.effects import FEATURE_FORMULAS
from rig.identify.identified import FILE_NAME, write_identified_config
from rig.identify.loop import Identification, Stage
from rig.identify.residuals import UNITS, SignalResiduals, collect

ERROR_KEYS = ("rms", "nrms", "prediction_rms")


def _plain_conversion(result: Identification, table: dict[str, dict[str, Any]]
                      ) -> dict[str, dict[str, Any]]:
    """A plain pendulum's fitted values in the terms a user expects: natural frequency, and
    torques per unit inertia (the only thing a swinging pendulum can tell)."""
    plain = result.study.setup.plain
    assert plain is not None
    inertia = plain.inertia
    out: dict[str, dict[str, Any]] = {}
    g = table["gravity.g"]
    f0 = plain.natural_frequency(g["value"])
    out["pendulum.natural_frequency"] = {"value": f0, "stderr": f0 / (2 * g["value"]) * g[
        "stderr"], "unit": "Hz"}
    omega = 2 * math.pi * f0
    for name, entry in table.items():
        if name == "gravity.g":
            continue
        unit = entry["unit"]
        if name.startswith("offset.") or "N m" not in unit:
            out[name] = dict(entry)
            continue
        per = {"value": entry["value"] / inertia, "stderr": entry["stderr"] / inertia}
        if name == "viscous_theta.c":
            out["viscous_theta.rate"] = {**per, "unit": "1/s"}
            out["viscous_theta.damping_ratio"] = {"value": per["value"] / (2 * omega),
                                                  "stderr": per["stderr"] / (2 * omega),
                                                  "unit": ""}
        elif name == "coulomb.sigma_theta":
            out["coulomb.deceleration"] = {**per, "unit": "rad/s²"}
        else:
            out[f"{name}_per_inertia"] = {**per, "unit": f"({unit})/(kg m²)"}
    return out


def parameter_table(result: Identification, stage: Stage) -> dict[str, dict[str, Any]]:
    table = stage.fit.table()
    if result.study.setup.plain is not None:
        return _plain_conversion(result, table)
    return table


def _errors(stage: Stage) -> dict[str, dict[str, float]]:
    return {split: dict(values) for split, values in stage.errors.items()}


def _effects(result: Identification, table: dict[str, dict[str, Any]]) -> list[dict[str, Any]]:
    out = []
    for added in result.after.effects:
        effect = added.effect
        parameters = {}
        for local in added.parameters:
            name = effect.qualified(local)
            key = name if name in table else f"{name}_per_inertia"
            if key in table:
                parameters[key] = table[key]
        entry: dict[str, Any] = {
            "name": effect.name, "category": effect.category,
            "description": effect.description, "parameters": parameters,
            "screening": added.candidate.summary(),
        }
        formulas = FEATURE_FORMULAS.get(effect.name)
        if formulas:
            entry["form"] = " + ".join(f"{table.get(effect.qualified(n), {}).get('value', 0):.4g}"
                                       f"·{formulas[n]}" for n in added.parameters)
        out.append(entry)
    return out


def _correlations(stage: Stage) -> dict[str, Any]:
    stderr = stage.fit.stderr
    matrix = stage.fit.covariance.matrix
    scale = np.outer(np.sqrt(np.maximum(np.diag(matrix), 1e-300)),
                     np.sqrt(np.maximum(np.diag(matrix), 1e-300)))
    corr = matrix / scale
    names = stage.params.names
    strong = []
    for i in range(len(names)):
        for j in range(i + 1, len(names)):
            if abs(corr[i, j]) > 0.9 and stderr[i] > 0 and stderr[j] > 0:
                strong.append({"a": names[i], "b": names[j], "correlation": float(corr[i, j])})
    return {"names": names, "matrix": np.round(corr, 4).tolist(), "strong": strong}


def _left_out(result: Identification) -> list[dict[str, Any]]:
    """What was not fitted, and why: stretches the data showed were not free motion, and
    windows the model could not follow at all."""
    study = result.study
    out = [{"session": study.runs[s.run].name, "t0": s.t0, "t1": s.t1, "reason": s.reason}
           for s in study.plan.left_out]
    out += [{"session": study.runs[w.run].name, "t0": w.t0, "t1": w.t1, "heldout": w.heldout,
             "reason": w.left_out} for w in study.windows if w.left_out]
    return sorted(out, key=lambda e: (e["session"], e["t0"]))


def report_document(result: Identification) -> dict[str, Any]:
    study = result.study
    after = parameter_table(result, result.after)
    return {
        "experiment": study.setup.experiment,
        "model": "plain compound pendulum" if study.setup.plain else study.setup.model.name,
        "sessions": [run.name for run in study.runs],
        "switching_edges": {run.name: run.metadata.get("switching_edges", "none")
                            for run in study.runs},
        "windows": {"length_s": study.setup.window_s, "length_choice": study.plan.note,
                    "fit": len(study.fit_windows),
                    "heldout": len(study.heldout_windows), "heldout_choice": study.holdout,
                    "intervals": [{"session": study.runs[w.run].name, "t0": w.t0, "t1": w.t1,
                                   "heldout": w.heldout} for w in study.windows
                                  if not w.left_out],
                    "left_out": _left_out(result)},
        "parameters": after,
        "parameters_before": parameter_table(result, result.before),
        "effects_added": _effects(result, after),
        "error_before": _errors(result.before),
        "error_after": _errors(result.after),
        "residuals_before": {n: a.as_dict() for n, a in result.before.analyses.items()},
        "residuals_after": {n: a.as_dict() for n, a in result.after.analyses.items()},
        "white_after": all(a.white(result.settings.white_fraction)
                           for a in result.after.analyses.values()),
        "unexplained": result.unexplained,
        "stop_reason": result.stop_reason,
        "rounds": [{"candidates": [c.summary() for c in r.candidates],
                    "refits": [t.summary() for t in r.trials], "kept": r.kept,
                    "seconds": r.seconds, "simulation_passes": r.passes}
                   for r in result.rounds],
        "correlations": _correlations(result.after),
        "uncertainty_method": (
            "sandwich covariance H⁻¹MH⁻¹ of the global parameters with the window states "
            "profiled out, M a Newey–West (Bartlett) long-run estimate within windows; the "
            "reported stderr is the larger of it and the white-noise σ²H⁻¹, plus (in "
            "quadrature) what the uncertainty of the switching edges' lattice adds "
            "(stderr_edge_timing)"),
        "settings": result.settings.model_dump(),
        "runtime_s": result.seconds,
        "simulations": study.evaluator.simulations,
    }


# ---------------------------------------------------------------------------------- plots
def _saved(figure: Any, path: Path) -> Path:
    import matplotlib.pyplot as plt

    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path


def _plot_fit(result: Identification, directory: Path) -> Path:
    import matplotlib.pyplot as plt

    study, stage = result.study, result.after
    which = [study.fit_windows[0], study.heldout_windows[0]]
    signals = study.evaluator.signals
    figure, axes = plt.subplots(len(signals), 2, figsize=(11, 3.2 * len(signals)),
                                squeeze=False)
    for column, w in enumerate(which):
        point = stage.fit.point if not study.windows[w].heldout else stage.heldout_point
        series = collect(study, point, [w])
        for row, signal in enumerate(signals):
            s = series[signal]
            ax = axes[row][column]
            ax.plot(s.time, s.measured, ".", ms=2, label="measured")
            ax.plot(s.time, s.predicted, "-", lw=1, label="model")
            kind = "held-out" if study.windows[w].heldout else "fit"
            ax.set_title(f"{signal}, {kind} window at {study.windows[w].t0:.2f} s")
            ax.set_ylabel(UNITS[signal])
            ax.legend(loc="best", fontsize=8)
    axes[-1][0].set_xlabel("time [s]")
    axes[-1][1].set_xlabel("time [s]")
    return _saved(figure, directory / "fit.png")


def _plot_free_run(result: Identification, directory: Path) -> Path | None:
    """The free run (one fitted state, no restarts) over the longest held-out stretch,
    before and after, on the measured record; the end of its predictable part marked."""
    import matplotlib.pyplot as plt

    runs = {"before": result.before.free_runs, "after": result.after.free_runs}
    if not runs["after"]:
        return None
    longest = max(range(len(runs["after"])),
                  key=lambda k: runs["after"][k].t1 - runs["after"][k].t0)
    signals = list(runs["after"][longest].measured)
    figure, axes = plt.subplots(len(signals), 1, figsize=(11, 3.2 * len(signals)),
                                squeeze=False)
    session = result.study.runs[runs["after"][longest].run].name
    for row, signal in enumerate(signals):
        ax = axes[row][0]
        after = runs["after"][longest]
        ax.plot(after.time[signal], after.measured[signal], ".", ms=2, color="0.5",
                label="measured")
        for label, free in runs.items():
            match = [r for r in free if r.run == after.run and r.t0 == after.t0]
            if match and signal in match[0].predicted:
                line, = ax.plot(match[0].time[signal], match[0].predicted[signal], "-", lw=1,
                                label=f"free run, {label}")
                ax.axvline(match[0].horizon_end, color=line.get_color(), ls=":", lw=0.8)
        ax.set_title(f"{signal}: model run from one fitted state ({session}; dotted: end of "
                     "the predictable part)")
        ax.set_ylabel(UNITS[signal])
        ax.legend(loc="best", fontsize=8)
    axes[-1][0].set_xlabel("time [s]")
    return _saved(figure, directory / "free_run.png")


def _series(result: Identification, stage: Stage) -> dict[str, SignalResiduals]:
    return collect(result.study, stage.fit.point, stage.fit.which)


def _plot_residuals(result: Identification, directory: Path) -> list[Path]:
    import matplotlib.pyplot as plt

    before, after = _series(result, result.before), _series(result, result.after)
    paths = []
    for signal in result.study.evaluator.signals:
        figure, axes = plt.subplots(3, 1, figsize=(10, 9))
        for label, series in (("before", before[signal]), ("after", after[signal])):
            axes[0].plot(series.time, series.residual, ".", ms=1.5, label=label, alpha=0.7)
        axes[0].set_title(f"{signal} residual (measured − model)")
        axes[0].set_xlabel("time [s]")
        axes[0].set_ylabel(UNITS[signal])
        axes[0].legend(fontsize=8)
        for label, stage in (("before", result.before), ("after", result.after)):
            analysis = stage.analyses[signal]
            axes[1].plot(analysis.acf[1:], label=label)
            band = analysis.band
        axes[1].axhline(band, color="k", ls=":", lw=0.8)
        axes[1].axhline(-band, color="k", ls=":", lw=0.8)
        axes[1].set_title("autocorrelation (95 % band dotted)")
        axes[1].set_xlabel("lag [samples]")
        axes[1].legend(fontsize=8)
        analysis = result.before.analyses[signal]
        regressor = max(analysis.correlations, key=lambda n: analysis.correlations[n]["eta2"],
                        default=None)
        if regressor is not None:
            for label, series in (("before", before[signal]), ("after", after[signal])):
                values = series.regressors[regressor]
                edges = np.unique(np.quantile(values, np.linspace(0, 1, 21)))
                index = np.clip(np.searchsorted(edges, values, side="right") - 1, 0,
                                len(edges) - 2)
                means = [series.residual[index == k].mean() if np.any(index == k) else np.nan
                         for k in range(len(edges) - 1)]
                axes[2].plot(0.5 * (edges[1:] + edges[:-1]), means, "o-", ms=3, label=label)
            axes[2].set_title(f"mean residual against {regressor} (strongest η² before)")
            axes[2].set_xlabel(regressor)
            axes[2].legend(fontsize=8)
        paths.append(_saved(figure, directory / f"residual_{signal}.png"))
    return paths


def _plot_candidates(result: Identification, directory: Path) -> Path | None:
    import matplotlib.pyplot as plt

    if not result.rounds or not result.rounds[0].candidates:
        return None
    candidates = result.rounds[0].candidates
    figure, ax = plt.subplots(figsize=(9, 0.3 * len(candidates) + 1.5))
    names = [c.effect.name for c in candidates][::-1]
    values = [max(c.explained, 1e-3) for c in candidates][::-1]
    colours = ["tab:green" if c.significant else "tab:gray" for c in candidates][::-1]
    ax.barh(names, values, color=colours)
    ax.set_xscale("log")
    ax.set_xlabel("explained sum of squares, first round (green: significant)")
    return _saved(figure, directory / "candidates.png")


# ---------------------------------------------------------------------------------- markdown
def _fmt(value: float) -> str:
    return f"{value:.4g}" if isinstance(value, float) and math.isfinite(value) else str(value)


def _fmt_estimate(value: float, stderr: float) -> str:
    """A fitted value with the digits its standard error supports (two of the error's), at
    least four significant: a mains frequency of 49.962087 ± 0.000056 Hz must not read
    49.96."""
    if not (math.isfinite(value) and math.isfinite(stderr) and stderr > 0 and value != 0):
        return _fmt(value)
    digits = math.floor(math.log10(abs(value))) - math.floor(math.log10(stderr)) + 2
    return f"{value:.{max(4, min(digits, 12))}g}"


def _error_rows(document: dict[str, Any]) -> list[str]:
    rows = ["| figure | fit, before | fit, after | held-out, before | held-out, after |",
            "|---|---|---|---|---|"]
    keys = [k for k in document["error_after"]["fit"] if any(e in k for e in ERROR_KEYS)]
    for key in keys:
        values = [document[f"error_{when}"][split].get(key, float("nan"))
                  for split in ("fit", "heldout") for when in ("before", "after")]
        rows.append(f"| {key} | " + " | ".join(_fmt(v) for v in values) + " |")
    return rows


def _free_run_lines(document: dict[str, Any]) -> list[str]:
    before = document["error_before"]["heldout"].get("free_run", {})
    after = document["error_after"]["heldout"].get("free_run", {})
    keys = [k for k in after if k.endswith(("_rms_rad", "_rms_m"))]
    if not keys:
        return []
    lines = ["Free run over the held-out stretches (the model simulated from one fitted state "
             "to the end of each stretch, counted while its error stays below half the "
             "signal's spread):", "", "| figure | before | after |", "|---|---|---|"]
    lines += [f"| {k} | {_fmt(before.get(k, float('nan')))} | {_fmt(after[k])} |"
              for k in keys]
    lines += [f"| horizon_s (of span_s) | {_fmt(before.get('horizon_s', float('nan')))} of "
              f"{_fmt(before.get('span_s', float('nan')))} | {_fmt(after['horizon_s'])} of "
              f"{_fmt(after['span_s'])} |", ""]
    return lines


def _rig_config_lines(entry: dict[str, Any] | None) -> list[str]:
    if not entry:
        return []
    if entry["path"] is None:
        return ["", "## The identified rig config", "", f"None written: {entry['why']}."]
    lines = ["", "## The identified rig config", "",
             f"`{entry['path']}` (step {entry['step']}, started from "
             f"`{entry['started_from']}`): what this step changed:", "",
             "| field | before | after | standard error |", "|---|---|---|---|"]
    for field, change in entry["changed"].items():
        before = "–" if change["before"] is None else _fmt(change["before"])
        lines.append(f"| {field} | {before} | "
                     f"{_fmt_estimate(change['after'], change['stderr'])} | "
                     f"{_fmt(change['stderr'])} |")
    earlier = entry["steps"][:-1]
    for number, step in enumerate(earlier, start=1):
        lines.append(f"\nStep {number} ({step['experiment']}: {', '.join(step['sessions'])}; "
                     f"{step['report']}) changed {', '.join(step['changed']) or 'nothing'}.")
    lines += ["", f"Not informed by any step (as in the config the first started from): "
              f"{', '.join(entry['not_informed'])}."]
    return lines


def markdown(document: dict[str, Any], plots: list[Path]) -> str:
    lines = [f"# Identification report: {document['experiment']}", ""]
    lines += [f"Model: {document['model']}. Sessions: {', '.join(document['sessions'])}.",
              f"Windows: {document['windows']['fit']} fitted and "
              f"{document['windows']['heldout']} held out "
              f"({document['windows']['heldout_choice']}), {document['windows']['length_s']} s "
              "each.", "",
              f"**Result:** {len(document['effects_added'])} effect(s) added; the loop stopped "
              f"because {document['stop_reason']}.", ""]
    lines += ["## Error before and after", "", *_error_rows(document), ""]
    lines += _free_run_lines(document)
    left = document["windows"]["left_out"]
    if left:
        lines += ["## Left out", "", "Not fitted and not used to judge:", ""]
        lines += [f"- {e['session']} {e['t0']:.3f}–{e['t1']:.3f} s: {e['reason']}"
                  for e in left]
        lines.append("")
    lines += ["## Parameters", "", "| parameter | value | standard error | unit |",
              "|---|---|---|---|"]
    for name, entry in document["parameters"].items():
        lines.append(f"| {name} | {_fmt_estimate(entry['value'], entry['stderr'])} | "
                     f"{_fmt(entry['stderr'])} | {entry['unit']} |")
    lines += ["", f"Uncertainties: {document['uncertainty_method']}.", ""]
    strong = document["correlations"]["strong"]
    if strong:
        lines += ["Strongly correlated estimates (|r| > 0.9): " + "; ".join(
            f"{s['a']} and {s['b']} ({s['correlation']:+.3f})" for s in strong) + ".", ""]
    lines += ["## Effects added", ""]
    if not document["effects_added"]:
        lines += ["None.", ""]
    for effect in document["effects_added"]:
        lines += [f"- **{effect['name']}** ({effect['category']}): {effect['description']}."
                  + (f" Form found: {effect['form']}." if "form" in effect else "")]
        for name, entry in effect["parameters"].items():
            lines.append(f"  - {name} = {_fmt_estimate(entry['value'], entry['stderr'])} ± "
                         f"{_fmt(entry['stderr'])} {entry['unit']}")
    lines += _rig_config_lines(document.get("rig_config"))
    lines += ["", "## The loop", ""]
    for number, round_ in enumerate(document["rounds"], start=1):
        lines += [f"### Round {number} ({round_['seconds']:.1f} s)", "",
                  "| candidate | category | explained SS | score | p | significant | refitted |",
                  "|---|---|---|---|---|---|---|"]
        refitted = {t["effect"] for t in round_["refits"]}
        for c in round_["candidates"]:
            lines.append(f"| {c['effect']} | {c['category']} | {_fmt(c['explained_ss'])} | "
                         f"{_fmt(c['score_statistic'])} | {_fmt(c['p_value'])} | "
                         f"{'yes' if c['significant'] else 'no'} | "
                         f"{'yes' if c['effect'] in refitted else 'no'} |")
        lines.append("")
        for t in round_["refits"]:
            verdict = "kept" if t["kept"] else "rejected"
            lines.append(f"- {t['effect']}: {verdict}: {t['reason']}.")
        lines.append("")
    lines += ["## Residuals", "", "| signal | when | RMS | predictable | Ljung–Box p | "
              "strongest dependence |", "|---|---|---|---|---|---|"]
    for when in ("before", "after"):
        for signal, a in document[f"residuals_{when}"].items():
            best = max(a["correlations"].items(), key=lambda item: item[1]["eta2"],
                       default=(None, None))
            dependence = (f"{best[0]} (η² {best[1]['eta2']:.3f})" if best[0] else "–")
            lines.append(f"| {signal} | {when} | {_fmt(a['rms'])} {a['unit']} | "
                         f"{100 * a['predictable_fraction']:.1f} % | {_fmt(a['ljung_box_p'])} | "
                         f"{dependence} |")
    lines += ["", "## What is left", ""]
    if document["unexplained"]:
        lines += [f"- {u['description']}" for u in document["unexplained"]]
    else:
        lines.append("Nothing: every residual is white to the stopping rule.")
    lines += ["", "## Plots", ""]
    lines += [f"![{p.stem}]({p.name})" for p in plots]
    return "\n".join(lines) + "\n"


def _rig_config_entry(result: Identification, directory: Path,
                      started_from: Path | None) -> dict[str, Any]:
    """Write DIR/rig.toml (`identified`) and say in the report what it holds and what this
    step changed."""
    if result.config is None:
        return {"path": None, "why": "a plain pendulum (no --rig) has no rig config"}
    written = write_identified_config(result, directory, started_from)
    identification = written.identification
    return {"path": FILE_NAME, "started_from": identification.steps[-1].started_from,
            "step": len(identification.steps), "changed": written.changed,
            "not_informed": list(identification.not_informed),
            "steps": [s.model_dump() for s in identification.steps]}


def write_report(result: Identification, directory: str | Path,
                 started_from: Path | None = None) -> dict[str, Any]:
    """Write report.json, report.md, the plots and rig.toml (the identified model as a rig
    config) into `directory`; `started_from`: the rig config file the identification
    started from. Returns the document."""
    import matplotlib

    matplotlib.use("Agg")
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    document = report_document(result)
    document["rig_config"] = _rig_config_entry(result, directory, started_from)
    plots = [_plot_fit(result, directory), *_plot_residuals(result, directory)]
    free_run = _plot_free_run(result, directory)
    if free_run is not None:
        plots.append(free_run)
    candidates = _plot_candidates(result, directory)
    if candidates is not None:
        plots.append(candidates)
    (directory / "report.json").write_text(json.dumps(document, indent=2, default=_json),
                                           encoding="utf-8")
    (directory / "report.md").write_text(markdown(document, plots), encoding="utf-8")
    return document


def _json(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    return str(value)
