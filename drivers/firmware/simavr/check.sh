#!/usr/bin/env bash
# Run both encoder sketches on simavr's ATmega328P at 16 MHz, with a simulated AEAT-6012
# (position +7 counts per read, MSB first on DO) and a switching voltage on A3 that toggles
# every 40 reads (harness.c), and decode their UART output with the host decoders:
#   rig_encoder.ino (rigenc-v1) for 0.3 s, legacy_a7.ino (thesis table A.7) for LEGACY_S s
#   (default 70: across the 32.768 s and 65.536 s turns of its 16-bit tix; about a minute).
# Needs (Debian): gcc-avr avr-libc arduino-core-avr libsimavr-dev.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
repo="$(cd "$here/../../.." && pwd)"
legacy_s="${LEGACY_S:-70}"
core=/usr/share/arduino/hardware/arduino/avr/cores/arduino
variant=/usr/share/arduino/hardware/arduino/avr/variants/standard
build="$(mktemp -d)"
trap 'rm -rf "$build"' EXIT
flags=(-mmcu=atmega328p -DF_CPU=16000000L -DARDUINO=10807 -DARDUINO_AVR_UNO -DARDUINO_ARCH_AVR
       -Os -ffunction-sections -fdata-sections -I"$core" -I"$variant")
cxx=(-std=gnu++11 -fno-exceptions -fno-threadsafe-statics)
cd "$build"
mkdir core
for f in "$core"/*.c; do avr-gcc "${flags[@]}" -c "$f" -o "core/$(basename "$f").o"; done
for f in "$core"/*.S; do avr-gcc "${flags[@]}" -x assembler-with-cpp -c "$f" -o "core/$(basename "$f").o"; done
for f in "$core"/*.cpp; do
  [ "$(basename "$f")" = WString.cpp ] && continue  # unused, and Debian's copy needs C++17
  avr-g++ "${flags[@]}" "${cxx[@]}" -c "$f" -o "core/$(basename "$f").o"
done
gcc -O2 "$here/harness.c" -o harness -lsimavr

# build NAME SKETCH [PROTOTYPES]: what the Arduino IDE does, minus its prototype generator.
build() {
  { echo '#include <Arduino.h>'; echo "${3:-}"; cat "$2"; } > "$1.cpp"
  avr-g++ "${flags[@]}" "${cxx[@]}" -Wall -c "$1.cpp" -o "$1.o"
  avr-gcc -mmcu=atmega328p -Os -Wl,--gc-sections "$1.o" core/*.o -o "$1.elf"
  avr-size "$1.elf"
}
build rig_encoder "$here/../rig_encoder/rig_encoder.ino"
build legacy "$here/../legacy_a7/legacy_a7.ino" 'unsigned int readSensor();'
./harness rig_encoder.elf rigenc.bin 0.3
./harness legacy.elf legacy.txt "$legacy_s"

PYTHONPATH="$repo" python3 - rigenc.bin legacy.txt <<'PY'
import sys

import numpy as np

from drivers.encoder.legacy import LegacyLineDecoder
from drivers.encoder.rigenc import RigEncDecoder


def positions(read: np.ndarray) -> np.ndarray:
    """The simulated AEAT's 12-bit position at each read (setup's CSn high counts as one)."""
    return (100 + 7 * (read + 1)) % 4096


def runs_of_40(switching: np.ndarray) -> bool:
    edges = np.flatnonzero(np.diff(switching.astype(int)) != 0)
    return len(edges) > 2 and set(np.diff(edges)) == {40}


decoder = RigEncDecoder()
frames = decoder.feed(open(sys.argv[1], "rb").read())
dt = np.diff(np.round(frames.device_time_s * 1e6))
print(f"rigenc-v1: {len(frames)} frames, dropped {frames.dropped}, CRC failures"
      f" {decoder.crc_failures}, period {dt.mean():.1f} us ({dt.min():.0f}..{dt.max():.0f})")
assert len(frames) > 400 and frames.dropped == 0 and decoder.crc_failures == 0
assert np.array_equal(frames.counts, positions(frames.sequence)), "12-bit counts"
assert abs(dt.mean() - 500) < 2, "slots must be 500 us apart"
assert runs_of_40(frames.switching), "the switching bit must follow A3"

data = open(sys.argv[2], "rb").read()
decoder = LegacyLineDecoder()
lines = decoder.feed(data)
sent = data.count(b"\n")
step = np.diff(lines.device_time_s) * 1000
print(f"legacy-a7: {sent} lines, {len(lines)} decoded, dropped {lines.dropped},"
      f" {lines.device_time_s[-1]:.3f} s, steps {step.min():.0f}..{step.max():.0f} ms")
assert len(lines) == sent - 1 and lines.dropped == 0  # all but the last (held back)
assert np.array_equal(lines.counts, positions(lines.sequence) >> 2), "top 10 of 12 bits"
assert 1 <= step.min() and step.max() <= 6, "device time must run on steadily"
assert runs_of_40(lines.switching), "the switching signal must follow A3"
print("firmware OK")
PY
