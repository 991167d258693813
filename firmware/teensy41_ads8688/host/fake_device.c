/* A fake Teensy 4.1 + ADS8688 for the host tests: speaks protocol v1 on a tty file descriptor.
 *
 * It uses spectrobot_frame.c unchanged (parser, replies, frame ring, CRCs), samples in real time from
 * CLOCK_MONOTONIC instead of a hardware timer, and writes without blocking, so a stalled reader fills
 * the ring and produces real overflow frames. Faults are injected on request; see usage().
 * The command rules are the firmware's own (sb_device_decide/sb_device_reply in spectrobot_frame.c).
 * The sample of channel c at scan i is (i * 40503 + c * 7919) mod 65536.
 * On exit it prints the totals of the host's streams on stdout:
 * "frames_sent=N overflow_events=N dropped_scans=N scans_sent=N streams=N stream_ends=E1,E2,...".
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
#define MAX_STREAMS 64
#define TX_CAPACITY (16 * 1024) /* roughly the Teensy's USB transmit buffers */
#define MAX_BURST 4096 /* scans generated per loop at most, so a late loop cannot stall commands */

typedef struct {
    int fd;
    int version;
    int silent, babble;
    long junk;
    int mid_stream;
    uint32_t clock_hz;
    uint32_t max_rate;
    long exit_after, exit_on_command, mute_after;
    const char *reject_reason; /* refuse every CONFIG that selects channels, with this reason */
    long stall_at, stall_ms;
    long corrupt[MAX_FAULTS], corrupt_header[MAX_FAULTS], drop[MAX_FAULTS], truncate[MAX_FAULTS],
        false_sync[MAX_FAULTS], forge_index[MAX_FAULTS], forge_counter[MAX_FAULTS];
    int n_corrupt, n_corrupt_header, n_drop, n_truncate, n_false_sync, n_forge_index, n_forge_counter;
} options;

typedef struct {
    options opt;
    sb_parser parser;
    sb_device state; /* the protocol's command rules, as the firmware runs them */
    sb_identity identity;
    sb_ring ring;
    long commands;
    int muted;
    uint32_t total_frames; /* data frames taken from the ring, ever: the fault triggers count these */
    int earlier_session;   /* the current stream was running before the host came (--mid-stream) */
    uint64_t sent_frames, total_scans, total_dropped, total_overflows, streams; /* the host's streams */
    uint64_t ends[MAX_STREAMS]; /* each host stream's end_index, as its STOP reply reports it */
    int n_ends;
    uint64_t scans_made;
    double t0, stall_until, next_babble;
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
            "  --babble             another device: never answers, prints a text line every 10 ms\n"
            "  --junk N             write N junk bytes before the first reply\n"
            "  --mid-stream         already streaming channel 0 at 20 kS/s when started\n"
            "  --clock HZ           sampling timer clock (default 24000000)\n"
            "  --max-rate SPS       aggregate rate limit (default 500000)\n"
            "  --corrupt K          flip a payload bit of data frame K (counter since START; repeatable)\n"
            "  --corrupt-header K   flip a header bit of data frame K (repeatable)\n"
            "  --forge-index K      add 1000000 to data frame K's first_index and re-seal its header CRC\n"
            "                       (a corrupted header that passes the CRC-16; repeatable)\n"
            "  --forge-counter K    add 1000 to data frame K's counter, header CRC re-sealed (repeatable)\n"
            "  --truncate K         send only the first half of data frame K (repeatable)\n"
            "  --false-sync K       write a sync word and 30 random bytes before data frame K (repeatable)\n"
            "  --drop K             never send data frame K (repeatable)\n"
            "  --stall-at K --stall-ms MS   stop sending for MS ms after frame K (ring overflows)\n"
            "  --mute-after K       after K data frames in all, put none on the wire until the next START\n"
            "                       (once)\n"
            "                       (they count as sent: the frames before a STOP are lost)\n"
            "  --exit-after K       close the port and exit after K data frames (an unplug)\n"
            "  --exit-on-command N  close the port and exit when the N-th command arrives, unanswered\n"
            "  --reject-config WHY  refuse every CONFIG that selects channels (status busy, reason WHY)\n"
            "On exit it prints the totals over all streams: frames_sent, overflow_events, dropped_scans,\n"
            "scans_sent (the sum of the streams' end indices), streams and stream_ends (each end index).\n",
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
    o->exit_after = o->exit_on_command = o->mute_after = -1;
    o->stall_at = -1;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        const char *v = i + 1 < argc ? argv[i + 1] : NULL;
        int ok = 1, takes_value = 1;
        if (!strcmp(a, "--silent")) o->silent = 1, takes_value = 0;
        else if (!strcmp(a, "--babble")) o->babble = 1, takes_value = 0;
        else if (!strcmp(a, "--mid-stream")) o->mid_stream = 1, takes_value = 0;
        else if (!v) ok = 0;
        else if (!strcmp(a, "--fd")) o->fd = atoi(v);
        else if (!strcmp(a, "--version")) o->version = atoi(v);
        else if (!strcmp(a, "--junk")) o->junk = atol(v);
        else if (!strcmp(a, "--clock")) o->clock_hz = (uint32_t)strtoul(v, NULL, 10);
        else if (!strcmp(a, "--max-rate")) o->max_rate = (uint32_t)strtoul(v, NULL, 10);
        else if (!strcmp(a, "--corrupt")) ok = add_fault(o->corrupt, &o->n_corrupt, v);
        else if (!strcmp(a, "--corrupt-header")) ok = add_fault(o->corrupt_header, &o->n_corrupt_header, v);
        else if (!strcmp(a, "--forge-index")) ok = add_fault(o->forge_index, &o->n_forge_index, v);
        else if (!strcmp(a, "--forge-counter")) ok = add_fault(o->forge_counter, &o->n_forge_counter, v);
        else if (!strcmp(a, "--truncate")) ok = add_fault(o->truncate, &o->n_truncate, v);
        else if (!strcmp(a, "--false-sync")) ok = add_fault(o->false_sync, &o->n_false_sync, v);
        else if (!strcmp(a, "--drop")) ok = add_fault(o->drop, &o->n_drop, v);
        else if (!strcmp(a, "--stall-at")) o->stall_at = atol(v);
        else if (!strcmp(a, "--stall-ms")) o->stall_ms = atol(v);
        else if (!strcmp(a, "--mute-after")) o->mute_after = atol(v);
        else if (!strcmp(a, "--exit-after")) o->exit_after = atol(v);
        else if (!strcmp(a, "--exit-on-command")) o->exit_on_command = atol(v);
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
static void reseal_version(device *d, uint8_t *frame) {
    frame[4] = (uint8_t)d->opt.version; /* a device of another version: re-seal the header */
    sb_put_u16(frame + 24, sb_crc16(frame, 24));
}

/* The previous stream's counters join the totals before the ring forgets them (not those of a stream
 * that an earlier session started). */
static void start_stream(device *d) {
    if (!d->earlier_session && d->streams > 0) {
        if (d->n_ends < MAX_STREAMS) d->ends[d->n_ends++] = d->ring.sent_end;
        d->sent_frames += d->ring.tail;
        d->total_scans += d->ring.sent_end;
        d->total_dropped += d->ring.dropped_scans;
        d->total_overflows += d->ring.overflow_events;
    }
    d->earlier_session = 0;
    d->streams++;
    sb_ring_reset(&d->ring, d->state.config.channel_count, d->state.config.scans_per_frame);
    d->scans_made = 0;
    d->t0 = now_s();
    d->stall_until = 0;
    if (d->muted) d->opt.mute_after = -1; /* once: the next stream is heard again */
    d->muted = 0;
}

static void write_junk(device *d);

static void handle_command(device *d, const sb_header *h, const uint8_t *payload) {
    if (++d->commands == d->opt.exit_on_command) stop_requested = 1;
    if (d->opt.silent || d->opt.babble || stop_requested) return;
    write_junk(d); /* once, on the first command: the host has the port open, so no byte is flushed away */
    sb_decision dec;
    uint8_t frame[SB_HEADER_SIZE + 1 + SB_HELLO_BODY + SB_MAX_REASON + SB_TRAILER_SIZE];
    if (h->type == SB_TYPE_CONFIG && d->opt.reject_reason && h->payload_length >= 1 && payload[0]) {
        size_t n = sb_encode_reply(frame, sizeof frame, SB_TYPE_CONFIG, h->counter, SB_ERR_BUSY, NULL, 0,
                                   d->opt.reject_reason);
        reseal_version(d, frame);
        tx_append(d, frame, n);
        return;
    }
    sb_device_decide(&d->state, h, payload, &dec);
    /* SB_DO_STOP: sampling stops with the decision (acquire() runs only while streaming); SB_DO_CONFIGURE:
     * there is no ADC to program */
    size_t n = sb_device_reply(&d->state, &dec, &d->identity, &d->ring, frame, sizeof frame);
    if (d->opt.version != SB_PROTOCOL_VERSION) { /* another version's device: its header and HELLO say so */
        if (dec.command == SB_TYPE_HELLO && dec.status == SB_OK) {
            size_t payload_len = n - SB_HEADER_SIZE - SB_TRAILER_SIZE;
            frame[SB_HEADER_SIZE + 1] = (uint8_t)d->opt.version; /* after the status byte */
            sb_put_u32(frame + n - SB_TRAILER_SIZE, sb_crc32_update(0, frame + SB_HEADER_SIZE, payload_len));
        }
        reseal_version(d, frame);
    }
    tx_append(d, frame, n);
    if (dec.action == SB_DO_START) start_stream(d); /* after the reply: no data frame may precede it */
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
    double rate = (double)d->opt.clock_hz / d->state.config.period_ticks;
    uint64_t due = (uint64_t)((now_s() - d->t0) * rate);
    uint16_t codes[SB_ADC_CHANNELS];
    for (int burst = 0; d->scans_made < due && burst < MAX_BURST; burst++, d->scans_made++) {
        unsigned k = 0;
        for (unsigned ch = 0; ch < SB_ADC_CHANNELS; ch++)
            if (d->state.config.channel_mask >> ch & 1u) codes[k++] = sample_code(d->scans_made, ch);
        sb_ring_push_scan(&d->ring, codes);
    }
}

/* A frame whose header was corrupted in a way the CRC-16 cannot see: the field changed, the CRC re-sealed. */
static void forge_header(uint8_t *frame, long counter_delta, uint64_t index_delta) {
    sb_put_u32(frame + 8, sb_get_u32(frame + 8) + (uint32_t)counter_delta);
    sb_put_u64(frame + 12, sb_get_u64(frame + 12) + index_delta);
    sb_put_u16(frame + 24, sb_crc16(frame, 24));
}

static void false_sync(device *d) {
    uint8_t bytes[4 + 30] = {SB_SYNC0, SB_SYNC1, SB_SYNC2, SB_SYNC3};
    for (size_t i = 4; i < sizeof bytes; i++) bytes[i] = (uint8_t)(i * 37u + 11u);
    if (tx_room(d) >= sizeof bytes) tx_append(d, bytes, sizeof bytes);
}

/* Moves committed frames from the ring to the transmit queue, applying the injected faults. */
static void send_frames(device *d) {
    const sb_slot *slot;
    const options *o = &d->opt;
    uint8_t frame[SB_HEADER_SIZE + SB_SLOT_SAMPLES * 2 + SB_TRAILER_SIZE];
    while (now_s() >= d->stall_until && (slot = sb_ring_peek(&d->ring)) != NULL) {
        size_t bytes = (size_t)slot->scans * d->state.config.channel_count * 2;
        size_t total = SB_HEADER_SIZE + bytes + SB_TRAILER_SIZE;
        if (tx_room(d) < total + 64) return;
        uint32_t crc;
        long k = (long)d->ring.tail; /* the frame counter: frames sent since START */
        sb_slot_frame(slot, (uint32_t)k, d->state.config.channel_mask, d->state.config.channel_count, frame, &crc);
        memcpy(frame + SB_HEADER_SIZE, slot->samples, bytes);
        sb_put_u32(frame + SB_HEADER_SIZE + bytes, crc);
        sb_ring_pop(&d->ring);
        if (o->mute_after >= 0 && (long)d->total_frames >= o->mute_after) d->muted = 1;
        if (in_list(o->corrupt, o->n_corrupt, k)) frame[SB_HEADER_SIZE + bytes / 2] ^= 0x10;
        if (in_list(o->corrupt_header, o->n_corrupt_header, k)) frame[10] ^= 0x01;
        if (in_list(o->forge_index, o->n_forge_index, k)) forge_header(frame, 0, 1000000u);
        if (in_list(o->forge_counter, o->n_forge_counter, k)) forge_header(frame, 1000, 0);
        if (in_list(o->false_sync, o->n_false_sync, k)) false_sync(d);
        if (in_list(o->truncate, o->n_truncate, k)) total /= 2;
        if (!in_list(o->drop, o->n_drop, k) && !d->muted) tx_append(d, frame, total);
        d->total_frames++;
        if (k == o->stall_at) d->stall_until = now_s() + o->stall_ms / 1000.0;
        if (o->exit_after >= 0 && (long)d->total_frames >= o->exit_after) stop_requested = 1;
    }
}

static void babble(device *d) {
    static const char line[] = "T=23.5C RH=41%\r\n"; /* what a sensor board on a serial port might print */
    if (now_s() < d->next_babble || tx_room(d) < sizeof line) return;
    tx_append(d, (const uint8_t *)line, sizeof line - 1);
    d->next_babble = now_s() + 0.01;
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
    uint8_t payload[SB_CONFIG_PAYLOAD];
    sb_config c = {0x01, {0}, 20000000u};
    sb_header h = {SB_PROTOCOL_VERSION, SB_TYPE_CONFIG, 0, 0, 0, 0, 0, SB_CONFIG_PAYLOAD};
    sb_decision dec;
    sb_pack_config(payload, &c);
    sb_device_decide(&d->state, &h, payload, &dec);
    h.type = SB_TYPE_START;
    h.payload_length = 0;
    sb_device_decide(&d->state, &h, NULL, &dec);
    if (dec.action != SB_DO_START) return;
    start_stream(d);
    d->earlier_session = 1; /* not one of the host's streams */
    d->streams = 0;
    d->t0 -= 0.05; /* as if it had been running for a while */
}

static int run(device *d) {
    struct pollfd pfd = {d->opt.fd, POLLIN, 0};
    sb_parser_init(&d->parser);
    sb_device_init(&d->state, d->opt.clock_hz, d->opt.max_rate);
    sb_ring_reset(&d->ring, 0, 0);
    if (d->opt.mid_stream) begin_mid_stream(d);
    while (!stop_requested) {
        pfd.events = (short)(POLLIN | (d->tx_len ? POLLOUT : 0));
        struct timespec wait = {0, 500000}; /* 0.5 ms: frames are due every ~1-2 ms */
        if (ppoll(&pfd, 1, &wait, NULL) < 0 && errno != EINTR) return 1;
        if (pfd.revents & POLLIN) read_commands(d);
        if (d->state.streaming) {
            acquire(d);
            send_frames(d);
        }
        if (d->opt.babble) babble(d);
        if (!tx_flush(d)) return 1;
    }
    return 0;
}

int main(int argc, char **argv) {
    if (!parse_options(argc, argv, &dev.opt)) {
        usage(argv[0]);
        return 2;
    }
    dev.identity = (sb_identity){{0, 2, 0}, 0, dev.opt.max_rate, dev.opt.clock_hz, 4242u, "fake Teensy 4.1",
                                 "ADS8688 (fake)"};
    signal(SIGTERM, on_signal);
    signal(SIGINT, on_signal);
    signal(SIGPIPE, SIG_IGN);
    fcntl(dev.opt.fd, F_SETFL, fcntl(dev.opt.fd, F_GETFL) | O_NONBLOCK);
    int rc = run(&dev);
    close(dev.opt.fd);
    start_stream(&dev); /* adds the last stream to the totals */
    printf("frames_sent=%llu overflow_events=%llu dropped_scans=%llu scans_sent=%llu streams=%llu stream_ends=",
           (unsigned long long)dev.sent_frames, (unsigned long long)dev.total_overflows,
           (unsigned long long)dev.total_dropped, (unsigned long long)dev.total_scans,
           (unsigned long long)(dev.streams - 1));
    for (int i = 0; i < dev.n_ends; i++) printf("%s%llu", i ? "," : "", (unsigned long long)dev.ends[i]);
    printf("\n");
    return rc;
}
