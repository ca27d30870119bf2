"""A rig config's `[[effects]]`: resolved to the library's terms by the one builder every
command shares, refused (file and field named) when unknown or out of bounds, and taken by
each command that takes a rig config."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from rig.cli import app
from rig.config.loading import ConfigError
from rig.config.rig import EffectConfig, RigConfig
from rig.config.writing import rig_config_toml
from rig.identify.effects.configured import load_rig, rig_model
from rig.model import RigModel
from rig.model.rig_model import CONFIG_FIELDS, config_with_values
from sim_devices.config import PlantConfig
from sim_devices.twin_rig import plant_model

SATURATING = ('name = "x"\n[[effects]]\nname = "magnetic_saturation"\n'
              'parameters = {saturation = 0.004}\n')


def write(tmp_path: Path, text: str, name: str = "rig.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_effects_are_applied_in_order_as_the_spec_form_applies_them(tmp_path: Path) -> None:
    text = SATURATING + '[[effects]]\nname = "drag_y"\nparameters = {coefficient = 0.3}\n'
    config = load_rig(write(tmp_path, text))
    model = rig_model(config, supply_voltage=9.0, mains_frequency=50.02)
    spelled = rig_model(RigConfig(name="x"), 9.0, 50.02, (
        "magnetic_saturation:saturation=0.004", "drag_y:coefficient=0.3"))
    assert [t.name for t in model.terms] == [t.name for t in spelled.terms]
    assert dict(model.values) == dict(spelled.values)
    assert model.values["solenoid.saturation"] == 0.004
    assert model.values["supply.voltage"] == 9.0


@pytest.mark.parametrize(("text", "field", "says"), [
    ('[[effects]]\nname = "magnetic_saturaton"\n', "effects.0.name", "unknown effect"),
    ('[[effects]]\nname = "magnetic_saturation"\nparameters = {saturation = 50.0}\n',
     "effects.0.parameters.saturation", "outside its bounds"),
    ('[[effects]]\nname = "drag_y"\nparameters = {drag = 0.1}\n',
     "effects.0.parameters.drag", "not a parameter of drag_y"),
    ('[[effects]]\nname = "drag_y"\n[[effects]]\nname = "drag_y"\n', "effects.1.name",
     "listed twice"),
])
def test_bad_effects_are_refused_naming_file_and_field(tmp_path: Path, text: str, field: str,
                                                       says: str) -> None:
    path = write(tmp_path, text)
    with pytest.raises(ConfigError) as error:
        load_rig(path)
    message = str(error.value)
    assert message.startswith(f"{path}: 1 invalid field(s)")
    assert field in message and says in message


def test_every_command_refuses_a_bad_effect_with_exit_2(tmp_path: Path) -> None:
    path = write(tmp_path, '[[effects]]\nname = "no_such_effect"\n')
    runner = CliRunner()
    for args in (["simulate", "--config", path, "--duration", "0.1", "--out", tmp_path / "s"],
                 ["sweep", "--rig", path, "--out", tmp_path / "w"]):
        done = runner.invoke(app, [str(a) for a in args])
        assert done.exit_code == 2, done.output
        assert "effects.0.name: unknown effect 'no_such_effect'" in done.output
        assert done.exception is None or isinstance(done.exception, SystemExit)
    with pytest.raises(ConfigError, match=r"effects\.0\.name"):
        plant_model(PlantConfig(rig_config=path))


def test_twins_and_simulate_take_an_identified_config(tmp_path: Path) -> None:
    path = write(tmp_path, SATURATING)
    plant = plant_model(PlantConfig(rig_config=path, supply_voltage_v=6.0))
    assert plant.values["solenoid.saturation"] == 0.004
    assert plant.values["supply.voltage"] == 6.0
    # rig simulate on it is the plain config with the effect added by hand, not the plain one.
    plain = write(tmp_path, 'name = "x"\n', "plain.toml")
    runs = {"config": (path,), "by hand": (plain, "--effect", "magnetic_saturation:"
                                           "saturation=0.004"), "plain": (plain,)}
    y = {}
    for label, (config, *extra) in runs.items():
        done = CliRunner().invoke(app, ["simulate", "--config", str(config), "--duration", "1",
                                        *extra, "--out", str(tmp_path / label)])
        assert done.exit_code == 0, done.output
        y[label] = np.load(tmp_path / label / "simulation.npz")["y"]
    np.testing.assert_array_equal(y["config"], y["by hand"])
    assert np.max(np.abs(y["config"] - y["plain"])) > 1e-4


def test_config_fields_are_the_inverse_of_from_config() -> None:
    """Each model value `CONFIG_FIELDS` names moves when (and only when) its field does."""
    base = RigConfig()
    model = RigModel.from_config(base)
    assert config_with_values(base, {k: model.values[k] for k in CONFIG_FIELDS}) == base
    for name in CONFIG_FIELDS:
        nudged = config_with_values(base, {name: model.values[name] * 1.01 + 1e-6})
        changed = {k for k, v in RigModel.from_config(nudged).values.items()
                   if v != model.values[k]}
        assert changed == {name}, name


def test_written_configs_load_back_equal(tmp_path: Path) -> None:
    config = RigConfig(effects=(EffectConfig(name="drag_theta", parameters={
        "coefficient": 1.5e-6}),))
    path = write(tmp_path, rig_config_toml(config, "a header"))
    assert load_rig(path) == config
