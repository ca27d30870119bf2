"""All streams on one clock: each device's own clock is mapped onto the host clock (offset and
drift, with the transport latency taken out), online for the live view and offline over the
whole session. Raw device and receive times are always kept (LSL's policy) so the offline fit
can be redone.

Typical use in a session (per batch from a driver)::

    encoder_clock = OnlineClockSync(transport_delay_s=frame_bytes * byte_time_s(baud))
    sync_ns = encoder_clock.update(batch.device_time_s, batch.host_time_ns)

    laser_clock = OnlineSampleClock(nominal_rate_hz=2500.0,
                                    transport_delay_s=2 * byte_time_s(115200))
    arrival = grouped_arrival_times_ns(batch.host_time_ns, batch.byte_offset, 2,
                                       byte_time_s(115200))
    device_time_s, sync_ns = laser_clock.update(arrival, batch.dropped)

A counter-less stream whose decoder lost count (noise replaced an unknown number of values,
or the port was reopened): `SlotResync(period, laser_clock).update(index, receive_ns,
resync)` reads the slots lost off the step in the receive-minus-device offset and returns the
placed samples (what the session recorder does for the laser).

Offline: `fit_clock(device_s, receive_ns)` and `fit_sample_clock(arrival_ns, rate)`.
"""

from rig.sync.clock_fit import ClockFit, ClockSegment, fit_clock, segment_starts
from rig.sync.counters import (
    ARDUINO_MICROS_MODULUS,
    ARDUINO_MILLIS_MODULUS,
    CounterUnwrapper,
    LegacySketchClock,
)
from rig.sync.envelope import Line, envelope_line, huber_line
from rig.sync.online import OnlineClockSync
from rig.sync.sample_clock import OnlineSampleClock, SampleClockFit, fit_sample_clock
from rig.sync.serial_timing import arrival_times_ns, byte_time_s, grouped_arrival_times_ns
from rig.sync.slots import Settled, SlotResync

__all__ = [
    "ARDUINO_MICROS_MODULUS",
    "ARDUINO_MILLIS_MODULUS",
    "ClockFit",
    "ClockSegment",
    "CounterUnwrapper",
    "LegacySketchClock",
    "Line",
    "OnlineClockSync",
    "OnlineSampleClock",
    "SampleClockFit",
    "Settled",
    "SlotResync",
    "arrival_times_ns",
    "byte_time_s",
    "envelope_line",
    "fit_clock",
    "fit_sample_clock",
    "grouped_arrival_times_ns",
    "huber_line",
    "segment_starts",
]
