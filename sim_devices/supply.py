"""The programmable supply's twin: the plant takes its supply amplitude from it.

No programmable supply has been chosen for the rig (today a variac is set by hand), so there is
no wire protocol to speak: this twin is the `drivers.interfaces.SupplyVoltage` interface itself,
in process, and a driver for a real supply will go behind the same Protocol. Setting it changes
the plant's supply amplitude from the plant's horizon on, as turning a supply mid-run would."""

from __future__ import annotations

from sim_devices.plant import Plant

IDENTITY = "programmable supply (twin)"


class SupplyTwin:
    def __init__(self, plant: Plant) -> None:
        self.plant = plant
        self.changes: list[tuple[float, float]] = []  # (plant time it took effect, volts)

    def open(self) -> None:
        """Nothing to connect: the twin lives beside the plant."""

    def close(self) -> None:
        """Nothing to release."""

    def identify(self) -> str:
        return IDENTITY

    def set_voltage(self, volts: float) -> float:
        if not 0.0 <= volts <= 60.0:
            raise ValueError(f"supply voltage {volts} V outside 0..60 V")
        self.changes.append((self.plant.set_supply_voltage(volts), volts))
        return self.voltage()

    def voltage(self) -> float:
        return self.plant.supply_voltage
