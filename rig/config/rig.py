"""The rig's physical parameters (docs/model.md), one TOML file per set-up in `configs/`.

All values are SI (kg, m, s, N, H, Ω, V) except the subtended angle, which the lab quotes in
degrees and is named so. Every field says where its default comes from and how sure it is;
`uncertain=True` in a field's extra marks the values the identification work must settle.

A config may also carry effects beyond model.md (`[[effects]]`: a name from the effect
library, `rig/identify/README.md`, and its parameters) and, when `rig identify` wrote it,
where each fitted value came from (`[identification]`). The effect names and their
parameters' bounds are checked where the model is built (`rig.identify.effects.configured`):
this package may not import the library."""

from __future__ import annotations

import math
from pathlib import Path

from pydantic import Field

from rig.config.loading import StrictModel, load_toml_config


def _uncertain(description: str) -> dict[str, object]:
    return {"description": description, "json_schema_extra": {"uncertain": True}}


class Pendulums(StrictModel):
    """Two pendulums fixed at a subtended angle 2φ on one shaft (thesis 6.2.2)."""

    m1: float = Field(0.0178, gt=0, le=1.0, description="mass of pendulum 1 [kg], measured")
    m2: float = Field(0.01926, gt=0, le=1.0, description="mass of pendulum 2 [kg], measured")
    l1: float = Field(0.034, gt=0, le=0.5, description="pivot to centre of mass 1 [m]")
    l2: float = Field(0.038, gt=0, le=0.5, description="pivot to centre of mass 2 [m]")
    j1: float = Field(1.6314e-5, ge=0, le=1e-2, description="inertia of 1 about its CoM [kg m²]")
    j2: float = Field(1.8073e-5, ge=0, le=1e-2, description="inertia of 2 about its CoM [kg m²]")
    subtended_angle_deg: float = Field(
        45.0, ge=0, le=180, description="2φ, angle between the two pendulums [degrees]"
    )

    @property
    def half_angle_rad(self) -> float:
        return math.radians(self.subtended_angle_deg) / 2


class Support(StrictModel):
    """The spring-suspended support that moves vertically, and the conductor fixed to it."""

    mass_support: float = Field(1.612, gt=0, le=50, description="Mp [kg], measured")
    mass_conductor: float = Field(0.376, gt=0, le=10, description="Mb [kg], measured")
    stiffness: float = Field(
        277.8, gt=0, le=1e5, description="k, three springs of 92.6 N/m in parallel [N/m]"
    )


class Friction(StrictModel):
    """Linear damping plus Coulomb friction on each axis (free-decay fits, thesis 6.2.2)."""

    c_theta: float = Field(0.902e-5, ge=0, le=1.0, description="cθ, viscous [N m s/rad]")
    sigma_theta: float = Field(
        4.2e-5,
        ge=0,
        le=1.0,
        **_uncertain("σθ, Coulomb torque [N m]; the thesis fit 1.8e-3 stops any rotation"),
    )
    c_y: float = Field(0.2793, ge=0, le=100, description="cy, viscous [N s/m]")
    sigma_y: float = Field(0.195, ge=0, le=50, description="σy, Coulomb force [N]")


class Solenoid(StrictModel):
    """Inductance against the gap s = s0 − y: L(s) = L0 + A/(B√(π/2))·exp(−2(s/B)²) (eq. 5.22)."""

    l0: float = Field(1.9e-3, gt=0, le=1.0, description="L0, inductance far out [H]")
    a: float = Field(
        3.04e-4, ge=0, le=1.0, **_uncertain("A, Gaussian area [H m]; thesis fit 2.8e-5")
    )
    b: float = Field(0.0373, gt=0, le=0.5, **_uncertain("B, Gaussian width [m]; thesis fit 0.01"))
    gap_at_rest: float = Field(
        0.0344, ge=0, le=0.1, **_uncertain("s0, gap to the fully-in position at y = 0 [m]; unknown")
    )


class Circuit(StrictModel):
    """Mains-fed RL circuit switched by a solid-state relay."""

    resistance: float = Field(
        0.582, gt=0, le=1e4, **_uncertain("R [Ω]; the thesis quotes 0.46–4.5, 25 and 4980")
    )
    supply_voltage: float = Field(14.0, ge=0, le=60, description="Vs, amplitude of V(t) [V]")
    mains_frequency: float = Field(50.0, gt=0, le=1000, description="mains frequency [Hz]")


class Stop(StrictModel):
    """The solenoid's closed end: a stiff contact that can only push (eq. 5.17)."""

    position: float = Field(
        0.0224, gt=0, le=0.05, **_uncertain("y_imp, support height where it hits [m]; unknown")
    )
    stiffness: float = Field(
        2.0e5, gt=0, le=1e9, **_uncertain("k_imp, contact stiffness [N/m]; unknown")
    )
    damping: float = Field(
        60.0, ge=0, le=1e6, **_uncertain("c_imp, contact damping [N s/m]; unknown")
    )


class EffectConfig(StrictModel):
    """One effect of the library added to the model, in the order given."""

    name: str = Field(description="the effect's stable name, e.g. magnetic_saturation")
    parameters: dict[str, float] = Field(
        default_factory=dict,
        description="its own parameters by local name (e.g. saturation); those left out take "
        "the library's defaults",
    )


class Fitted(StrictModel):
    """Where an identified value came from."""

    stderr: float = Field(ge=0, description="its standard error, in its unit")
    unit: str = ""
    step: int = Field(ge=1, description="the identification step that set it (steps, from 1)")
    experiment: str = Field(description="free-decay, free-vibration or driven")
    sessions: tuple[str, ...] = Field(description="the sessions it was fitted to")


class SessionValue(StrictModel):
    """A value each session has its own of (a mains phase, a sensor zero): not the rig's,
    kept so that a session can be simulated as it ran."""

    value: float
    stderr: float = Field(ge=0)
    unit: str = ""
    step: int = Field(ge=1)


class IdentificationStep(StrictModel):
    """One `rig identify` run that wrote or updated this config."""

    experiment: str
    sessions: tuple[str, ...]
    report: str = Field(description="its report.json, relative to this file")
    started_from: str = Field(description="the rig config it started from")
    effects_added: tuple[str, ...] = ()
    changed: tuple[str, ...] = Field((), description="the fields it fitted")


class IdentificationRecord(StrictModel):
    """Written by `rig identify --report DIR` into DIR/rig.toml: which step fitted which
    value, with its standard error. A field is named as in this file (`solenoid.a`,
    `friction.c_theta`), an effect's parameter as `effects.NAME.PARAMETER`. The fields in
    `not_informed` no step could tell: they are as in the config the first step started
    from."""

    steps: tuple[IdentificationStep, ...] = ()
    fitted: dict[str, Fitted] = Field(default_factory=dict)
    not_informed: tuple[str, ...] = ()
    session_values: dict[str, SessionValue] = Field(
        default_factory=dict, description="by name[session], e.g. supply.phase[5V]"
    )


class RigConfig(StrictModel):
    """A whole rig set-up. Sections may be omitted; omitted values take the thesis defaults."""

    name: str = Field("thesis rig", description="a label for reports and recordings")
    gravity: float = Field(9.81, gt=0, le=20, description="g [m/s²]")
    pendulums: Pendulums = Pendulums()
    support: Support = Support()
    friction: Friction = Friction()
    solenoid: Solenoid = Solenoid()
    circuit: Circuit = Circuit()
    stop: Stop = Stop()
    effects: tuple[EffectConfig, ...] = Field(
        (), description="effects of the library beyond model.md, applied in this order"
    )
    identification: IdentificationRecord | None = Field(
        None, description="where the values came from, when rig identify wrote this file"
    )


def load_rig_config(path: str | Path) -> RigConfig:
    return load_toml_config(path, RigConfig)
