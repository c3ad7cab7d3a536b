// softik motor board: the softik serial protocol (COBS frames, CRC-16/CCITT-FALSE, sequence
// numbers) driving NUM_MOTORS steppers through STEP/DIR drivers with AccelStepper.
// Byte layouts: docs/serial-protocol.md. The Python side is pipeline/rig/board/protocol.py;
// tests/test_board_protocol.py checks that the constants below match it.

#include <AccelStepper.h>

#define NUM_MOTORS 2
#define FW_MAJOR 1
#define FW_MINOR 0
#define BAUD 115200
#define BEACON_MS 250  // READY is repeated this often until the host's first valid frame
#define MAX_FRAME 64  // longest encoded frame: configure with 2 motors is 47 bytes

#define CRC16_POLY 0x1021
#define CRC16_INIT 0xFFFF

#define KIND_HELLO 0x01
#define KIND_CONFIGURE 0x02
#define KIND_MOVE_TO 0x03
#define KIND_STATE 0x04
#define KIND_STOP 0x05
#define KIND_ACK 0x80
#define KIND_NACK 0x81
#define KIND_READY 0x82

#define ERR_BAD_CRC 0x01
#define ERR_BAD_FRAME 0x02
#define ERR_UNKNOWN_COMMAND 0x03
#define ERR_BAD_LENGTH 0x04
#define ERR_OUT_OF_LIMITS 0x05
#define ERR_NOT_CONFIGURED 0x06
#define ERR_BUSY 0x07

// STEP, DIR and ENABLE pins per motor (a CNC shield: X and Y axes, shared enable on pin 8).
const uint8_t STEP_PIN[NUM_MOTORS] = {2, 3};
const uint8_t DIR_PIN[NUM_MOTORS] = {5, 6};
const uint8_t ENABLE_PIN = 8;  // active low

AccelStepper motor[NUM_MOTORS] = {
  AccelStepper(AccelStepper::DRIVER, STEP_PIN[0], DIR_PIN[0]),
  AccelStepper(AccelStepper::DRIVER, STEP_PIN[1], DIR_PIN[1]),
};

int32_t minSteps[NUM_MOTORS], maxSteps[NUM_MOTORS];
bool configured = false;

uint8_t rx[MAX_FRAME];      // encoded bytes of the frame being received
uint16_t rxLen = 0;
uint8_t body[MAX_FRAME];    // decoded frame: seq, kind, payload, crc
uint8_t reply[MAX_FRAME];   // decoded reply being built
uint8_t wire[MAX_FRAME + 2];
uint8_t lastWire[MAX_FRAME + 2];  // encoded reply to the last executed command, for retries
uint16_t lastWireLen = 0;
int16_t lastSeq = -1;       // -1: nothing executed since reset
bool contacted = false;     // a valid frame has arrived since reset: stop announcing READY
uint32_t lastBeacon = 0;

uint16_t crc16(const uint8_t *data, uint16_t n) {
  uint16_t crc = CRC16_INIT;
  for (uint16_t i = 0; i < n; i++) {
    crc ^= (uint16_t)data[i] << 8;
    for (uint8_t b = 0; b < 8; b++) crc = (crc & 0x8000) ? (crc << 1) ^ CRC16_POLY : crc << 1;
  }
  return crc;
}

// COBS encode n bytes of src into dst; returns the encoded length (no delimiter).
uint16_t cobsEncode(const uint8_t *src, uint16_t n, uint8_t *dst) {
  uint16_t code = 0, out = 1;
  uint8_t run = 1;
  for (uint16_t i = 0; i < n; i++) {
    if (src[i] == 0) {
      dst[code] = run; code = out++; run = 1;
    } else {
      dst[out++] = src[i];
      if (++run == 0xFF) { dst[code] = run; code = out++; run = 1; }
    }
  }
  dst[code] = run;
  return out;
}

// COBS decode n bytes of src into dst; returns the decoded length, or -1 if malformed.
int16_t cobsDecode(const uint8_t *src, uint16_t n, uint8_t *dst) {
  uint16_t i = 0, out = 0;
  while (i < n) {
    uint8_t code = src[i];
    if (code == 0 || i + code > n) return -1;
    for (uint8_t k = 1; k < code; k++) {
      if (src[i + k] == 0) return -1;
      dst[out++] = src[i + k];
    }
    i += code;
    if (code < 0xFF && i < n) dst[out++] = 0;
  }
  return out;
}

int32_t getI32(const uint8_t *p) { return (int32_t)((uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24); }
void putI32(uint8_t *p, int32_t v) { for (uint8_t k = 0; k < 4; k++) p[k] = (uint8_t)((uint32_t)v >> (8 * k)); }

// Frame reply[0..n) (seq, kind, payload), add the CRC, encode into wire; returns the wire length.
uint16_t sealReply(uint16_t n) {
  uint16_t crc = crc16(reply, n);
  reply[n] = crc >> 8;
  reply[n + 1] = crc & 0xFF;
  uint16_t len = cobsEncode(reply, n + 2, wire);
  wire[len++] = 0;
  return len;
}

void sendSimple(uint8_t seq, uint8_t kind, int16_t code) {
  reply[0] = seq; reply[1] = kind;
  uint16_t n = 2;
  if (code >= 0) reply[n++] = (uint8_t)code;
  uint16_t len = sealReply(n);
  Serial.write(wire, len);
}

bool anyMoving() {
  for (uint8_t i = 0; i < NUM_MOTORS; i++) if (motor[i].distanceToGo() != 0) return true;
  return false;
}

// Execute one command; builds reply[] and returns its decoded length (before the CRC).
uint16_t execute(uint8_t seq, uint8_t kind, const uint8_t *payload, uint16_t n) {
  reply[0] = seq; reply[1] = KIND_ACK;
  uint16_t len = 2;
  switch (kind) {
    case KIND_HELLO:
      reply[len++] = FW_MAJOR; reply[len++] = FW_MINOR; reply[len++] = NUM_MOTORS;
      return len;
    case KIND_STATE:
      reply[len++] = anyMoving() ? 1 : 0;
      reply[len++] = NUM_MOTORS;
      for (uint8_t i = 0; i < NUM_MOTORS; i++, len += 4) putI32(reply + len, (int32_t)motor[i].currentPosition());
      return len;
    case KIND_STOP:
      for (uint8_t i = 0; i < NUM_MOTORS; i++) motor[i].stop();
      return len;
    case KIND_CONFIGURE:
      if (n != 1 + 20 * NUM_MOTORS || payload[0] != NUM_MOTORS) break;
      if (anyMoving()) { reply[1] = KIND_NACK; reply[len++] = ERR_BUSY; return len; }
      for (uint8_t i = 0; i < NUM_MOTORS; i++) {
        const uint8_t *m = payload + 1 + 20 * i;
        minSteps[i] = getI32(m);
        maxSteps[i] = getI32(m + 4);
        motor[i].setMaxSpeed((float)(uint32_t)getI32(m + 8));
        motor[i].setAcceleration((float)(uint32_t)getI32(m + 12));
        motor[i].setCurrentPosition(getI32(m + 16));
      }
      configured = true;
      return len;
    case KIND_MOVE_TO:
      if (n != 1 + 4 * NUM_MOTORS || payload[0] != NUM_MOTORS) break;
      if (!configured) { reply[1] = KIND_NACK; reply[len++] = ERR_NOT_CONFIGURED; return len; }
      for (uint8_t i = 0; i < NUM_MOTORS; i++) {
        int32_t p = getI32(payload + 1 + 4 * i);
        if (p < minSteps[i] || p > maxSteps[i]) { reply[1] = KIND_NACK; reply[len++] = ERR_OUT_OF_LIMITS; return len; }
      }
      for (uint8_t i = 0; i < NUM_MOTORS; i++) motor[i].moveTo(getI32(payload + 1 + 4 * i));
      return len;
    default:
      reply[1] = KIND_NACK; reply[len++] = ERR_UNKNOWN_COMMAND;
      return len;
  }
  reply[1] = KIND_NACK; reply[len++] = ERR_BAD_LENGTH;
  return len;
}

void handleFrame() {
  int16_t n = cobsDecode(rx, rxLen, body);
  if (n < 4) { sendSimple(0, KIND_NACK, ERR_BAD_FRAME); return; }
  uint16_t crc = ((uint16_t)body[n - 2] << 8) | body[n - 1];
  if (crc16(body, n - 2) != crc) { sendSimple(body[0], KIND_NACK, ERR_BAD_CRC); return; }
  uint8_t seq = body[0];
  contacted = true;
  if (seq == lastSeq) { Serial.write(lastWire, lastWireLen); return; }  // a retry: never execute twice
  uint16_t len = sealReply(execute(seq, body[1], body + 2, n - 4));
  memcpy(lastWire, wire, len);
  lastWireLen = len;
  lastSeq = seq;
  Serial.write(wire, len);
}

void setup() {
  pinMode(ENABLE_PIN, OUTPUT);
  digitalWrite(ENABLE_PIN, LOW);
  for (uint8_t i = 0; i < NUM_MOTORS; i++) {
    motor[i].setMaxSpeed(800);
    motor[i].setAcceleration(4000);
  }
  Serial.begin(BAUD);
}

void sendReady() {
  reply[0] = 0; reply[1] = KIND_READY;
  reply[2] = FW_MAJOR; reply[3] = FW_MINOR; reply[4] = NUM_MOTORS;
  uint16_t len = sealReply(5);
  Serial.write(wire, len);
  lastBeacon = millis();
}

void loop() {
  if (!contacted && millis() - lastBeacon >= BEACON_MS) sendReady();
  for (uint8_t i = 0; i < NUM_MOTORS; i++) motor[i].run();  // at most one step per call
  while (Serial.available()) {
    uint8_t b = Serial.read();
    if (b == 0) {
      if (rxLen) handleFrame();
      rxLen = 0;
    } else if (rxLen < MAX_FRAME) {
      rx[rxLen++] = b;
    } else {
      rxLen = 0;  // overlong: drop it; the host times out and retries
    }
  }
}
