// rig_encoder: AEAT-6012 angle + relay switching signal, streamed as CRC-checked binary frames.
// Protocol "rigenc-v1" (see ../README.md): 14-byte little-endian frames at 1 000 000 baud,
// one frame per schedule slot of 500 us (2 kHz).
//
//   offset size field
//        0    2 sync 0xA5 0x5A
//        2    4 seq: schedule slot number since boot (a slot the loop missed leaves a gap)
//        6    4 t_us: micros() when the encoder was read (wraps every 2^32 us = 71.6 min)
//       10    2 bits 0-11 AEAT-6012 count (0..4095), bits 12-14 zero, bit 15 switching (A3)
//       12    2 CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF) over bytes 0..11
//
// Wiring as the thesis rig (table A.7): CSn = 4, CLK = 7, DO = 8, switching signal on A3.
// Pins are driven through the port registers (PD4, PD7, PB0) because digitalWrite takes about
// 4 us per call, which would make the 12-bit read alone take about 150 us.

#include <util/crc16.h>

const uint8_t PIN_CSN = 4;   // PD4
const uint8_t PIN_CLK = 7;   // PD7
const uint8_t PIN_DO = 8;    // PB0
const uint8_t PIN_SWITCHING = A3;

const uint32_t BAUD = 1000000UL;        // exact on a 16 MHz Uno (U2X, UBRR = 1)
const uint32_t PERIOD_US = 500UL;       // 2 kHz; 14 bytes per frame use 28 % of the line
const int SWITCHING_THRESHOLD = 512;    // A3 reads 0 when off, about 1023 when on
const uint16_t AEAT_POWER_UP_MS = 60;   // t_CF is 20 or 50 ms (datasheet copy ambiguous)

const uint8_t FRAME_LENGTH = 14;
const uint8_t SYNC_0 = 0xA5;
const uint8_t SYNC_1 = 0x5A;

uint32_t seq = 0;
uint32_t next_slot_us = 0;

// Clock 12 bits out of the AEAT-6012, MSB first (datasheet Fig. 2, note 2): CSn low for at
// least t_CLKFE = 500 ns, then per bit CLK low for T_CLK/2 >= 500 ns, CLK high, wait
// T_DOvalid = 375 ns, sample DO. CSn high ends the frame.
uint16_t readAeat12() {
  uint16_t value = 0;
  PORTD &= ~_BV(PD4);
  delayMicroseconds(1);
  for (uint8_t bit = 0; bit < 12; bit++) {
    PORTD &= ~_BV(PD7);
    delayMicroseconds(1);
    PORTD |= _BV(PD7);
    delayMicroseconds(1);
    value = (value << 1) | (PINB & _BV(PB0) ? 1 : 0);
  }
  PORTD |= _BV(PD4);
  return value & 0x0FFF;
}

void putLe16(uint8_t *out, uint16_t value) {
  out[0] = value & 0xFF;
  out[1] = value >> 8;
}

void putLe32(uint8_t *out, uint32_t value) {
  for (uint8_t i = 0; i < 4; i++) {
    out[i] = (value >> (8 * i)) & 0xFF;
  }
}

void sendFrame(uint32_t slot, uint32_t t_us, uint16_t count, bool switching) {
  uint8_t frame[FRAME_LENGTH];
  frame[0] = SYNC_0;
  frame[1] = SYNC_1;
  putLe32(frame + 2, slot);
  putLe32(frame + 6, t_us);
  putLe16(frame + 10, (count & 0x0FFF) | (switching ? 0x8000 : 0));
  uint16_t crc = 0xFFFF;
  for (uint8_t i = 0; i < FRAME_LENGTH - 2; i++) {
    crc = _crc_xmodem_update(crc, frame[i]);
  }
  putLe16(frame + 12, crc);
  Serial.write(frame, FRAME_LENGTH);
}

void setup() {
  pinMode(PIN_CSN, OUTPUT);
  pinMode(PIN_CLK, OUTPUT);
  pinMode(PIN_DO, INPUT_PULLUP);  // DO is tristate between frames
  digitalWrite(PIN_CLK, HIGH);    // idle CLK = 1, CSn = 1 (public drivers, docs/instruments.md §3.2)
  digitalWrite(PIN_CSN, HIGH);
  Serial.begin(BAUD);
  delay(AEAT_POWER_UP_MS);
  next_slot_us = micros();
}

void loop() {
  uint32_t now = micros();
  if ((int32_t)(now - next_slot_us) < 0) {
    return;
  }
  // Slots that passed while we were late are skipped, not sent late: the gap shows in seq.
  uint32_t missed = (now - next_slot_us) / PERIOD_US;
  seq += missed;
  next_slot_us += (missed + 1) * PERIOD_US;

  uint32_t t_us = micros();
  uint16_t count = readAeat12();
  bool switching = analogRead(PIN_SWITCHING) >= SWITCHING_THRESHOLD;
  sendFrame(seq, t_us, count, switching);
  seq++;
}
