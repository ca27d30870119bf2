"""When each injected fault is active. Faults come from the config (scripted plant times) or
from `TwinRig.inject` at run time; a fault injected for a time already past starts now."""

from __future__ import annotations

import threading

from sim_devices.config import Fault


class FaultSchedule:
    def __init__(self, faults: tuple[Fault, ...] = ()) -> None:
        self._lock = threading.Lock()
        self._faults: list[Fault] = list(faults)

    def add(self, fault: Fault, not_before: float) -> Fault:
        """Schedule `fault`, moved to `not_before` if it was meant to start earlier; returns
        the fault as scheduled."""
        if fault.at_s < not_before:
            fault = fault.model_copy(update={"at_s": not_before})
        with self._lock:
            self._faults.append(fault)
        return fault

    def all(self) -> list[Fault]:
        with self._lock:
            return list(self._faults)

    def active(self, device: str, time: float, kind: str | None = None) -> list[Fault]:
        """Faults of `device` (and `kind`, if given) in force at plant time `time`."""
        with self._lock:
            return [
                fault
                for fault in self._faults
                if fault.device == device
                and (kind is None or fault.kind == kind)
                and fault.at_s <= time < fault.end_s
            ]

    def overlapping(self, device: str, after: float, until: float) -> list[Fault]:
        """Faults of `device` in force at some time in (after, until] (`in_force_during`)."""
        with self._lock:
            return [
                fault
                for fault in self._faults
                if fault.device == device and fault.in_force_during(after, until)
            ]

    def starting(self, device: str, kind: str, after: float, until: float) -> list[Fault]:
        """Faults of `device` and `kind` that start in (after, until], in time order."""
        with self._lock:
            found = [
                fault
                for fault in self._faults
                if fault.device == device and fault.kind == kind and after < fault.at_s <= until
            ]
        return sorted(found, key=lambda fault: fault.at_s)
