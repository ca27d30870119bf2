"""`rig sweep`: regime maps over switching frequency × supply voltage × subtended angle, drawn
as the thesis's distribution diagrams, and (`--compare`) scored against its tables 6.1–6.3."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from rig.commands._common import FLAG, Force, console, refuse_existing_outputs

SWEEP_OUTPUTS = (
    "regime-map.csv",
    "distribution-*.png",
    "agreement-table-*.png",
    "agreement-reference-*.png",
)
DEFAULT_RIGS = [Path(f"configs/rig-{angle}deg.toml") for angle in (25, 45, 90)]


def register(app: typer.Typer) -> None:
    app.command("sweep")(sweep)


def _numbers(text: str | None) -> tuple[float, ...] | None:
    if text is None:
        return None
    try:
        return tuple(float(part) for part in text.split(",") if part.strip())
    except ValueError:
        raise ValueError(f"expected comma-separated numbers, got {text!r}") from None


def sweep(
    rig: Annotated[
        list[Path] | None,
        typer.Option(
            help="rig config(s), one map per subtended angle (default: configs/"
            "rig-{25,45,90}deg.toml)"
        ),
    ] = None,
    plan: Annotated[
        Path | None, typer.Option(help="TOML SweepPlan (grid, flicks, duration)")
    ] = None,
    frequencies: Annotated[str | None, typer.Option(help="e.g. 1.5,2,2.5 [Hz]")] = None,
    voltages: Annotated[str | None, typer.Option(help="e.g. 14,18,22 [V]")] = None,
    flicks: Annotated[str | None, typer.Option(help="initial θ̇ per run, e.g. 5,25 [rad/s]")] = None,
    duration: Annotated[float | None, typer.Option(help="simulated seconds per run")] = None,
    workers: Annotated[
        int | None, typer.Option(help="local processes (default: all cores)")
    ] = None,
    scheduler: Annotated[
        str | None,
        typer.Option(help="Dask scheduler address tcp://host:port (needs the 'distributed' extra)"),
    ] = None,
    out: Annotated[Path, typer.Option(help="output directory")] = Path("sweep-out"),
    compare: Annotated[
        bool,
        typer.Option(metavar=FLAG, help="score the map against the thesis tables (or --reference)"),
    ] = False,
    reference: Annotated[
        Path | None,
        typer.Option(
            help="with --compare: a measured regime-map CSV (or a campaign folder) to score "
            "against instead of the thesis tables"
        ),
    ] = None,
    from_csv: Annotated[
        Path | None, typer.Option(help="draw/score an existing regime-map CSV, simulate nothing")
    ] = None,
    force: Force = False,
) -> None:
    """Simulate every cell with several flicks, write regime-map.csv and the distribution
    diagrams; with --compare print `table=… angle=… score=…` per thesis table (or per angle
    of the --reference map, a campaign's)."""
    from rich.progress import Progress

    from rig.analysis.map_figures import agreement_picture, distribution_diagram
    from rig.analysis.sweep import (
        SweepPlan,
        cells_of,
        plan_tasks,
        read_map_csv,
        run_sweep,
        write_map_csv,
    )
    from rig.analysis.thesis_tables import THESIS_TABLES, score_map, tables_from_map
    from rig.config.loading import load_toml_config
    from rig.identify.effects.configured import load_rig

    if reference is not None and not compare:
        raise ValueError("--reference is what --compare scores against: give --compare too")
    tables, picture_name = THESIS_TABLES, "agreement-table-{table}.png"
    if reference is not None:
        path = reference / "regime-map.csv" if reference.is_dir() else reference
        if not path.is_file():
            raise FileNotFoundError(f"{path}: no regime map to compare with")
        tables = tables_from_map(read_map_csv(path), path.parent.name or path.stem)
        picture_name = "agreement-reference-{angle:g}deg.png"
    if from_csv is not None:
        regimes = read_map_csv(from_csv)  # before the check: it may be OUT's own map
        refuse_existing_outputs(out, SWEEP_OUTPUTS[1:], force)
        out.mkdir(parents=True, exist_ok=True)
    else:
        refuse_existing_outputs(out, SWEEP_OUTPUTS, force)
        out.mkdir(parents=True, exist_ok=True)
        chosen = load_toml_config(plan, SweepPlan) if plan else SweepPlan()
        overrides = {
            "frequencies_hz": _numbers(frequencies),
            "voltages_v": _numbers(voltages),
            "flicks_rad_s": _numbers(flicks),
            "duration_s": duration,
        }
        chosen = SweepPlan.model_validate(
            {**chosen.model_dump(), **{k: v for k, v in overrides.items() if v is not None}}
        )
        rigs = [load_rig(path) for path in (rig or DEFAULT_RIGS)]
        tasks = plan_tasks(rigs, chosen)
        with Progress(console=console, transient=True) as bar:
            job = bar.add_task(f"{len(tasks)} runs", total=len(tasks))
            outcomes = run_sweep(tasks, workers, scheduler, progress=lambda _: bar.advance(job))
        cells = cells_of(outcomes)
        write_map_csv(cells, out / "regime-map.csv")
        regimes = {(c.angle, c.frequency, c.voltage): c.regimes for c in cells}
        typer.echo(
            f"wrote {out / 'regime-map.csv'} ({len(cells)} cells, {len(outcomes)} runs)",
            err=True,
        )
    for angle in sorted({key[0] for key in regimes}):
        per_angle = {(f, v): r for (a, f, v), r in regimes.items() if a == angle}
        distribution_diagram(per_angle, angle, out / f"distribution-{angle:g}deg.png")
    if compare:
        scores = score_map(regimes, tables)
        if not scores:
            which = "the reference map's" if reference else "the thesis tables'"
            raise ValueError(f"the map covers none of {which} cells")
        for score in scores:
            per_angle = {(f, v): r for (a, f, v), r in regimes.items() if a == score.angle_deg}
            agreement_picture(
                per_angle,
                tables[score.angle_deg],
                score,
                out / picture_name.format(table=score.table, angle=score.angle_deg),
            )
            typer.echo(
                f"table={score.table} angle={score.angle_deg:g} "
                f"score={score.score:.3f} cells={len(score.cells)} "
                f"missing={len(score.missing)}"
            )
