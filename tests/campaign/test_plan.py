"""The campaign's plan: runs voltage by voltage (one variac setting each), then frequency,
repeat and flick; the rests the thermal budget needs; the time left; and config errors that
name the file and the field."""

from __future__ import annotations

from pathlib import Path

import pytest

from rig.campaign.config import load_campaign_config
from rig.campaign.plan import ON_MARGIN_S, plan_runs, schedule, time_left_s
from rig.config.loading import ConfigError
from tests.campaign.campaign_helpers import campaign_toml, write_twin_campaign


def test_runs_are_grouped_by_voltage_then_frequency(tmp_path: Path) -> None:
    config = load_campaign_config(
        write_twin_campaign(tmp_path, 5.0, frequencies="3.0, 4.0", voltages="18.0, 14.0")
    )
    runs = plan_runs(config)
    assert [(r.voltage_v, r.frequency_hz, r.flick_rad_s) for r in runs] == [
        (18.0, 3.0, 15.0),
        (18.0, 3.0, 35.0),
        (18.0, 4.0, 15.0),
        (18.0, 4.0, 35.0),
        (14.0, 3.0, 15.0),
        (14.0, 3.0, 35.0),
        (14.0, 4.0, 15.0),
        (14.0, 4.0, 35.0),
    ]
    assert len({r.run_id for r in runs}) == len(runs)


def test_schedule_rests_where_the_budget_runs_out(tmp_path: Path) -> None:
    # Each run: 8 s at 4× is 2 s, plus the margin: 3 s of output-on. A 7 s budget holds two.
    config = load_campaign_config(
        write_twin_campaign(tmp_path, 4.0, voltages="14.0, 18.0", max_on_s=7.0, rest_s=5.0)
    )
    runs = plan_runs(config)
    need = 8.0 / 4.0 + ON_MARGIN_S
    steps = schedule(runs, config, 4.0, available_on_s=7.0, rest_remaining_s=0.0)
    assert [s.rest_s for s in steps] == [0, 0, 5.0, 0, 5.0, 0, 5.0, 0][: len(runs)]
    total, rests = time_left_s(steps, per_run_s=4.0)
    assert (total, rests) == (len(runs) * 4.0 + 15.0, 15.0)
    # Part-way through a rest only what is left of it is waited.
    steps = schedule(runs[:2], config, 4.0, available_on_s=need - 0.1, rest_remaining_s=1.5)
    assert [s.rest_s for s in steps] == [1.5, 0]


def test_a_run_longer_than_the_budget_is_refused(tmp_path: Path) -> None:
    config = load_campaign_config(write_twin_campaign(tmp_path, 1.0, max_on_s=5.0))
    with pytest.raises(ValueError, match="more than the thermal budget's max_on_s"):
        schedule(plan_runs(config), config, 1.0, available_on_s=5.0, rest_remaining_s=0.0)


def test_config_errors_name_the_file_and_field(tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(
        campaign_toml(state_dir=tmp_path, frequencies="3.0, 3.0").replace(
            "[flick]", "[flick]\nhow = 'by hand'"
        )
    )
    with pytest.raises(ConfigError) as error:
        load_campaign_config(path)
    text = str(error.value)
    assert str(path) in text and "flick.how" in text and "frequencies_hz" in text
