"""Wire-level twins of the rig's instruments on real transports (pseudo-terminals, a VISA TCP
socket), backed by the rig model through `sim_devices.plant`; see sim_devices/README.md."""

from sim_devices.config import (
    Drop,
    Fault,
    Garbage,
    Reset,
    SensorError,
    Silent,
    TwinsConfig,
    Unplug,
    UsbLatency,
    load_twins_config,
)
from sim_devices.twin_process import TwinProcess, TwinProcessError
from sim_devices.twin_rig import TwinError, TwinRig, TwinTruth

__all__ = [
    "Drop",
    "Fault",
    "Garbage",
    "Reset",
    "SensorError",
    "Silent",
    "TwinError",
    "TwinProcess",
    "TwinProcessError",
    "TwinRig",
    "TwinTruth",
    "TwinsConfig",
    "Unplug",
    "UsbLatency",
    "load_twins_config",
]
