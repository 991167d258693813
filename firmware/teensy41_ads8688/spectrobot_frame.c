/* Spectrobot wire protocol v1; see spectrobot_frame.h and docs/teensy-protocol.md. */
#include "spectrobot_frame.h"

/* Both targets (Cortex-M7, x86-64) are little-endian, which lets slots go on the wire as they lie
 * in memory. */
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ != __ORDER_LITTLE_ENDIAN__
#error "spectrobot_frame assumes a little-endian CPU"
#endif

/* The interrupt writes a slot before it publishes head; keep the compiler from reordering that. */
#if defined(__GNUC__)
#define SB_BARRIER() __asm__ __volatile__("" ::: "memory")
#else
#define SB_BARRIER() ((void)0)
#endif

static const uint8_t SB_SYNC[4] = {SB_SYNC0, SB_SYNC1, SB_SYNC2, SB_SYNC3};

/* Own byte loops instead of <string.h>: the file then builds freestanding, without a C library. */
static void sb_copy(void *dst, const void *src, size_t n) {
    uint8_t *d = (uint8_t *)dst;
    const uint8_t *s = (const uint8_t *)src;
    for (size_t i = 0; i < n; i++) d[i] = s[i];
}

static void sb_zero(void *dst, size_t n) {
    uint8_t *d = (uint8_t *)dst;
    for (size_t i = 0; i < n; i++) d[i] = 0;
}

/* ---- little-endian helpers ---------------------------------------------------------------- */
void sb_put_u16(uint8_t *p, uint16_t v) {
    p[0] = (uint8_t)v;
    p[1] = (uint8_t)(v >> 8);
}

void sb_put_u32(uint8_t *p, uint32_t v) {
    sb_put_u16(p, (uint16_t)v);
    sb_put_u16(p + 2, (uint16_t)(v >> 16));
}

void sb_put_u64(uint8_t *p, uint64_t v) {
    sb_put_u32(p, (uint32_t)v);
    sb_put_u32(p + 4, (uint32_t)(v >> 32));
}

uint16_t sb_get_u16(const uint8_t *p) { return (uint16_t)(p[0] | (p[1] << 8)); }

uint32_t sb_get_u32(const uint8_t *p) { return (uint32_t)sb_get_u16(p) | ((uint32_t)sb_get_u16(p + 2) << 16); }

uint64_t sb_get_u64(const uint8_t *p) { return (uint64_t)sb_get_u32(p) | ((uint64_t)sb_get_u32(p + 4) << 32); }

unsigned sb_popcount8(uint8_t v) {
    unsigned n = 0;
    for (; v; v &= (uint8_t)(v - 1)) n++;
    return n;
}

/* ---- CRCs --------------------------------------------------------------------------------- */
uint16_t sb_crc16(const uint8_t *data, size_t n) {
    uint16_t crc = 0xFFFF;
    for (size_t i = 0; i < n; i++) {
        crc ^= (uint16_t)(data[i] << 8);
        for (int b = 0; b < 8; b++) crc = (crc & 0x8000) ? (uint16_t)((crc << 1) ^ 0x1021) : (uint16_t)(crc << 1);
    }
    return crc;
}

/* Nibble table: 64 bytes of flash instead of 1 kB, two lookups per byte; ~1 MB/s needs little. */
static const uint32_t SB_CRC32_NIBBLE[16] = {
    0x00000000u, 0x1DB71064u, 0x3B6E20C8u, 0x26D930ACu, 0x76DC4190u, 0x6B6B51F4u, 0x4DB26158u, 0x5005713Cu,
    0xEDB88320u, 0xF00F9344u, 0xD6D6A3E8u, 0xCB61B38Cu, 0x9B64C2B0u, 0x86D3D2D4u, 0xA00AE278u, 0xBDBDF21Cu};

uint32_t sb_crc32_update(uint32_t crc, const uint8_t *data, size_t n) {
    crc = ~crc;
    for (size_t i = 0; i < n; i++) {
        crc ^= data[i];
        crc = (crc >> 4) ^ SB_CRC32_NIBBLE[crc & 0x0F];
        crc = (crc >> 4) ^ SB_CRC32_NIBBLE[crc & 0x0F];
    }
    return ~crc;
}

/* ---- frames ------------------------------------------------------------------------------- */
void sb_encode_header(uint8_t out[SB_HEADER_SIZE], const sb_header *h) {
    sb_copy(out, SB_SYNC, 4);
    out[4] = h->version;
    out[5] = h->type;
    sb_put_u16(out + 6, h->flags);
    sb_put_u32(out + 8, h->counter);
    sb_put_u64(out + 12, h->first_index);
    out[20] = h->channel_mask;
    out[21] = h->channel_count;
    sb_put_u16(out + 22, h->payload_length);
    sb_put_u16(out + 24, sb_crc16(out, 24));
}

size_t sb_encode_frame(uint8_t *out, size_t capacity, const sb_header *h, const uint8_t *payload) {
    size_t total = SB_HEADER_SIZE + (size_t)h->payload_length + SB_TRAILER_SIZE;
    if (h->payload_length > SB_MAX_PAYLOAD || total > capacity) return 0;
    sb_encode_header(out, h);
    if (h->payload_length) sb_copy(out + SB_HEADER_SIZE, payload, h->payload_length);
    sb_put_u32(out + SB_HEADER_SIZE + h->payload_length, sb_crc32_update(0, payload, h->payload_length));
    return total;
}

int sb_decode_header(const uint8_t in[SB_HEADER_SIZE], sb_header *h) {
    if (in[0] != SB_SYNC0 || in[1] != SB_SYNC1 || in[2] != SB_SYNC2 || in[3] != SB_SYNC3 || sb_get_u16(in + 24) != sb_crc16(in, 24)) return 0;
    h->version = in[4];
    h->type = in[5];
    h->flags = sb_get_u16(in + 6);
    h->counter = sb_get_u32(in + 8);
    h->first_index = sb_get_u64(in + 12);
    h->channel_mask = in[20];
    h->channel_count = in[21];
    h->payload_length = sb_get_u16(in + 22);
    return h->payload_length <= SB_MAX_PAYLOAD;
}

void sb_parser_init(sb_parser *p) { sb_zero(p, sizeof *p); }

/* Drops the first byte of the buffer and keeps whatever may still start a frame after it. */
static void sb_parser_resync(sb_parser *p) {
    size_t start = 1;
    while (start < p->len && p->buf[start] != SB_SYNC0) start++;
    p->skipped_bytes += (uint32_t)start;
    sb_copy(p->buf, p->buf + start, p->len - start); /* forward copy: safe for dst < src */
    p->len -= start;
}

/* 1: a frame is complete; 0: need more bytes; -1: the buffer does not start a frame. */
static int sb_parser_check(sb_parser *p) {
    for (size_t i = 0; i < p->len && i < 4; i++)
        if (p->buf[i] != SB_SYNC[i]) return -1;
    if (p->len < SB_HEADER_SIZE) return 0;
    if (!sb_decode_header(p->buf, &p->header)) {
        p->crc_errors++;
        return -1;
    }
    if (p->header.payload_length > SB_MAX_COMMAND_PAYLOAD) return -1; /* not a command we could take */
    size_t total = SB_HEADER_SIZE + (size_t)p->header.payload_length + SB_TRAILER_SIZE;
    if (p->len < total) return 0;
    const uint8_t *payload = p->buf + SB_HEADER_SIZE;
    if (sb_get_u32(payload + p->header.payload_length) != sb_crc32_update(0, payload, p->header.payload_length)) {
        p->crc_errors++;
        return -1;
    }
    p->payload = payload;
    return 1;
}

int sb_parser_push(sb_parser *p, uint8_t byte) {
    if (p->payload) { /* the previous call returned a frame: drop it, keep any bytes after it */
        size_t total = SB_HEADER_SIZE + (size_t)p->header.payload_length + SB_TRAILER_SIZE;
        sb_copy(p->buf, p->buf + total, p->len - total);
        p->len -= total;
        p->payload = NULL;
    }
    p->buf[p->len++] = byte;
    for (;;) {
        int state = sb_parser_check(p);
        if (state >= 0) return state;
        sb_parser_resync(p);
        if (p->len == 0) return 0;
    }
}

/* ---- commands and replies ----------------------------------------------------------------- */
int sb_range_code_valid(uint8_t code) {
    return code == SB_RANGE_BIPOLAR_2_5 || code == SB_RANGE_BIPOLAR_1_25 || code == SB_RANGE_BIPOLAR_0_625 ||
           code == SB_RANGE_UNIPOLAR_2_5 || code == SB_RANGE_UNIPOLAR_1_25;
}

size_t sb_pack_config(uint8_t out[SB_CONFIG_PAYLOAD], const sb_config *c) {
    sb_zero(out, SB_CONFIG_PAYLOAD);
    out[0] = c->channel_mask;
    sb_copy(out + 4, c->range_codes, SB_ADC_CHANNELS);
    sb_put_u32(out + 12, c->rate_millihertz);
    return SB_CONFIG_PAYLOAD;
}

int sb_unpack_config(const uint8_t *payload, size_t n, sb_config *c) {
    if (n != SB_CONFIG_PAYLOAD) return 0;
    c->channel_mask = payload[0];
    sb_copy(c->range_codes, payload + 4, SB_ADC_CHANNELS);
    c->rate_millihertz = sb_get_u32(payload + 12);
    return 1;
}

uint16_t sb_scans_per_frame(uint8_t channel_count, uint32_t timer_clock_hz, uint32_t period_ticks) {
    if (channel_count == 0) return 0;
    uint64_t scans = (uint64_t)timer_clock_hz / ((uint64_t)period_ticks * SB_FRAME_SECONDS_INV);
    uint64_t most = SB_SLOT_SAMPLES / channel_count;
    if (scans < 1) scans = 1;
    if (scans > most) scans = most;
    return (uint16_t)scans;
}

int sb_check_config(const sb_config *c, uint32_t timer_clock_hz, uint32_t max_aggregate_rate,
                    sb_config_result *r, const char **reason) {
    if (c->rate_millihertz == 0) {
        *reason = "sample rate must be above 0";
        return SB_ERR_RATE;
    }
    /* round(clock / (mHz / 1000)) in integers */
    uint64_t ticks = ((uint64_t)timer_clock_hz * 2000u / c->rate_millihertz + 1u) / 2u;
    if (ticks < 1 || ticks > 0xFFFFFFFFu) {
        *reason = "sample rate outside what the sampling timer can make";
        return SB_ERR_RATE;
    }
    unsigned count = sb_popcount8(c->channel_mask);
    /* aggregate = count * clock / ticks, compared without division */
    if ((uint64_t)count * timer_clock_hz > (uint64_t)max_aggregate_rate * ticks) {
        *reason = "channel count x sample rate exceeds the ADC's aggregate rate";
        return SB_ERR_AGGREGATE;
    }
    for (unsigned ch = 0; ch < SB_ADC_CHANNELS; ch++) {
        if ((c->channel_mask >> ch & 1u) && !sb_range_code_valid(c->range_codes[ch])) {
            *reason = "invalid range code (allowed 0x00, 0x01, 0x02, 0x05, 0x06)";
            return SB_ERR_RANGE;
        }
    }
    r->channel_mask = c->channel_mask;
    r->channel_count = (uint8_t)count;
    r->timer_clock_hz = timer_clock_hz;
    r->period_ticks = (uint32_t)ticks;
    r->scans_per_frame = sb_scans_per_frame((uint8_t)count, timer_clock_hz, (uint32_t)ticks);
    for (unsigned ch = 0; ch < SB_ADC_CHANNELS; ch++)
        r->range_codes[ch] = (c->channel_mask >> ch & 1u) ? c->range_codes[ch] : 0;
    *reason = "";
    return SB_OK;
}

static void sb_put_text(uint8_t *out, const char *text, size_t size) {
    sb_zero(out, size);
    for (size_t i = 0; text && text[i] && i < size; i++) out[i] = (uint8_t)text[i];
}

size_t sb_pack_hello_body(uint8_t out[SB_HELLO_BODY], const sb_identity *id) {
    sb_zero(out, SB_HELLO_BODY);
    out[0] = SB_PROTOCOL_VERSION;
    sb_copy(out + 1, id->firmware, 3);
    out[4] = SB_ADC_CHANNELS;
    out[5] = 16;
    out[6] = id->streaming;
    sb_put_u32(out + 8, id->max_aggregate_rate);
    sb_put_u32(out + 12, id->timer_clock_hz);
    sb_put_u32(out + 16, id->serial);
    sb_put_text(out + 24, id->device_model, 16);
    sb_put_text(out + 40, id->adc_model, 16);
    return SB_HELLO_BODY;
}

size_t sb_pack_config_body(uint8_t out[SB_CONFIG_BODY], const sb_config_result *r) {
    out[0] = r->channel_mask;
    out[1] = r->channel_count;
    sb_put_u16(out + 2, r->scans_per_frame);
    sb_put_u32(out + 4, r->timer_clock_hz);
    sb_put_u32(out + 8, r->period_ticks);
    sb_copy(out + 12, r->range_codes, SB_ADC_CHANNELS);
    return SB_CONFIG_BODY;
}

size_t sb_pack_start_body(uint8_t out[SB_START_BODY], const sb_config_result *r) {
    out[0] = r->channel_mask;
    out[1] = r->channel_count;
    sb_put_u16(out + 2, r->scans_per_frame);
    return SB_START_BODY;
}

size_t sb_pack_stop_body(uint8_t out[SB_STOP_BODY], uint32_t frames_sent, uint32_t overflow_events,
                         uint64_t dropped_scans, uint64_t end_index) {
    sb_put_u32(out, frames_sent);
    sb_put_u32(out + 4, overflow_events);
    sb_put_u64(out + 8, dropped_scans);
    sb_put_u64(out + 16, end_index);
    return SB_STOP_BODY;
}

size_t sb_encode_reply(uint8_t *out, size_t capacity, uint8_t command_type, uint32_t token, uint8_t status,
                       const uint8_t *body, size_t body_len, const char *reason) {
    uint8_t payload[1 + SB_HELLO_BODY + SB_MAX_REASON];
    size_t n = 1;
    payload[0] = status;
    if (status == SB_OK) {
        if (body_len > SB_HELLO_BODY) return 0;
        if (body_len) sb_copy(payload + 1, body, body_len);
        n += body_len;
    } else {
        for (size_t i = 0; reason && reason[i] && i < SB_MAX_REASON; i++) payload[n++] = (uint8_t)reason[i];
    }
    sb_header h = {SB_PROTOCOL_VERSION, (uint8_t)(SB_TYPE_REPLY | command_type), 0, token, 0, 0, 0, (uint16_t)n};
    return sb_encode_frame(out, capacity, &h, payload);
}

/* ---- the frame ring ----------------------------------------------------------------------- */
void sb_ring_reset(sb_ring *r, uint16_t channel_count, uint16_t scans_per_frame) {
    r->head = 0;
    r->tail = 0;
    r->fill = 0;
    r->channel_count = channel_count;
    r->scans_per_frame = scans_per_frame;
    r->next_index = 0;
    r->overflow_pending = 0;
    r->overflow_events = 0;
    r->dropped_scans = 0;
    r->sent_end = 0;
}

void sb_ring_push_scan(sb_ring *r, const uint16_t *codes) {
    sb_slot *slot = &r->slots[r->head % SB_RING_SLOTS];
    if (r->fill == 0) slot->first_index = r->next_index;
    sb_copy(&slot->samples[r->fill], codes, (size_t)r->channel_count * sizeof(uint16_t));
    r->fill += r->channel_count;
    r->next_index++;
    if (r->fill < (uint32_t)r->channel_count * r->scans_per_frame) return;
    r->fill = 0;
    if (r->head - r->tail >= SB_RING_SLOTS - 1) { /* no free slot after this one: discard it */
        if (!r->overflow_pending) r->overflow_events++;
        r->overflow_pending = 1;
        r->dropped_scans += r->scans_per_frame;
        return;
    }
    slot->scans = r->scans_per_frame;
    slot->flags = (uint16_t)((r->overflow_pending ? SB_FLAG_OVERFLOW : 0) | (slot->first_index == 0 ? SB_FLAG_FIRST : 0));
    r->overflow_pending = 0;
    SB_BARRIER();
    r->head = r->head + 1;
}

const sb_slot *sb_ring_peek(const sb_ring *r) {
    if (r->tail == r->head) return NULL;
    SB_BARRIER();
    return &r->slots[r->tail % SB_RING_SLOTS];
}

void sb_ring_pop(sb_ring *r) {
    const sb_slot *s = &r->slots[r->tail % SB_RING_SLOTS];
    r->sent_end = s->first_index + s->scans;
    SB_BARRIER();
    r->tail = r->tail + 1;
}

void sb_slot_frame(const sb_slot *s, uint32_t counter, uint8_t channel_mask, uint8_t channel_count,
                   uint8_t hdr[SB_HEADER_SIZE], uint32_t *crc) {
    uint16_t bytes = (uint16_t)(s->scans * channel_count * sizeof(uint16_t));
    sb_header h = {SB_PROTOCOL_VERSION, SB_TYPE_DATA, s->flags, counter, s->first_index,
                   channel_mask, channel_count, bytes};
    sb_encode_header(hdr, &h);
    *crc = sb_crc32_update(0, (const uint8_t *)s->samples, bytes);
}

/* ---- the device's command rules ----------------------------------------------------------- */
void sb_device_init(sb_device *d, uint32_t timer_clock_hz, uint32_t max_aggregate_rate) {
    sb_zero(d, sizeof *d);
    d->timer_clock_hz = timer_clock_hz;
    d->max_aggregate_rate = max_aggregate_rate;
}

static void sb_decide_config(sb_device *d, const sb_header *h, const uint8_t *payload, sb_decision *out) {
    sb_config c;
    if (!sb_unpack_config(payload, h->payload_length, &c)) {
        out->status = SB_ERR_MALFORMED;
        out->reason = "malformed CONFIG (the payload must be 16 bytes)";
        return;
    }
    if (c.channel_mask && d->streaming) { /* a stream ends only with STOP, whose reply says where */
        out->status = SB_ERR_BUSY;
        out->reason = "streaming: send STOP before a CONFIG that selects channels";
        return;
    }
    out->status = (uint8_t)sb_check_config(&c, d->timer_clock_hz, d->max_aggregate_rate, &out->result,
                                           &out->reason);
    if (out->status != SB_OK || !c.channel_mask) return; /* refused, or a rate query: nothing changes */
    d->config = out->result;
    d->configured = 1;
    out->action = SB_DO_CONFIGURE;
}

void sb_device_decide(sb_device *d, const sb_header *h, const uint8_t *payload, sb_decision *out) {
    sb_zero(out, sizeof *out);
    out->command = h->type;
    out->token = h->counter;
    out->status = SB_OK;
    out->reason = "";
    switch (h->type) {
    case SB_TYPE_HELLO: break;
    case SB_TYPE_CONFIG: sb_decide_config(d, h, payload, out); break;
    case SB_TYPE_START:
        if (d->streaming) {
            out->status = SB_ERR_BUSY;
            out->reason = "already streaming: send STOP first";
        } else if (!d->configured) {
            out->status = SB_ERR_NOT_CONFIGURED;
            out->reason = "START before a CONFIG selected channels";
        } else {
            d->streaming = 1;
            out->action = SB_DO_START;
        }
        break;
    case SB_TYPE_STOP:
        if (d->streaming) out->action = SB_DO_STOP;
        d->streaming = 0;
        break;
    default:
        out->status = SB_ERR_UNKNOWN_COMMAND;
        out->reason = "unknown command";
        break;
    }
}

size_t sb_device_reply(const sb_device *d, const sb_decision *dec, const sb_identity *id, const sb_ring *ring,
                       uint8_t *out, size_t capacity) {
    uint8_t body[SB_HELLO_BODY];
    size_t n = 0;
    if (dec->status == SB_OK) {
        switch (dec->command) {
        case SB_TYPE_HELLO: {
            sb_identity now = *id;
            now.streaming = d->streaming;
            n = sb_pack_hello_body(body, &now);
            break;
        }
        case SB_TYPE_CONFIG: n = sb_pack_config_body(body, &dec->result); break;
        case SB_TYPE_START: n = sb_pack_start_body(body, &d->config); break;
        case SB_TYPE_STOP: /* while idle: the last stream's counters, which the ring keeps until START */
            n = sb_pack_stop_body(body, ring->tail, ring->overflow_events, ring->dropped_scans, ring->sent_end);
            break;
        default: break;
        }
    }
    return sb_encode_reply(out, capacity, dec->command, dec->token, dec->status, body, n, dec->reason);
}
