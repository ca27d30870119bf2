"""What the operator does by hand, asked for on the terminal: setting the variac (the answer is
recorded as the voltage set), and flicking the pendulum (the prompt's time is recorded). The
variac is a `drivers.interfaces.SupplyVoltage` whose other end is a person."""

from __future__ import annotations

from collections.abc import Callable
from typing import IO


class OperatorGone(RuntimeError):
    """Nobody answered a prompt (the input closed)."""


class VariacSupply:
    """Asks the operator to set the variac; the voltage they read (or, on a bare Enter, the one
    asked for) is what `set_voltage` returns."""

    def __init__(self, answers: IO[str], ask: Callable[[str], None]) -> None:
        self.answers = answers
        self.ask = ask
        self._volts: float | None = None

    def open(self) -> None:
        """A person needs no connection."""

    def close(self) -> None:
        """Nothing to release."""

    def identify(self) -> str:
        return "variac (set by hand)"

    def set_voltage(self, volts: float) -> float:
        self.ask(
            f"[bold]Set the variac to {volts:g} V[/], then press Enter "
            "(or type the voltage you read on the meter, then Enter):"
        )
        while True:
            line = self.answers.readline()
            if not line:
                raise OperatorGone(f"no answer when asked to set the variac to {volts:g} V")
            text = line.strip().removesuffix("V").strip()
            if not text:
                self._volts = volts
                return volts
            try:
                self._volts = float(text)
                return self._volts
            except ValueError:
                self.ask(f"'{line.strip()}' is not a voltage; type e.g. {volts:g} or just Enter:")

    def voltage(self) -> float:
        if self._volts is None:
            raise RuntimeError("the variac has not been set in this campaign yet")
        return self._volts


def flick_prompt(rad_s: float) -> str:
    """What the operator is asked to do (the config's flick in words)."""
    if rad_s < 10:
        how = "a nudge"
    elif rad_s < 20:
        how = "a swing"
    elif rad_s < 30:
        how = "just over the top"
    else:
        how = "a firm spin"
    return f"FLICK THE PENDULUM NOW: {how} (about {rad_s:g} rad/s)"
