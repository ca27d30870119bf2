"""How long after a sample its message's last byte has left the instrument: the part of the
transport delay that the host cannot see. The clock sync rests on the least-delayed samples,
so without it each stream would be mapped this much late, and two streams with different
delays would be offset from each other by the difference (for the new firmware and the laser
at 2.5 kHz about 0.28 ms, half the alignment target).

Taken from how each instrument sends: the firmware sources (drivers/firmware/), and for the
laser the measuring cycle (the value of an exposure goes out after it, UNCERTAIN: the pages of
the manual with the output timing were not found)."""

from __future__ import annotations

from drivers.encoder import EncoderConfig
from drivers.ild1700.config import ILD1700Config

BITS_PER_BYTE = 10  # 8N1

# rig_encoder.ino: micros() is read, then the 12-bit AEAT read (about 30 µs), analogRead(A3)
# (13 ADC clocks at 125 kHz: 104 µs) and the CRC, before Serial.write starts the frame.
RIGENC_SEND_AFTER_S = 150e-6
RIGENC_FRAME_BYTES = 14
# Table A.7: the sketch prints right after the AEAT read (about 120 µs), a line of about
# 20 characters ("m s tim count a3", CR LF and the stray space). Its device time is millis(),
# 1 ms steps, so this stream cannot be placed better than about half a millisecond anyway.
LEGACY_SEND_AFTER_S = 120e-6
LEGACY_LINE_BYTES = 20
ILD1700_VALUE_BYTES = {"binary": 2, "ascii": 6}


def encoder_delay_s(config: EncoderConfig, protocol: str) -> float:
    """From the encoder read to the last byte of its message on the wire [s]."""
    if protocol == "rigenc-v1":
        return RIGENC_SEND_AFTER_S + RIGENC_FRAME_BYTES * BITS_PER_BYTE / config.rigenc.baud
    return LEGACY_SEND_AFTER_S + LEGACY_LINE_BYTES * BITS_PER_BYTE / config.legacy.baud


def laser_delay_s(config: ILD1700Config) -> float:
    """From the laser's measurement to the last byte of its value on the wire [s]: one
    measuring cycle, then the value's bytes."""
    value_bytes = ILD1700_VALUE_BYTES[config.output]
    return 1.0 / config.measuring_rate_hz + value_bytes * BITS_PER_BYTE / config.baud
