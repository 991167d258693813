/* Spectrobot wire protocol v1: framing, CRCs, command payloads and the frame ring buffer.
 *
 * Portable C99, freestanding (only <stdint.h> and <stddef.h>): the Teensy sketch uses it
 * unchanged, and the host tests compile it (with the fake device in host/) using the host's C compiler.
 * The byte layout is specified in docs/teensy-protocol.md; keep the two in step.
 */
#ifndef SPECTROBOT_FRAME_H
#define SPECTROBOT_FRAME_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define SB_PROTOCOL_VERSION 1
#define SB_SYNC0 0xA5
#define SB_SYNC1 0x5A
#define SB_SYNC2 0x53 /* 'S' */
#define SB_SYNC3 0x42 /* 'B' */
#define SB_HEADER_SIZE 26
#define SB_TRAILER_SIZE 4
#define SB_MAX_PAYLOAD 4096
#define SB_MAX_FRAME (SB_HEADER_SIZE + SB_MAX_PAYLOAD + SB_TRAILER_SIZE)
#define SB_MAX_COMMAND_PAYLOAD 64 /* commands are small; the device parser buffers no more */
#define SB_MAX_REASON 64

#define SB_ADC_CHANNELS 8
#define SB_SLOT_SAMPLES 512 /* samples per data frame at most: 1024 payload bytes */
#define SB_FRAME_SECONDS_INV 500 /* aim for frames of about 1/500 s = 2 ms */

#ifndef SB_RING_SLOTS
#define SB_RING_SLOTS 256 /* frames the device can hold while the host stalls: ~266 kB, ~0.26 s at 1 MB/s */
#endif

enum sb_type {
    SB_TYPE_DATA = 0x01,
    SB_TYPE_HELLO = 0x10,
    SB_TYPE_CONFIG = 0x11,
    SB_TYPE_START = 0x12,
    SB_TYPE_STOP = 0x13,
    SB_TYPE_REPLY = 0x80 /* or-ed with the command's type */
};

enum sb_flag { SB_FLAG_OVERFLOW = 0x0001, SB_FLAG_FIRST = 0x0002 };

enum sb_status {
    SB_OK = 0,
    SB_ERR_MALFORMED = 1,
    SB_ERR_UNKNOWN_COMMAND = 2,
    SB_ERR_RATE = 3,
    SB_ERR_AGGREGATE = 4,
    SB_ERR_RANGE = 5,
    SB_ERR_NOT_CONFIGURED = 6,
    SB_ERR_BUSY = 7
};

/* ADS8688 range-select register values, used unchanged as the protocol's range codes. */
enum sb_range {
    SB_RANGE_BIPOLAR_2_5 = 0x00,  /* +-10.24 V */
    SB_RANGE_BIPOLAR_1_25 = 0x01, /* +-5.12 V */
    SB_RANGE_BIPOLAR_0_625 = 0x02, /* +-2.56 V */
    SB_RANGE_UNIPOLAR_2_5 = 0x05, /* 0..10.24 V */
    SB_RANGE_UNIPOLAR_1_25 = 0x06 /* 0..5.12 V */
};

typedef struct {
    uint8_t version;
    uint8_t type;
    uint16_t flags;
    uint32_t counter; /* data: frame counter; command/reply: token */
    uint64_t first_index;
    uint8_t channel_mask;
    uint8_t channel_count;
    uint16_t payload_length;
} sb_header;

/* ---- little-endian helpers ---------------------------------------------------------------- */
void sb_put_u16(uint8_t *p, uint16_t v);
void sb_put_u32(uint8_t *p, uint32_t v);
void sb_put_u64(uint8_t *p, uint64_t v);
uint16_t sb_get_u16(const uint8_t *p);
uint32_t sb_get_u32(const uint8_t *p);
uint64_t sb_get_u64(const uint8_t *p);
unsigned sb_popcount8(uint8_t v);

/* ---- CRCs --------------------------------------------------------------------------------- */
uint16_t sb_crc16(const uint8_t *data, size_t n); /* CRC-16/CCITT-FALSE */
/* Standard CRC-32 (zlib). Start with crc = 0 and chain calls to cover split buffers. */
uint32_t sb_crc32_update(uint32_t crc, const uint8_t *data, size_t n);

/* ---- frames ------------------------------------------------------------------------------- */
/* Writes the 26-byte header, header CRC included. */
void sb_encode_header(uint8_t out[SB_HEADER_SIZE], const sb_header *h);
/* Whole frame (header, payload, CRC-32) into out; returns its size, or 0 if it does not fit. */
size_t sb_encode_frame(uint8_t *out, size_t capacity, const sb_header *h, const uint8_t *payload);
/* 1 if the 26 bytes are a valid header (sync, CRC, length); fills *h. Version is not checked. */
int sb_decode_header(const uint8_t in[SB_HEADER_SIZE], sb_header *h);

/* Byte-at-a-time decoder for the device side (commands). Resynchronises from the byte after a
 * rejected sync candidate, as the protocol requires. */
typedef struct {
    uint8_t buf[SB_HEADER_SIZE + SB_MAX_COMMAND_PAYLOAD + SB_TRAILER_SIZE];
    size_t len;
    sb_header header; /* valid after sb_parser_push returned 1 */
    const uint8_t *payload;
    uint32_t crc_errors;
    uint32_t skipped_bytes;
} sb_parser;

void sb_parser_init(sb_parser *p);
/* Feeds one byte; returns 1 when p->header / p->payload hold a complete, valid frame. */
int sb_parser_push(sb_parser *p, uint8_t byte);

/* ---- commands and replies ----------------------------------------------------------------- */
typedef struct {
    uint8_t channel_mask;
    uint8_t range_codes[SB_ADC_CHANNELS];
    uint32_t rate_millihertz;
} sb_config;

typedef struct {
    uint8_t channel_mask;
    uint8_t channel_count;
    uint16_t scans_per_frame;
    uint32_t timer_clock_hz;
    uint32_t period_ticks;
    uint8_t range_codes[SB_ADC_CHANNELS];
} sb_config_result;

typedef struct {
    uint8_t firmware[3];
    uint8_t streaming; /* sb_device_reply fills it from the device state */
    uint32_t max_aggregate_rate;
    uint32_t timer_clock_hz;
    uint32_t serial;
    const char *device_model;
    const char *adc_model;
} sb_identity;

#define SB_CONFIG_PAYLOAD 16
#define SB_HELLO_BODY 56
#define SB_CONFIG_BODY 20
#define SB_START_BODY 4
#define SB_STOP_BODY 24

int sb_range_code_valid(uint8_t code);
size_t sb_pack_config(uint8_t out[SB_CONFIG_PAYLOAD], const sb_config *c);
int sb_unpack_config(const uint8_t *payload, size_t n, sb_config *c); /* 1 if well formed */
/* Checks a config against the device's limits; on success fills *r. On failure returns the status
 * and points *reason at a static message. */
int sb_check_config(const sb_config *c, uint32_t timer_clock_hz, uint32_t max_aggregate_rate,
                    sb_config_result *r, const char **reason);
uint16_t sb_scans_per_frame(uint8_t channel_count, uint32_t timer_clock_hz, uint32_t period_ticks);

size_t sb_pack_hello_body(uint8_t out[SB_HELLO_BODY], const sb_identity *id);
size_t sb_pack_config_body(uint8_t out[SB_CONFIG_BODY], const sb_config_result *r);
size_t sb_pack_start_body(uint8_t out[SB_START_BODY], const sb_config_result *r);
size_t sb_pack_stop_body(uint8_t out[SB_STOP_BODY], uint32_t frames_sent, uint32_t overflow_events,
                         uint64_t dropped_scans, uint64_t end_index);
/* A reply frame: status byte, then the body (status OK) or the reason text (otherwise). */
size_t sb_encode_reply(uint8_t *out, size_t capacity, uint8_t command_type, uint32_t token, uint8_t status,
                       const uint8_t *body, size_t body_len, const char *reason);

/* ---- the frame ring: the sampling interrupt fills it, the main loop sends it ---------------- */
typedef struct {
    uint64_t first_index;
    uint16_t flags;
    uint16_t scans;
    uint16_t samples[SB_SLOT_SAMPLES];
} sb_slot;

/* Single producer (the timer interrupt) and single consumer (the main loop). A full ring discards
 * the frame being filled, never a queued one, and flags the next committed frame, so first_index
 * gaps stay exact. Every frame holds exactly scans_per_frame scans: a partly filled one is never sent.
 * The counters describe the stream since the last reset (START) and stay until the next one. */
typedef struct {
    sb_slot slots[SB_RING_SLOTS];
    volatile uint32_t head; /* slots committed since reset */
    volatile uint32_t tail; /* slots consumed (sent) since reset: the STOP reply's frames_sent */
    uint32_t fill; /* samples in slot head % SB_RING_SLOTS */
    uint16_t channel_count;
    uint16_t scans_per_frame;
    uint64_t next_index;
    uint8_t overflow_pending;
    uint32_t overflow_events;
    uint64_t dropped_scans;
    uint64_t sent_end; /* first_index + scans of the last frame consumed: the STOP reply's end_index */
} sb_ring;

void sb_ring_reset(sb_ring *r, uint16_t channel_count, uint16_t scans_per_frame);
/* Interrupt side: one scan of channel_count codes. */
void sb_ring_push_scan(sb_ring *r, const uint16_t *codes);
/* Main-loop side: the oldest committed frame, or NULL; release it with sb_ring_pop once it is sent. */
const sb_slot *sb_ring_peek(const sb_ring *r);
void sb_ring_pop(sb_ring *r);
/* The data frame for a slot: header into hdr, CRC-32 of the payload into *crc. */
void sb_slot_frame(const sb_slot *s, uint32_t counter, uint8_t channel_mask, uint8_t channel_count,
                   uint8_t hdr[SB_HEADER_SIZE], uint32_t *crc);

/* ---- the device's command rules (docs/teensy-protocol.md, section 2.1) ---------------------- */
typedef struct {
    uint32_t timer_clock_hz;
    uint32_t max_aggregate_rate;
    sb_config_result config; /* the stored configuration; valid when configured */
    uint8_t configured;      /* a CONFIG selecting channels was accepted since power-up */
    uint8_t streaming;
} sb_device;

enum sb_action {
    SB_DO_NOTHING = 0,
    SB_DO_CONFIGURE = 1, /* program the ADC with d->config, then send the reply */
    SB_DO_START = 2,     /* send the reply, then reset the ring and start sampling */
    SB_DO_STOP = 3       /* stop sampling, then send the reply (it reports the ring's counters) */
};

typedef struct {
    uint8_t command;
    uint32_t token;
    uint8_t status;
    const char *reason;      /* status != SB_OK: the reply's text */
    uint8_t action;          /* enum sb_action */
    sb_config_result result; /* CONFIG: what the reply reports */
} sb_decision;

void sb_device_init(sb_device *d, uint32_t timer_clock_hz, uint32_t max_aggregate_rate);
/* Applies one decoded command to the device state and says what the caller must do. */
void sb_device_decide(sb_device *d, const sb_header *h, const uint8_t *payload, sb_decision *out);
/* The reply frame for a decision (after the caller did the decision's action, for STOP). */
size_t sb_device_reply(const sb_device *d, const sb_decision *dec, const sb_identity *id, const sb_ring *ring,
                       uint8_t *out, size_t capacity);

#ifdef __cplusplus
}
#endif

#endif
