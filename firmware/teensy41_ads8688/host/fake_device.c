/* A fake Teensy 4.1 + ADS8688 for the host tests: speaks protocol v1 on a tty file descriptor.
 *
 * It uses spectrobot_frame.c unchanged (parser, replies, frame ring, CRCs), samples in real time from
 * CLOCK_MONOTONIC instead of a hardware timer, and writes without blocking, so a stalled reader fills
 * the ring and produces real overflow frames. Faults are injected on request; see usage().
 * The sample of channel c at scan i is (i * 40503 + c * 7919) mod 65536.
 * On exit it prints "frames_sent=N overflow_events=N dropped_scans=N" on stdout.
 */
#define _GNU_SOURCE /* ppoll: sub-millisecond waits */
#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "../spectrobot_frame.h"

#define MAX_FAULTS 16
#define TX_CAPACITY (16 * 1024) /* roughly the Teensy's USB transmit buffers */
#define MAX_BURST 4096 /* scans generated per loop at most, so a late loop cannot stall commands */

typedef struct {
    int fd;
    int version;
    int silent;
    long junk;
    int mid_stream;
    uint32_t clock_hz;
    uint32_t max_rate;
    long exit_after;
    const char *reject_reason; /* refuse every CONFIG that selects channels, with this reason */
    long stall_at, stall_ms;
    long corrupt[MAX_FAULTS], corrupt_header[MAX_FAULTS], drop[MAX_FAULTS];
    int n_corrupt, n_corrupt_header, n_drop;
} options;

typedef struct {
    options opt;
    sb_parser parser;
    sb_config_result config;
    int configured, streaming;
    sb_ring ring;
    uint32_t counter, frames_sent, total_frames;
    uint64_t scans_made;
    double t0, stall_until;
    uint8_t tx[TX_CAPACITY];
    size_t tx_start, tx_len;
} device;

static volatile sig_atomic_t stop_requested = 0;
static device dev; /* large (the ring); static keeps it off the stack */

static void on_signal(int sig) {
    (void)sig;
    stop_requested = 1;
}

static double now_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + ts.tv_nsec * 1e-9;
}

static void usage(const char *argv0) {
    fprintf(stderr,
            "usage: %s --fd N [options]\n"
            "  --version V          protocol version to speak (default 1)\n"
            "  --silent             never answer\n"
            "  --junk N             write N junk bytes before the first reply\n"
            "  --mid-stream         already streaming channel 0 at 20 kS/s when started\n"
            "  --clock HZ           sampling timer clock (default 24000000)\n"
            "  --max-rate SPS       aggregate rate limit (default 500000)\n"
            "  --corrupt K          flip a payload bit of data frame K (counter since START; repeatable)\n"
            "  --corrupt-header K   flip a header bit of data frame K (repeatable)\n"
            "  --drop K             never send data frame K (repeatable)\n"
            "  --stall-at K --stall-ms MS   stop sending for MS ms after frame K (ring overflows)\n"
            "  --exit-after K       close the port and exit after K data frames (an unplug)\n"
            "  --reject-config WHY  refuse every CONFIG that selects channels (status busy, reason WHY)\n",
            argv0);
}

static int add_fault(long *list, int *n, const char *value) {
    if (*n >= MAX_FAULTS) return 0;
    list[(*n)++] = strtol(value, NULL, 10);
    return 1;
}

static int parse_options(int argc, char **argv, options *o) {
    memset(o, 0, sizeof *o);
    o->fd = -1;
    o->version = SB_PROTOCOL_VERSION;
    o->clock_hz = 24000000u;
    o->max_rate = 500000u;
    o->exit_after = -1;
    o->stall_at = -1;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        const char *v = i + 1 < argc ? argv[i + 1] : NULL;
        int ok = 1, takes_value = 1;
        if (!strcmp(a, "--silent")) o->silent = 1, takes_value = 0;
        else if (!strcmp(a, "--mid-stream")) o->mid_stream = 1, takes_value = 0;
        else if (!v) ok = 0;
        else if (!strcmp(a, "--fd")) o->fd = atoi(v);
        else if (!strcmp(a, "--version")) o->version = atoi(v);
        else if (!strcmp(a, "--junk")) o->junk = atol(v);
        else if (!strcmp(a, "--clock")) o->clock_hz = (uint32_t)strtoul(v, NULL, 10);
        else if (!strcmp(a, "--max-rate")) o->max_rate = (uint32_t)strtoul(v, NULL, 10);
        else if (!strcmp(a, "--corrupt")) ok = add_fault(o->corrupt, &o->n_corrupt, v);
        else if (!strcmp(a, "--corrupt-header")) ok = add_fault(o->corrupt_header, &o->n_corrupt_header, v);
        else if (!strcmp(a, "--drop")) ok = add_fault(o->drop, &o->n_drop, v);
        else if (!strcmp(a, "--stall-at")) o->stall_at = atol(v);
        else if (!strcmp(a, "--stall-ms")) o->stall_ms = atol(v);
        else if (!strcmp(a, "--exit-after")) o->exit_after = atol(v);
        else if (!strcmp(a, "--reject-config")) o->reject_reason = v;
        else ok = 0;
        if (!ok) return 0;
        i += takes_value;
    }
    return o->fd >= 0;
}

static int in_list(const long *list, int n, long k) {
    for (int i = 0; i < n; i++)
        if (list[i] == k) return 1;
    return 0;
}

/* ---- transmit queue ---------------------------------------------------------------------- */
static size_t tx_room(const device *d) { return TX_CAPACITY - d->tx_len; }

static void tx_append(device *d, const uint8_t *bytes, size_t n) {
    if (n > tx_room(d)) return; /* callers check; replies are tiny */
    if (d->tx_start + d->tx_len + n > TX_CAPACITY) {
        memmove(d->tx, d->tx + d->tx_start, d->tx_len);
        d->tx_start = 0;
    }
    memcpy(d->tx + d->tx_start + d->tx_len, bytes, n);
    d->tx_len += n;
}

/* Returns 0 when the other side is gone for good. */
static int tx_flush(device *d) {
    while (d->tx_len) {
        ssize_t w = write(d->opt.fd, d->tx + d->tx_start, d->tx_len);
        if (w > 0) {
            d->tx_start += (size_t)w;
            d->tx_len -= (size_t)w;
            continue;
        }
        if (w < 0 && (errno == EAGAIN || errno == EINTR)) break;
        if (w < 0 && errno == EIO) { /* no reader on the slave: like a Teensy without a host, discard */
            d->tx_len = 0;
            break;
        }
        return 0;
    }
    if (!d->tx_len) d->tx_start = 0;
    return 1;
}

/* ---- commands ---------------------------------------------------------------------------- */
static void send_reply(device *d, uint8_t type, uint32_t token, uint8_t status, const uint8_t *body,
                       size_t body_len, const char *reason) {
    uint8_t frame[SB_HEADER_SIZE + 1 + SB_HELLO_BODY + SB_MAX_REASON + SB_TRAILER_SIZE];
    size_t n = sb_encode_reply(frame, sizeof frame, type, token, status, body, body_len, reason);
    frame[4] = (uint8_t)d->opt.version; /* a device of another version: re-seal the header */
    sb_put_u16(frame + 24, sb_crc16(frame, 24));
    tx_append(d, frame, n);
}

static void stop_stream(device *d) {
    d->streaming = 0;
    d->stall_until = 0;
}

static void start_stream(device *d) {
    sb_ring_reset(&d->ring, d->config.channel_count, d->config.scans_per_frame);
    d->counter = 0;
    d->frames_sent = 0;
    d->scans_made = 0;
    d->t0 = now_s();
    d->streaming = 1;
}

static void handle_hello(device *d, uint32_t token) {
    sb_identity id = {{0, 1, 0}, (uint8_t)d->streaming, d->opt.max_rate, d->opt.clock_hz, 4242u,
                      "fake Teensy 4.1", "ADS8688 (fake)"};
    uint8_t body[SB_HELLO_BODY];
    sb_pack_hello_body(body, &id);
    body[0] = (uint8_t)d->opt.version;
    send_reply(d, SB_TYPE_HELLO, token, SB_OK, body, sizeof body, NULL);
}

static void handle_config(device *d, uint32_t token, const uint8_t *payload, size_t n) {
    sb_config c;
    sb_config_result r;
    const char *reason = "malformed CONFIG";
    stop_stream(d);
    if (!sb_unpack_config(payload, n, &c)) {
        send_reply(d, SB_TYPE_CONFIG, token, SB_ERR_MALFORMED, NULL, 0, reason);
        return;
    }
    int status = sb_check_config(&c, d->opt.clock_hz, d->opt.max_rate, &r, &reason);
    if (status == SB_OK && c.channel_mask && d->opt.reject_reason) {
        status = SB_ERR_BUSY;
        reason = d->opt.reject_reason;
    }
    if (status != SB_OK) {
        send_reply(d, SB_TYPE_CONFIG, token, (uint8_t)status, NULL, 0, reason);
        return;
    }
    d->config = r;
    d->configured = r.channel_mask != 0;
    uint8_t body[SB_CONFIG_BODY];
    send_reply(d, SB_TYPE_CONFIG, token, SB_OK, body, sb_pack_config_body(body, &r), NULL);
}

static void handle_start(device *d, uint32_t token) {
    if (!d->configured) {
        send_reply(d, SB_TYPE_START, token, SB_ERR_NOT_CONFIGURED, NULL, 0, "START before CONFIG selected channels");
        return;
    }
    uint8_t body[SB_START_BODY];
    send_reply(d, SB_TYPE_START, token, SB_OK, body, sb_pack_start_body(body, &d->config), NULL);
    start_stream(d);
}

static void handle_stop(device *d, uint32_t token) {
    uint8_t body[SB_STOP_BODY];
    stop_stream(d);
    sb_pack_stop_body(body, d->frames_sent, d->ring.overflow_events, d->ring.dropped_scans);
    send_reply(d, SB_TYPE_STOP, token, SB_OK, body, sizeof body, NULL);
}

static void write_junk(device *d);

static void handle_command(device *d, const sb_header *h, const uint8_t *payload) {
    if (d->opt.silent) return;
    write_junk(d); /* once, on the first command: the host has the port open, so no byte is flushed away */
    switch (h->type) {
    case SB_TYPE_HELLO: handle_hello(d, h->counter); break;
    case SB_TYPE_CONFIG: handle_config(d, h->counter, payload, h->payload_length); break;
    case SB_TYPE_START: handle_start(d, h->counter); break;
    case SB_TYPE_STOP: handle_stop(d, h->counter); break;
    default: send_reply(d, h->type, h->counter, SB_ERR_UNKNOWN_COMMAND, NULL, 0, "unknown command"); break;
    }
}

static void read_commands(device *d) {
    uint8_t buf[512];
    for (;;) {
        ssize_t n = read(d->opt.fd, buf, sizeof buf);
        if (n <= 0) return; /* EAGAIN, or EIO while no one has the slave open */
        for (ssize_t i = 0; i < n; i++)
            if (sb_parser_push(&d->parser, buf[i])) handle_command(d, &d->parser.header, d->parser.payload);
    }
}

/* ---- sampling and sending ---------------------------------------------------------------- */
static uint16_t sample_code(uint64_t scan, unsigned channel) {
    return (uint16_t)((uint32_t)scan * 40503u + channel * 7919u);
}

static void acquire(device *d) {
    double rate = (double)d->opt.clock_hz / d->config.period_ticks;
    uint64_t due = (uint64_t)((now_s() - d->t0) * rate);
    uint16_t codes[SB_ADC_CHANNELS];
    for (int burst = 0; d->scans_made < due && burst < MAX_BURST; burst++, d->scans_made++) {
        unsigned k = 0;
        for (unsigned ch = 0; ch < SB_ADC_CHANNELS; ch++)
            if (d->config.channel_mask >> ch & 1u) codes[k++] = sample_code(d->scans_made, ch);
        sb_ring_push_scan(&d->ring, codes);
    }
}

/* Moves committed frames from the ring to the transmit queue, applying the injected faults. */
static void send_frames(device *d) {
    const sb_slot *slot;
    uint8_t frame[SB_HEADER_SIZE + SB_SLOT_SAMPLES * 2 + SB_TRAILER_SIZE];
    while (now_s() >= d->stall_until && (slot = sb_ring_peek(&d->ring)) != NULL) {
        size_t bytes = (size_t)slot->scans * d->config.channel_count * 2;
        size_t total = SB_HEADER_SIZE + bytes + SB_TRAILER_SIZE;
        if (tx_room(d) < total) return;
        uint32_t crc;
        long k = d->counter;
        sb_slot_frame(slot, d->counter++, d->config.channel_mask, d->config.channel_count, frame, &crc);
        memcpy(frame + SB_HEADER_SIZE, slot->samples, bytes);
        sb_put_u32(frame + SB_HEADER_SIZE + bytes, crc);
        sb_ring_pop(&d->ring);
        if (in_list(d->opt.corrupt, d->opt.n_corrupt, k)) frame[SB_HEADER_SIZE + bytes / 2] ^= 0x10;
        if (in_list(d->opt.corrupt_header, d->opt.n_corrupt_header, k)) frame[10] ^= 0x01;
        if (!in_list(d->opt.drop, d->opt.n_drop, k)) tx_append(d, frame, total);
        d->frames_sent++;
        d->total_frames++;
        if (k == d->opt.stall_at) d->stall_until = now_s() + d->opt.stall_ms / 1000.0;
        if (d->opt.exit_after >= 0 && (long)d->total_frames >= d->opt.exit_after) stop_requested = 1;
    }
}

static void write_junk(device *d) {
    static int written = 0;
    uint8_t junk[256];
    if (written++) return;
    uint32_t x = 12345u;
    for (long left = d->opt.junk; left > 0;) {
        size_t n = left < (long)sizeof junk ? (size_t)left : sizeof junk;
        for (size_t i = 0; i < n; i++) {
            x = x * 1103515245u + 12345u;
            junk[i] = (uint8_t)(x >> 16);
        }
        while (tx_room(d) < n && tx_flush(d)) nanosleep(&(struct timespec){0, 1000000}, NULL);
        tx_append(d, junk, n);
        left -= (long)n;
    }
}

static void begin_mid_stream(device *d) {
    sb_config c = {0x01, {0}, 20000000u};
    const char *reason;
    if (sb_check_config(&c, d->opt.clock_hz, d->opt.max_rate, &d->config, &reason) != SB_OK) return;
    d->configured = 1;
    start_stream(d);
    d->t0 -= 0.05; /* as if it had been running for a while */
}

static int run(device *d) {
    struct pollfd pfd = {d->opt.fd, POLLIN, 0};
    sb_parser_init(&d->parser);
    if (d->opt.mid_stream) begin_mid_stream(d);
    while (!stop_requested) {
        pfd.events = (short)(POLLIN | (d->tx_len ? POLLOUT : 0));
        struct timespec wait = {0, 500000}; /* 0.5 ms: frames are due every ~1-2 ms */
        if (ppoll(&pfd, 1, &wait, NULL) < 0 && errno != EINTR) return 1;
        if (pfd.revents & POLLIN) read_commands(d);
        if (d->streaming) {
            acquire(d);
            send_frames(d);
        }
        if (!tx_flush(d)) return 1;
    }
    return 0;
}

int main(int argc, char **argv) {
    if (!parse_options(argc, argv, &dev.opt)) {
        usage(argv[0]);
        return 2;
    }
    signal(SIGTERM, on_signal);
    signal(SIGINT, on_signal);
    signal(SIGPIPE, SIG_IGN);
    fcntl(dev.opt.fd, F_SETFL, fcntl(dev.opt.fd, F_GETFL) | O_NONBLOCK);
    int rc = run(&dev);
    close(dev.opt.fd);
    printf("frames_sent=%lu overflow_events=%lu dropped_scans=%llu\n", (unsigned long)dev.total_frames,
           (unsigned long)dev.ring.overflow_events, (unsigned long long)dev.ring.dropped_scans);
    return rc;
}
