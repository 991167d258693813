// Spectrobot acquisition firmware: Teensy 4.1 + TI ADS8688 (16-bit, 8-channel SAR ADC) over USB serial.
//
// Protocol: docs/teensy-protocol.md (framing, CRCs, the command rules and the frame ring live in the
// portable spectrobot_frame.c next to this file; the host tests compile that same file and run its
// command rules in the fake device). Wiring, build and flashing: README.md in this folder.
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
static const uint8_t FIRMWARE_VERSION[3] = {0, 2, 0};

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
static sb_device device;  // the protocol state (configured, streaming), decided by sb_device_decide
static sb_identity identity;
static bool sampling = false;  // the timer runs
static IntervalTimer sampler;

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
  const sb_config_result &c = device.config;
  sb_ring_reset(&ring, c.channel_count, c.scans_per_frame);
  scan_channels = c.channel_count;
  scan_primed = false;
  SPI.beginTransaction(ADS_SPI);  // held while streaming: only the interrupt uses SPI then
  adsFrame(ADS_AUTO_RST);
  sampling = true;
  // IntervalTimer loads round(24 * us) - 1, i.e. a period of exactly period_ticks clocks
  sampler.priority(TIMER_PRIORITY);
  sampler.begin(sampleScan, (float)c.period_ticks / (TIMER_CLOCK_HZ / 1000000.0f));
}

static void stopSampling() {
  if (!sampling) return;
  sampler.end();
  sampling = false;
  SPI.endTransaction();
  // the frames still in the ring and the partial one are discarded (protocol section 3): the STOP
  // reply's end_index counts only the frames sent
}

// ---- commands ------------------------------------------------------------------------------------
static uint32_t teensySerialNumber() {  // as the Teensy core derives its USB serial number
  uint32_t num = HW_OCOTP_MAC0 & 0xFFFFFF;
  return num < 10000000 ? num * 10 : num;
}

// The protocol's rules (what is allowed while streaming, what each reply carries) are the portable
// sb_device_decide/sb_device_reply; this only does what a decision asks of the hardware, in order.
static void onCommand(const sb_header &h, const uint8_t *payload) {
  sb_decision decision;
  sb_device_decide(&device, &h, payload, &decision);
  if (decision.action == SB_DO_STOP) stopSampling();
  if (decision.action == SB_DO_CONFIGURE) adsConfigure(device.config);
  uint8_t frame[SB_HEADER_SIZE + 1 + SB_HELLO_BODY + SB_MAX_REASON + SB_TRAILER_SIZE];
  size_t n = sb_device_reply(&device, &decision, &identity, &ring, frame, sizeof frame);
  Serial.write(frame, n);  // small; blocking briefly is fine outside the interrupt
  if (decision.action == SB_DO_START) startSampling();  // after the reply: no data frame may precede it
}

// ---- sending -------------------------------------------------------------------------------------
// One committed frame per call, and only when the USB buffers can take all of it: a write that
// blocked here would stall command handling, and one the USB stack dropped would go uncounted.
static void sendOneFrame() {
  const sb_slot *slot = sb_ring_peek(&ring);
  if (slot == NULL) return;
  const sb_config_result &c = device.config;
  size_t bytes = (size_t)slot->scans * c.channel_count * sizeof(uint16_t);
  if ((size_t)Serial.availableForWrite() < SB_HEADER_SIZE + bytes + SB_TRAILER_SIZE) return;
  uint8_t header[SB_HEADER_SIZE];
  uint8_t trailer[SB_TRAILER_SIZE];
  uint32_t crc;
  sb_slot_frame(slot, ring.tail, c.channel_mask, c.channel_count, header, &crc);  // counter: frames sent
  sb_put_u32(trailer, crc);
  Serial.write(header, sizeof header);
  Serial.write((const uint8_t *)slot->samples, bytes);
  Serial.write(trailer, sizeof trailer);
  sb_ring_pop(&ring);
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
  sb_device_init(&device, TIMER_CLOCK_HZ, MAX_AGGREGATE_RATE);
  sb_ring_reset(&ring, 0, 0);  // DMAMEM is not zeroed at boot; a STOP before any START reports zeros
  identity = {{FIRMWARE_VERSION[0], FIRMWARE_VERSION[1], FIRMWARE_VERSION[2]}, 0, MAX_AGGREGATE_RATE,
              TIMER_CLOCK_HZ, teensySerialNumber(), "Teensy 4.1", "ADS8688"};
}

void loop() {
  int available = Serial.available();
  while (available-- > 0)
    if (sb_parser_push(&parser, (uint8_t)Serial.read())) onCommand(parser.header, parser.payload);
  if (device.streaming) sendOneFrame();
}
