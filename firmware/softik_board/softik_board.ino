// softik motor board: the softik serial protocol (COBS frames, CRC-16/CCITT-FALSE, sequence
// numbers) driving NUM_MOTORS steppers through STEP/DIR drivers. Nothing beyond the Arduino core:
// the step generator below gives the trapezoidal profile of pipeline/rig/board/motion.py.
// Byte layouts: docs/serial-protocol.md. The Python side is pipeline/rig/board/protocol.py;
// tests/test_board_protocol.py checks that the constants below match it, and
// tests/test_firmware_sim.py runs this sketch in simavr (firmware/README.md).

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

#define DEFAULT_SPEED 800     // power-on cruise speed [steps/s] (the virtual board's)
#define DEFAULT_ACCEL 4000    // power-on acceleration [steps/s^2]

// One motor's trapezoidal move, as pipeline/rig/board/motion.py: accelerate at `accel` to at
// most `speed`, cruise, decelerate at `accel` onto the target. positions_at() rounds the
// travelled distance s(t) to whole steps, so step k (1..n) falls when s(t) = k - 1/2; stepTime()
// inverts s(t) there. Times are microseconds since the move began (float: 1 us resolution up to
// 16 s, 2 us to 33 s).
struct Axis {
  int32_t pos;           // step counter [steps]
  int8_t dir;            // +1 or -1
  uint32_t n, k;         // steps in this move, steps given so far
  float speed, accel;    // [steps/s], [steps/s^2]
  float vPeak, sAcc, tAcc, total;  // cruise speed reached, steps and time to reach it, duration [s]
  uint32_t t0, next;     // move start (micros()), time of step k + 1 since t0 [us]
};
Axis axis[NUM_MOTORS];

uint32_t stepTime(const Axis &m, uint32_t k) {
  float s = (float)k - 0.5f, t;
  if (s <= m.sAcc) t = sqrt(2.0f * s / m.accel);
  else if (s <= (float)m.n - m.sAcc) t = m.tAcc + (s - m.sAcc) / m.vPeak;
  else t = m.total - sqrt(2.0f * ((float)m.n - s) / m.accel);
  return (uint32_t)(t * 1e6f + 0.5f);
}

void moveTo(uint8_t i, int32_t target) {
  Axis &m = axis[i];
  int32_t d = target - m.pos;
  m.dir = d < 0 ? -1 : 1;
  m.n = (uint32_t)(d < 0 ? -d : d);
  m.k = 0;
  if (m.n == 0) return;
  digitalWrite(DIR_PIN[i], m.dir > 0 ? HIGH : LOW);
  float full = sqrt((float)m.n * m.accel);
  m.vPeak = full < m.speed ? full : m.speed;
  m.tAcc = m.vPeak / m.accel;
  m.sAcc = 0.5f * m.vPeak * m.tAcc;
  m.total = (float)m.n / m.vPeak + m.tAcc;
  m.t0 = micros();
  m.next = stepTime(m, 1);
}

void stopAxis(uint8_t i) { axis[i].n = axis[i].k; }  // abruptly, as the virtual board does

// Give motor i its next step if it is due (at most one step per call).
void runAxis(uint8_t i) {
  Axis &m = axis[i];
  if (m.k >= m.n || (uint32_t)(micros() - m.t0) < m.next) return;
  digitalWrite(STEP_PIN[i], HIGH);
  delayMicroseconds(2);  // A4988 and DRV8825 need >= 1 us high
  digitalWrite(STEP_PIN[i], LOW);
  m.pos += m.dir;
  if (++m.k < m.n) m.next = stepTime(m, m.k + 1);
}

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
  for (uint8_t i = 0; i < NUM_MOTORS; i++) if (axis[i].k < axis[i].n) return true;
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
      for (uint8_t i = 0; i < NUM_MOTORS; i++, len += 4) putI32(reply + len, axis[i].pos);
      return len;
    case KIND_STOP:
      for (uint8_t i = 0; i < NUM_MOTORS; i++) stopAxis(i);
      return len;
    case KIND_CONFIGURE:
      if (n != 1 + 20 * NUM_MOTORS || payload[0] != NUM_MOTORS) break;
      if (anyMoving()) { reply[1] = KIND_NACK; reply[len++] = ERR_BUSY; return len; }
      for (uint8_t i = 0; i < NUM_MOTORS; i++) {
        const uint8_t *m = payload + 1 + 20 * i;
        minSteps[i] = getI32(m);
        maxSteps[i] = getI32(m + 4);
        axis[i].speed = (float)(uint32_t)getI32(m + 8);
        axis[i].accel = (float)(uint32_t)getI32(m + 12);
        axis[i].pos = getI32(m + 16);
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
      for (uint8_t i = 0; i < NUM_MOTORS; i++) moveTo(i, getI32(payload + 1 + 4 * i));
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
    pinMode(STEP_PIN[i], OUTPUT);
    pinMode(DIR_PIN[i], OUTPUT);
    axis[i].speed = DEFAULT_SPEED;
    axis[i].accel = DEFAULT_ACCEL;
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
  for (uint8_t i = 0; i < NUM_MOTORS; i++) runAxis(i);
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
