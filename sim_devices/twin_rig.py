"""All three twins and the plant, started together in-process (threads) from a twins config:
`with TwinRig(config, speed=10.0) as twins:` gives `twins.encoder_port`, `twins.laser_port`,
`twins.awg_resource` for the drivers, `twins.supply` (the programmable supply the plant takes
its voltage from), `twins.inject(fault)` and `twins.truth()`."""

from __future__ import annotations

import shutil
import tempfile
import time
from dataclasses import dataclass, replace
from pathlib import Path
from types import TracebackType

import numpy as np

from rig.config.rig import RigConfig
from rig.model import RigModel
from sim_devices.arduino import ArduinoTwin
from sim_devices.clock import PlantClock
from sim_devices.config import Fault, PlantConfig, TwinsConfig
from sim_devices.faults import FaultSchedule
from sim_devices.ild1700 import Ild1700Twin
from sim_devices.plant import Plant, PlantTruth
from sim_devices.serial_link import LinkCounters
from sim_devices.supply import SupplyTwin
from sim_devices.wavetek75 import GeneratorState, Wavetek75Twin


@dataclass
class TwinTruth:
    plant: PlantTruth
    encoder: dict[str, np.ndarray]  # per sample: t_sample, theta, counts, switching, ...
    laser: dict[str, np.ndarray]  # per measurement: t_sample, y, digits, sent, device_time_s
    generator: GeneratorState
    encoder_boots: list[float]  # plant times the encoder sketch (re)started


def plant_model(config: PlantConfig) -> RigModel:
    """The simulated rig: its parameters and effects (an identified rig config's too), the
    supply overrides, then the added effects."""
    from rig.identify.effects.configured import load_rig, rig_model

    rig = RigConfig() if config.rig_config is None else load_rig(config.rig_config)
    return rig_model(rig, config.supply_voltage_v, config.mains_frequency_hz, config.effects)


class TwinError(RuntimeError):
    """A twin's thread stopped with an error."""


class TwinRig:
    def __init__(
        self,
        config: TwinsConfig,
        speed: float | None = None,
        seed: int | None = None,
        run_dir: Path | None = None,
    ) -> None:
        """`speed` and `seed` override the config's; the ports' symlinks go in `run_dir`
        (default: a fresh temporary folder, removed at stop)."""
        self.config = config
        self.seed = config.seed if seed is None else seed
        self.clock = PlantClock(config.speed if speed is None else speed)
        plant_config = config.plant
        self.plant = Plant(plant_model(plant_config), plant_config, self.clock)
        self.faults = FaultSchedule(config.faults)
        self._own_dir = run_dir is None
        self.run_dir = Path(tempfile.mkdtemp(prefix="rig-twins-")) if run_dir is None else run_dir
        self.run_dir.mkdir(parents=True, exist_ok=True)
        step, keep = plant_config.step_s, plant_config.truth_keep_s
        self.encoder = ArduinoTwin(
            config.encoder,
            self.run_dir / "encoder",
            self.plant,
            self.faults,
            self.seed,
            step,
            keep,
        )
        self.laser = Ild1700Twin(
            config.laser, self.run_dir / "laser", self.plant, self.faults, self.seed, step, keep
        )
        self.awg = Wavetek75Twin(config.awg, self.plant, self.faults)
        self.supply = SupplyTwin(self.plant)  # the plant's supply amplitude, settable
        self._started = False

    # ------------------------------------------------------------------ life cycle
    def start(self) -> TwinRig:
        self.clock.start()
        self.plant.start()
        for twin in (self.encoder, self.laser, self.awg):
            twin.start()
        self._started = True
        return self

    def stop(self) -> None:
        for twin in (self.awg, self.laser, self.encoder):
            twin.stop()
        self.plant.stop()
        if self._own_dir:
            shutil.rmtree(self.run_dir, ignore_errors=True)
        self._started = False

    def __enter__(self) -> TwinRig:
        return self.start()

    def __exit__(
        self,
        kind: type[BaseException] | None,
        value: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.stop()

    # ------------------------------------------------------------------ what programs use
    @property
    def encoder_port(self) -> str:
        """Serial port path of the Arduino (stable across unplug/replug)."""
        return self.encoder.port_path

    @property
    def laser_port(self) -> str:
        return self.laser.port_path

    @property
    def awg_resource(self) -> str:
        """VISA resource string of the generator, for pyvisa's `@py` backend."""
        return self.awg.resource

    def now(self) -> float:
        """Current plant time [s]."""
        return self.clock.now()

    def wait_until(self, plant_time: float) -> None:
        """Sleep until the plant clock reaches `plant_time`, checking the twins meanwhile;
        then the plant's truth covers it (however loaded the machine)."""
        while (delay := self.clock.wall_delay(plant_time)) > 0:
            time.sleep(min(delay, 0.05))
            self.check()
        self.plant.advance_to(plant_time)

    def inject(self, fault: Fault) -> Fault:
        """Schedule a fault; one meant for the past starts now. Returns it as scheduled."""
        return self.faults.add(fault, not_before=self.clock.now())

    def check(self) -> None:
        """Raise TwinError if the plant's or a twin's thread has died."""
        for twin in (self.plant, self.encoder, self.laser, self.awg):
            if twin.error is not None:
                raise TwinError(f"{type(twin).__name__} stopped: {twin.error!r}") from twin.error

    def line_counters(self) -> dict[str, LinkCounters]:
        """What each serial line did to the bytes: sent, dropped, inserted, cut, ..."""
        return {twin.device: replace(twin.link.counters) for twin in (self.encoder, self.laser)}

    def truth(self) -> TwinTruth:
        return TwinTruth(
            plant=self.plant.truth(),
            encoder=self.encoder.truth.arrays(),
            laser=self.laser.truth.arrays(),
            generator=self.awg.snapshot(),
            encoder_boots=list(self.encoder.boots),
        )
