/*
 * wil_runner.c - line-oriented test driver of the reference codec (tests only; uses stdio).
 *
 *   D <hex>                  feed the bytes to a fresh stream decoder; print one line per result:
 *                            "OK <version> <type> <seq> <fields...>" or "ERR <reason> [<v> <t> <s>]",
 *                            then "END"
 *   E <v> <t> <s> <fields>   encode; print "HEX <wire bytes>" or "ERR arg"
 *   C <hex>                  print "CRC <crc16 as 4 hex digits>"
 * Fields are decimal, in the order of docs/PROTOCOL.md section 3; text fields (motion_class,
 * STOP reason) are hex, "-" when empty.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "wheelintent_link.h"

#define LINE_MAX_CHARS 200000

static char line[LINE_MAX_CHARS];
static uint8_t bytes[LINE_MAX_CHARS / 2];

static int hexval(int c)
{
    if (c >= '0' && c <= '9') { return c - '0'; }
    if (c >= 'a' && c <= 'f') { return c - 'a' + 10; }
    if (c >= 'A' && c <= 'F') { return c - 'A' + 10; }
    return -1;
}

static size_t parse_hex(const char *s, uint8_t *out, size_t cap)
{
    size_t n = 0;
    if (strcmp(s, "-") == 0) { return 0; }
    while (s[0] && s[1] && n < cap) {
        int hi = hexval(s[0]), lo = hexval(s[1]);
        if (hi < 0 || lo < 0) { break; }
        out[n++] = (uint8_t)(hi * 16 + lo);
        s += 2;
    }
    return n;
}

static void print_hex(const uint8_t *p, size_t n)
{
    size_t i;
    if (n == 0) { printf(" -"); return; }
    putchar(' ');
    for (i = 0; i < n; ++i) { printf("%02x", p[i]); }
}

static const char *reason_name(int rc)
{
    switch (rc) {
    case WIL_ERR_COBS: return "cobs";
    case WIL_ERR_LENGTH: return "length";
    case WIL_ERR_CRC: return "crc";
    case WIL_ERR_VERSION: return "version";
    case WIL_ERR_TYPE: return "type";
    case WIL_ERR_PAYLOAD: return "payload";
    default: return "arg";
    }
}

static void print_msg(const wil_msg_t *m)
{
    printf("OK %u %u %u", m->version, m->type, m->seq);
    switch (m->type) {
    case WIL_HELLO:
        printf(" %u %u %u %lu", m->u.hello.min_version, m->u.hello.max_version, m->u.hello.capabilities,
               (unsigned long)m->u.hello.host_time_ms);
        break;
    case WIL_HEARTBEAT:
        printf(" %u %u %lu", m->u.heartbeat.tracking, m->u.heartbeat.frame_rate_cfps,
               (unsigned long)m->u.heartbeat.host_time_ms);
        break;
    case WIL_INTENT:
        printf(" %u %u %u %lu", m->u.intent.direction, m->u.intent.speed, m->u.intent.confidence_e4,
               (unsigned long)m->u.intent.window_timestamp_ms);
        print_hex((const uint8_t *)m->u.intent.motion_class, m->u.intent.motion_class_len);
        break;
    case WIL_STOP:
        print_hex(m->u.stop.reason, m->u.stop.reason_len);
        break;
    case WIL_CONFIG: {
        const wil_config_t *c = &m->u.config;
        printf(" %u %u %u %u %u %u %u %u %u %u %u", c->max_level, c->max_speed_pm, c->max_steer_pm,
               c->accel_pm_s, c->decel_pm_s, c->stop_decel_pm_s, c->steer_rate_pm_s, c->watchdog_ms,
               c->intent_max_age_ms, c->steer_hold_ms, c->min_frame_rate_cfps);
        break;
    }
    case WIL_CAPS: {
        const wil_caps_t *c = &m->u.caps;
        printf(" %u %u %u %u %u %u %u %u", c->hello_seq, c->version, c->min_version, c->max_version,
               c->capabilities, c->max_level, c->watchdog_ms, c->firmware);
        break;
    }
    case WIL_ACK:
        printf(" %u %u", m->u.ack.acked_seq, m->u.ack.acked_type);
        break;
    case WIL_NACK:
        printf(" %u %u %u", m->u.nack.acked_seq, m->u.nack.acked_type, m->u.nack.reason);
        break;
    case WIL_STATUS: {
        const wil_status_t *s = &m->u.status;
        printf(" %u %u %u %d %d %u %u %u %u %u %lu", s->state, s->speed_level, s->max_level, s->speed_pm,
               s->steering_pm, s->faults, s->watchdog_trips, s->rx_ok, s->rx_dropped, s->last_seq,
               (unsigned long)s->uptime_ms);
        break;
    }
    default:
        break;
    }
    putchar('\n');
}

static void do_decode(const char *hex)
{
    size_t n = parse_hex(hex, bytes, sizeof bytes), i;
    wil_decoder_t dec;
    wil_msg_t msg;
    wil_decoder_init(&dec);
    for (i = 0; i < n; ++i) {
        int rc;
        memset(&msg, 0, sizeof msg);
        rc = wil_decoder_push(&dec, bytes[i], &msg);
        if (rc == WIL_OK) {
            print_msg(&msg);
        } else if (rc == WIL_ERR_VERSION || rc == WIL_ERR_TYPE || rc == WIL_ERR_PAYLOAD) {
            printf("ERR %s %u %u %u\n", reason_name(rc), msg.version, msg.type, msg.seq);
        } else if (rc != WIL_NEED_MORE) {
            printf("ERR %s\n", reason_name(rc));
        }
    }
    printf("END\n");
}

static unsigned long next_num(char **cursor)
{
    char *tok = strtok(*cursor, " \t\r\n");
    *cursor = NULL;
    return tok ? strtoul(tok, NULL, 10) : 0ul;
}

static long next_signed(char **cursor)
{
    char *tok = strtok(*cursor, " \t\r\n");
    *cursor = NULL;
    return tok ? strtol(tok, NULL, 10) : 0l;
}

static void do_encode(char *args)
{
    wil_msg_t m;
    uint8_t out[WIL_MAX_WIRE];
    size_t len = 0;
    char *cur = args, *tok;
    memset(&m, 0, sizeof m);
    m.version = (uint8_t)next_num(&cur);
    m.type = (uint8_t)next_num(&cur);
    m.seq = (uint8_t)next_num(&cur);
    switch (m.type) {
    case WIL_HELLO:
        m.u.hello.min_version = (uint8_t)next_num(&cur); m.u.hello.max_version = (uint8_t)next_num(&cur);
        m.u.hello.capabilities = (uint16_t)next_num(&cur); m.u.hello.host_time_ms = (uint32_t)next_num(&cur);
        break;
    case WIL_HEARTBEAT:
        m.u.heartbeat.tracking = (uint8_t)next_num(&cur);
        m.u.heartbeat.frame_rate_cfps = (uint16_t)next_num(&cur);
        m.u.heartbeat.host_time_ms = (uint32_t)next_num(&cur);
        break;
    case WIL_INTENT:
        m.u.intent.direction = (uint8_t)next_num(&cur); m.u.intent.speed = (uint8_t)next_num(&cur);
        m.u.intent.confidence_e4 = (uint16_t)next_num(&cur);
        m.u.intent.window_timestamp_ms = (uint32_t)next_num(&cur);
        tok = strtok(NULL, " \t\r\n");
        if (tok) {
            m.u.intent.motion_class_len = (uint8_t)parse_hex(tok, (uint8_t *)m.u.intent.motion_class,
                                                             WIL_MAX_MOTION_CLASS);
        }
        break;
    case WIL_STOP:
        tok = strtok(cur, " \t\r\n");
        if (tok) { m.u.stop.reason_len = (uint8_t)parse_hex(tok, m.u.stop.reason, WIL_MAX_PAYLOAD); }
        break;
    case WIL_CONFIG:
        m.u.config.max_level = (uint8_t)next_num(&cur);
        m.u.config.max_speed_pm = (uint16_t)next_num(&cur); m.u.config.max_steer_pm = (uint16_t)next_num(&cur);
        m.u.config.accel_pm_s = (uint16_t)next_num(&cur); m.u.config.decel_pm_s = (uint16_t)next_num(&cur);
        m.u.config.stop_decel_pm_s = (uint16_t)next_num(&cur);
        m.u.config.steer_rate_pm_s = (uint16_t)next_num(&cur);
        m.u.config.watchdog_ms = (uint16_t)next_num(&cur);
        m.u.config.intent_max_age_ms = (uint16_t)next_num(&cur);
        m.u.config.steer_hold_ms = (uint16_t)next_num(&cur);
        m.u.config.min_frame_rate_cfps = (uint16_t)next_num(&cur);
        break;
    case WIL_CAPS:
        m.u.caps.hello_seq = (uint8_t)next_num(&cur); m.u.caps.version = (uint8_t)next_num(&cur);
        m.u.caps.min_version = (uint8_t)next_num(&cur); m.u.caps.max_version = (uint8_t)next_num(&cur);
        m.u.caps.capabilities = (uint16_t)next_num(&cur); m.u.caps.max_level = (uint8_t)next_num(&cur);
        m.u.caps.watchdog_ms = (uint16_t)next_num(&cur); m.u.caps.firmware = (uint16_t)next_num(&cur);
        break;
    case WIL_ACK:
        m.u.ack.acked_seq = (uint8_t)next_num(&cur); m.u.ack.acked_type = (uint8_t)next_num(&cur);
        break;
    case WIL_NACK:
        m.u.nack.acked_seq = (uint8_t)next_num(&cur); m.u.nack.acked_type = (uint8_t)next_num(&cur);
        m.u.nack.reason = (uint8_t)next_num(&cur);
        break;
    case WIL_STATUS:
        m.u.status.state = (uint8_t)next_num(&cur); m.u.status.speed_level = (uint8_t)next_num(&cur);
        m.u.status.max_level = (uint8_t)next_num(&cur);
        m.u.status.speed_pm = (int16_t)next_signed(&cur); m.u.status.steering_pm = (int16_t)next_signed(&cur);
        m.u.status.faults = (uint16_t)next_num(&cur); m.u.status.watchdog_trips = (uint16_t)next_num(&cur);
        m.u.status.rx_ok = (uint16_t)next_num(&cur); m.u.status.rx_dropped = (uint16_t)next_num(&cur);
        m.u.status.last_seq = (uint8_t)next_num(&cur); m.u.status.uptime_ms = (uint32_t)next_num(&cur);
        break;
    default:
        break;
    }
    if (wil_encode(&m, out, sizeof out, &len) != WIL_OK) {
        printf("ERR arg\n");
        return;
    }
    printf("HEX");
    print_hex(out, len);
    putchar('\n');
}

int main(void)
{
    while (fgets(line, sizeof line, stdin) != NULL) {
        size_t n = strlen(line);
        while (n > 0 && (line[n - 1] == '\n' || line[n - 1] == '\r')) { line[--n] = '\0'; }
        if (n >= 2 && line[0] == 'D' && line[1] == ' ') {
            do_decode(line + 2);
        } else if (n >= 2 && line[0] == 'E' && line[1] == ' ') {
            do_encode(line + 2);
        } else if (n >= 1 && line[0] == 'C') {
            size_t len = n >= 2 ? parse_hex(line + 2, bytes, sizeof bytes) : 0;
            printf("CRC %04x\n", wil_crc16(bytes, len));
        } else if (n == 0) {
            continue;
        } else {
            printf("ERR command\n");
        }
        fflush(stdout);
    }
    return 0;
}
