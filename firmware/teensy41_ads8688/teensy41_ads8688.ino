// Spectrobot acquisition firmware: Teensy 4.1 + TI ADS8688 (16-bit, 8-channel SAR ADC) over USB serial.
//
// Protocol: docs/teensy-protocol.md (framing, CRCs, commands and the frame ring live in the portable
// spectrobot_frame.c next to this file; the host tests compile that same file). Wiring, build and
// flashing: README.md in this folder.
//
// Data path: a PIT hardware timer (IntervalTimer, 24 MHz clock, priority above USB) converts one scan
// of the selected channels per tick over SPI and pushes it into the frame ring; loop() answers commands
// and sends committed frames only when the USB stack has room, so a stalled host overflows the ring
// (counted, flagged in the next frame, exact first_index gap) instead of losing data silently in USB.
//
// This sketch has not been run on hardware by the host test suite (nothing here can run it); the
// portable C it relies on is tested on the host.

#include <Arduino.h>
#include <IntervalTimer.h>
#include <SPI.h>

#include "spectrobot_frame.h"

// ---- pins and device constants -------------------------------------------------------------------
static const uint8_t PIN_CS = 10;      // ADS8688 CS (SPI0: MOSI 11, MISO 12, SCK 13)
static const uint8_t PIN_RST_PD = 9;   // ADS8688 RST/PD: low resets, high runs
static const uint32_t SPI_HZ = 17000000;  // the ADS8688's fastest SCLK
static const uint32_t TIMER_CLOCK_HZ = 24000000;  // PIT clock on the Teensy 4.x (IntervalTimer)
static const uint32_t MAX_AGGREGATE_RATE = 500000;
static const uint8_t TIMER_PRIORITY = 32;  // lower is more urgent; the USB interrupt runs at 112
static const uint8_t FIRMWARE_VERSION[3] = {0, 1, 0};

// ADS8688 commands and program registers (datasheet SBAS582, "Command Register" and "Program Registers")
static const uint16_t ADS_NO_OP = 0x0000;
static const uint16_t ADS_RST = 0x8500;
static const uint16_t ADS_AUTO_RST = 0xA000;
static const uint8_t ADS_REG_AUTO_SEQ_EN = 0x01;
static const uint8_t ADS_REG_CH_PWR_DN = 0x02;
static const uint8_t ADS_REG_RANGE_CH0 = 0x05;  // channel n's range register is 0x05 + n

static const SPISettings ADS_SPI(SPI_HZ, MSBFIRST, SPI_MODE1);

// ---- state ---------------------------------------------------------------------------------------
DMAMEM static sb_ring ring;  // ~266 kB of the 512 kB OCRAM; only the CPU touches it, so no cache maintenance
static sb_parser parser;
static sb_config_result config;
static bool configured = false;
static volatile bool streaming = false;
static IntervalTimer sampler;
static uint32_t frame_counter = 0;
static uint32_t frames_sent = 0;

// scan assembly in the interrupt: the ADS8688 outputs each conversion one SPI frame later
static uint8_t scan_channels = 0;
static uint16_t scan_codes[SB_ADC_CHANNELS];
static bool scan_primed = false;

// ---- ADS8688 -------------------------------------------------------------------------------------
static uint16_t adsFrame(uint16_t command) {
  digitalWriteFast(PIN_CS, LOW);  // the ADC samples here
  uint32_t word = SPI.transfer32((uint32_t)command << 16);
  digitalWriteFast(PIN_CS, HIGH);
  return (uint16_t)word;  // the previous frame's conversion, in the last 16 clocks
}

static void adsWriteRegister(uint8_t address, uint8_t value) {
  digitalWriteFast(PIN_CS, LOW);
  SPI.transfer16((uint16_t)((address << 9) | 0x0100 | value));
  SPI.transfer(0);  // the register echo; unused
  digitalWriteFast(PIN_CS, HIGH);
}

static void adsConfigure(const sb_config_result &c) {
  SPI.beginTransaction(ADS_SPI);
  adsFrame(ADS_RST);
  delayMicroseconds(20);
  adsWriteRegister(ADS_REG_AUTO_SEQ_EN, c.channel_mask);
  adsWriteRegister(ADS_REG_CH_PWR_DN, (uint8_t)~c.channel_mask);
  for (uint8_t ch = 0; ch < SB_ADC_CHANNELS; ch++)
    if (c.channel_mask >> ch & 1) adsWriteRegister(ADS_REG_RANGE_CH0 + ch, c.range_codes[ch]);
  SPI.endTransaction();
}

// ---- sampling (interrupt) ------------------------------------------------------------------------
// In auto-scan, SPI frame f samples the next channel of the sequence and returns frame f-1's
// conversion: this tick's first read completes the previous scan, the others fill this one.
static void sampleScan() {
  for (uint8_t k = 0; k < scan_channels; k++) {
    uint16_t code = adsFrame(ADS_NO_OP);
    if (k == 0) {
      if (scan_primed) {
        scan_codes[scan_channels - 1] = code;
        sb_ring_push_scan(&ring, scan_codes);
      }
      scan_primed = true;
    } else {
      scan_codes[k - 1] = code;
    }
  }
}

static void startSampling() {
  sb_ring_reset(&ring, config.channel_count, config.scans_per_frame);
  frame_counter = 0;
  frames_sent = 0;
  scan_channels = config.channel_count;
  scan_primed = false;
  SPI.beginTransaction(ADS_SPI);  // held while streaming: only the interrupt uses SPI then
  adsFrame(ADS_AUTO_RST);
  streaming = true;
  // IntervalTimer loads round(24 * us) - 1, i.e. a period of exactly period_ticks clocks
  sampler.priority(TIMER_PRIORITY);
  sampler.begin(sampleScan, (float)config.period_ticks / (TIMER_CLOCK_HZ / 1000000.0f));
}

static void stopSampling() {
  if (!streaming) return;
  sampler.end();
  streaming = false;
  SPI.endTransaction();
}

// ---- commands ------------------------------------------------------------------------------------
static void sendReply(uint8_t type, uint32_t token, uint8_t status, const uint8_t *body, size_t len,
                      const char *reason) {
  uint8_t frame[SB_HEADER_SIZE + 1 + SB_HELLO_BODY + SB_MAX_REASON + SB_TRAILER_SIZE];
  size_t n = sb_encode_reply(frame, sizeof frame, type, token, status, body, len, reason);
  Serial.write(frame, n);  // small; blocking briefly is fine outside the interrupt
}

static uint32_t teensySerialNumber() {  // as the Teensy core derives its USB serial number
  uint32_t num = HW_OCOTP_MAC0 & 0xFFFFFF;
  return num < 10000000 ? num * 10 : num;
}

static void onHello(uint32_t token) {
  sb_identity id = {{FIRMWARE_VERSION[0], FIRMWARE_VERSION[1], FIRMWARE_VERSION[2]}, (uint8_t)streaming,
                    MAX_AGGREGATE_RATE, TIMER_CLOCK_HZ, teensySerialNumber(), "Teensy 4.1", "ADS8688"};
  uint8_t body[SB_HELLO_BODY];
  sendReply(SB_TYPE_HELLO, token, SB_OK, body, sb_pack_hello_body(body, &id), NULL);
}

static void onConfig(uint32_t token, const uint8_t *payload, size_t n) {
  stopSampling();
  sb_config c;
  sb_config_result r;
  const char *reason = "malformed CONFIG";
  int status = sb_unpack_config(payload, n, &c) ? sb_check_config(&c, TIMER_CLOCK_HZ, MAX_AGGREGATE_RATE, &r, &reason)
                                                : SB_ERR_MALFORMED;
  if (status != SB_OK) {
    sendReply(SB_TYPE_CONFIG, token, (uint8_t)status, NULL, 0, reason);
    return;
  }
  config = r;
  configured = r.channel_mask != 0;
  if (configured) adsConfigure(r);
  uint8_t body[SB_CONFIG_BODY];
  sendReply(SB_TYPE_CONFIG, token, SB_OK, body, sb_pack_config_body(body, &r), NULL);
}

static void onStart(uint32_t token) {
  if (!configured) {
    sendReply(SB_TYPE_START, token, SB_ERR_NOT_CONFIGURED, NULL, 0, "START before CONFIG selected channels");
    return;
  }
  stopSampling();
  uint8_t body[SB_START_BODY];
  sendReply(SB_TYPE_START, token, SB_OK, body, sb_pack_start_body(body, &config), NULL);
  startSampling();  // after the reply: no data frame may precede it
}

static void onStop(uint32_t token) {
  stopSampling();
  uint8_t body[SB_STOP_BODY];
  sb_pack_stop_body(body, frames_sent, ring.overflow_events, ring.dropped_scans);
  sendReply(SB_TYPE_STOP, token, SB_OK, body, sizeof body, NULL);
}

static void onCommand(const sb_header &h, const uint8_t *payload) {
  switch (h.type) {
    case SB_TYPE_HELLO: onHello(h.counter); break;
    case SB_TYPE_CONFIG: onConfig(h.counter, payload, h.payload_length); break;
    case SB_TYPE_START: onStart(h.counter); break;
    case SB_TYPE_STOP: onStop(h.counter); break;
    default: sendReply(h.type, h.counter, SB_ERR_UNKNOWN_COMMAND, NULL, 0, "unknown command"); break;
  }
}

// ---- sending -------------------------------------------------------------------------------------
// One committed frame per call, and only when the USB buffers can take all of it: a write that
// blocked here would stall command handling, and one the USB stack dropped would go uncounted.
static void sendOneFrame() {
  const sb_slot *slot = sb_ring_peek(&ring);
  if (slot == NULL) return;
  size_t bytes = (size_t)slot->scans * config.channel_count * sizeof(uint16_t);
  if ((size_t)Serial.availableForWrite() < SB_HEADER_SIZE + bytes + SB_TRAILER_SIZE) return;
  uint8_t header[SB_HEADER_SIZE];
  uint8_t trailer[SB_TRAILER_SIZE];
  uint32_t crc;
  sb_slot_frame(slot, frame_counter++, config.channel_mask, config.channel_count, header, &crc);
  sb_put_u32(trailer, crc);
  Serial.write(header, sizeof header);
  Serial.write((const uint8_t *)slot->samples, bytes);
  Serial.write(trailer, sizeof trailer);
  sb_ring_pop(&ring);
  frames_sent++;
}

// ---- Arduino entry points ------------------------------------------------------------------------
void setup() {
  pinMode(PIN_CS, OUTPUT);
  digitalWriteFast(PIN_CS, HIGH);
  pinMode(PIN_RST_PD, OUTPUT);
  digitalWriteFast(PIN_RST_PD, LOW);  // hardware reset pulse
  delay(1);
  digitalWriteFast(PIN_RST_PD, HIGH);
  delay(20);  // internal reference settling
  SPI.begin();
  Serial.begin(115200);  // USB: the rate is ignored
  sb_parser_init(&parser);
}

void loop() {
  int available = Serial.available();
  while (available-- > 0)
    if (sb_parser_push(&parser, (uint8_t)Serial.read())) onCommand(parser.header, parser.payload);
  if (streaming) sendOneFrame();
}
