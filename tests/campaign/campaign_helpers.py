"""Campaign configs for the tests, written as TOML (so the loaders are exercised too): a short
grid, short recordings and a thermal budget of a few host seconds."""

from __future__ import annotations

from pathlib import Path

from tests.session.session_helpers import session_toml, twins_toml


def campaign_toml(
    *,
    frequencies: str = "3.0, 4.0",
    voltages: str = "14.0",
    flicks: str = "15.0, 35.0",
    duration_s: float = 8.0,
    supply: str = "programmable",
    max_on_s: float = 60.0,
    rest_s: float = 2.0,
    state_dir: Path,
) -> str:
    return f"""
name = "test-campaign"
operator = "pytest"
session = "session.toml"
[grid]
frequencies_hz = [{frequencies}]
voltages_v = [{voltages}]
subtended_angle_deg = 45.0
[flick]
rad_s = [{flicks}]
[recording]
duration_s = {duration_s}
lead_in_s = 0.5
[supply]
kind = "{supply}"
[thermal]
max_on_s = {max_on_s}
rest_s = {rest_s}
state_dir = "{state_dir}"
"""


def write_twin_campaign(folder: Path, speed: float, **campaign: object) -> Path:
    """A campaign on in-process twins (the session template's instruments are "twin")."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "twins.toml").write_text(twins_toml(speed))
    (folder / "session.toml").write_text(session_toml(folder))
    path = folder / "campaign.toml"
    path.write_text(campaign_toml(state_dir=folder / "state", **campaign))  # type: ignore[arg-type]
    return path
