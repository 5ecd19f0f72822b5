/* wheelintent_link.c - reference codec of the wheelintent serial protocol v1 (docs/PROTOCOL.md). */
#include "wheelintent_link.h"

#include <string.h>

uint16_t wil_crc16(const uint8_t *data, size_t len)
{
    uint16_t crc = 0xFFFFu;
    size_t i;
    int bit;
    for (i = 0; i < len; ++i) {
        crc = (uint16_t)(crc ^ ((uint16_t)data[i] << 8));
        for (bit = 0; bit < 8; ++bit) {
            crc = (crc & 0x8000u) ? (uint16_t)((crc << 1) ^ 0x1021u) : (uint16_t)(crc << 1);
        }
    }
    return crc;
}

size_t wil_cobs_encode(const uint8_t *in, size_t len, uint8_t *out)
{
    size_t read = 0, write = 1, code_at = 0;
    uint8_t code = 1;
    while (read < len) {
        if (in[read] == 0) {
            out[code_at] = code;
            code = 1;
            code_at = write++;
            ++read;
        } else {
            out[write++] = in[read++];
            ++code;
            if (code == 0xFFu) {
                out[code_at] = code;
                code = 1;
                if (read == len) {
                    return write;          /* canonical: no empty block after a final 254-run */
                }
                code_at = write++;
            }
        }
    }
    out[code_at] = code;
    return write;
}

int wil_cobs_decode(const uint8_t *in, size_t len, uint8_t *out, size_t cap, size_t *out_len)
{
    size_t i = 0, n = 0, j;
    while (i < len) {
        uint8_t code = in[i];
        size_t end;
        if (code == 0) {
            return WIL_ERR_COBS;
        }
        end = i + code;
        if (end > len) {
            return WIL_ERR_COBS;
        }
        for (j = i + 1; j < end; ++j) {
            if (in[j] == 0) {
                return WIL_ERR_COBS;
            }
            if (n >= cap) {
                return WIL_ERR_LENGTH;
            }
            out[n++] = in[j];
        }
        i = end;
        if (code != 0xFFu && i < len) {
            if (n >= cap) {
                return WIL_ERR_LENGTH;
            }
            out[n++] = 0;
        }
    }
    *out_len = n;
    return WIL_OK;
}

static void put16(uint8_t *p, uint16_t v) { p[0] = (uint8_t)(v & 0xFFu); p[1] = (uint8_t)(v >> 8); }
static void put32(uint8_t *p, uint32_t v)
{
    put16(p, (uint16_t)(v & 0xFFFFu));
    put16(p + 2, (uint16_t)(v >> 16));
}
static uint16_t get16(const uint8_t *p) { return (uint16_t)(p[0] | ((uint16_t)p[1] << 8)); }
static uint32_t get32(const uint8_t *p) { return (uint32_t)get16(p) | ((uint32_t)get16(p + 2) << 16); }

void wil_config_default(wil_config_t *cfg)
{
    cfg->max_level = 5;
    cfg->max_speed_pm = 1000;
    cfg->max_steer_pm = 500;
    cfg->accel_pm_s = 400;
    cfg->decel_pm_s = 600;
    cfg->stop_decel_pm_s = 2000;
    cfg->steer_rate_pm_s = 2000;
    cfg->watchdog_ms = 300;
    cfg->intent_max_age_ms = 500;
    cfg->steer_hold_ms = 1000;
    cfg->min_frame_rate_cfps = 500;
}

#define IN_RANGE(v, lo, hi) ((v) >= (lo) && (v) <= (hi))

int wil_config_valid(const wil_config_t *c)
{
    return IN_RANGE(c->max_level, 1u, 10u) && c->max_speed_pm <= 1000u && c->max_steer_pm <= 1000u
        && IN_RANGE(c->accel_pm_s, 1u, 5000u) && IN_RANGE(c->decel_pm_s, 1u, 5000u)
        && IN_RANGE(c->stop_decel_pm_s, 100u, 10000u) && IN_RANGE(c->steer_rate_pm_s, 1u, 10000u)
        && IN_RANGE(c->watchdog_ms, 20u, 500u) && IN_RANGE(c->intent_max_age_ms, 20u, 2000u)
        && IN_RANGE(c->steer_hold_ms, 50u, 10000u) && c->min_frame_rate_cfps <= 12000u
        && c->stop_decel_pm_s >= c->decel_pm_s;
}

static int printable(const uint8_t *p, size_t n)
{
    size_t i;
    for (i = 0; i < n; ++i) {
        if (p[i] < 0x20u || p[i] > 0x7Eu) {
            return 0;
        }
    }
    return 1;
}

/* Payload of msg into p (room for WIL_MAX_PAYLOAD); returns its size or -1 if a field is invalid. */
static int encode_payload(const wil_msg_t *m, uint8_t *p)
{
    switch (m->type) {
    case WIL_HELLO:
        p[0] = m->u.hello.min_version; p[1] = m->u.hello.max_version;
        put16(p + 2, m->u.hello.capabilities); put32(p + 4, m->u.hello.host_time_ms);
        return 8;
    case WIL_HEARTBEAT:
        if (m->u.heartbeat.tracking > 1u) { return -1; }
        p[0] = m->u.heartbeat.tracking; put16(p + 1, m->u.heartbeat.frame_rate_cfps);
        put32(p + 3, m->u.heartbeat.host_time_ms);
        return 7;
    case WIL_INTENT: {
        const wil_intent_t *in = &m->u.intent;
        if (in->direction > 2u || in->speed > 2u || in->confidence_e4 > 10000u
            || in->motion_class_len > WIL_MAX_MOTION_CLASS
            || !printable((const uint8_t *)in->motion_class, in->motion_class_len)) {
            return -1;
        }
        p[0] = in->direction; p[1] = in->speed; put16(p + 2, in->confidence_e4);
        put32(p + 4, in->window_timestamp_ms);
        memcpy(p + 8, in->motion_class, in->motion_class_len);
        return 8 + (int)in->motion_class_len;
    }
    case WIL_STOP:
        if (m->u.stop.reason_len > WIL_MAX_PAYLOAD) { return -1; }
        memcpy(p, m->u.stop.reason, m->u.stop.reason_len);
        return (int)m->u.stop.reason_len;
    case WIL_CONFIG: {
        const wil_config_t *c = &m->u.config;
        if (!wil_config_valid(c)) { return -1; }
        p[0] = c->max_level;
        put16(p + 1, c->max_speed_pm); put16(p + 3, c->max_steer_pm); put16(p + 5, c->accel_pm_s);
        put16(p + 7, c->decel_pm_s); put16(p + 9, c->stop_decel_pm_s); put16(p + 11, c->steer_rate_pm_s);
        put16(p + 13, c->watchdog_ms); put16(p + 15, c->intent_max_age_ms);
        put16(p + 17, c->steer_hold_ms); put16(p + 19, c->min_frame_rate_cfps);
        return 21;
    }
    case WIL_CAPS: {
        const wil_caps_t *c = &m->u.caps;
        p[0] = c->hello_seq; p[1] = c->version; p[2] = c->min_version; p[3] = c->max_version;
        put16(p + 4, c->capabilities); p[6] = c->max_level; put16(p + 7, c->watchdog_ms);
        put16(p + 9, c->firmware);
        return 11;
    }
    case WIL_ACK:
        p[0] = m->u.ack.acked_seq; p[1] = m->u.ack.acked_type;
        return 2;
    case WIL_NACK:
        if (m->u.nack.reason < 1u || m->u.nack.reason > 5u) { return -1; }
        p[0] = m->u.nack.acked_seq; p[1] = m->u.nack.acked_type; p[2] = m->u.nack.reason;
        return 3;
    case WIL_STATUS: {
        const wil_status_t *s = &m->u.status;
        if (s->state > 3u) { return -1; }
        p[0] = s->state; p[1] = s->speed_level; p[2] = s->max_level;
        put16(p + 3, (uint16_t)s->speed_pm); put16(p + 5, (uint16_t)s->steering_pm);
        put16(p + 7, s->faults); put16(p + 9, s->watchdog_trips); put16(p + 11, s->rx_ok);
        put16(p + 13, s->rx_dropped); p[15] = s->last_seq; put32(p + 16, s->uptime_ms);
        return 20;
    }
    default:
        return -1;
    }
}

int wil_encode(const wil_msg_t *msg, uint8_t *out, size_t cap, size_t *out_len)
{
    uint8_t raw[WIL_MAX_RAW];
    int n = encode_payload(msg, raw + 4);
    size_t size, enc;
    uint16_t crc;
    if (n < 0 || cap < WIL_MAX_WIRE) {
        return WIL_ERR_ARG;
    }
    raw[0] = msg->version; raw[1] = msg->type; raw[2] = msg->seq; raw[3] = (uint8_t)n;
    size = 4u + (size_t)n;
    crc = wil_crc16(raw, size);
    put16(raw + size, crc);
    size += 2u;
    enc = wil_cobs_encode(raw, size, out);
    out[enc++] = 0;
    *out_len = enc;
    return WIL_OK;
}

static int decode_payload(wil_msg_t *m, const uint8_t *p, size_t n)
{
    switch (m->type) {
    case WIL_HELLO:
        if (n != 8u) { return WIL_ERR_PAYLOAD; }
        m->u.hello.min_version = p[0]; m->u.hello.max_version = p[1];
        m->u.hello.capabilities = get16(p + 2); m->u.hello.host_time_ms = get32(p + 4);
        return WIL_OK;
    case WIL_HEARTBEAT:
        if (n != 7u || (p[0] & 0xFEu) != 0u) { return WIL_ERR_PAYLOAD; }
        m->u.heartbeat.tracking = p[0]; m->u.heartbeat.frame_rate_cfps = get16(p + 1);
        m->u.heartbeat.host_time_ms = get32(p + 3);
        return WIL_OK;
    case WIL_INTENT: {
        wil_intent_t *in = &m->u.intent;
        if (n < 8u || n > 8u + WIL_MAX_MOTION_CLASS || p[0] > 2u || p[1] > 2u || get16(p + 2) > 10000u
            || !printable(p + 8, n - 8u)) {
            return WIL_ERR_PAYLOAD;
        }
        in->direction = p[0]; in->speed = p[1]; in->confidence_e4 = get16(p + 2);
        in->window_timestamp_ms = get32(p + 4);
        in->motion_class_len = (uint8_t)(n - 8u);
        memcpy(in->motion_class, p + 8, n - 8u);
        in->motion_class[n - 8u] = '\0';
        return WIL_OK;
    }
    case WIL_STOP:
        m->u.stop.reason_len = (uint8_t)n;
        memcpy(m->u.stop.reason, p, n);
        return WIL_OK;
    case WIL_CONFIG: {
        wil_config_t *c = &m->u.config;
        if (n != 21u) { return WIL_ERR_PAYLOAD; }
        c->max_level = p[0];
        c->max_speed_pm = get16(p + 1); c->max_steer_pm = get16(p + 3); c->accel_pm_s = get16(p + 5);
        c->decel_pm_s = get16(p + 7); c->stop_decel_pm_s = get16(p + 9); c->steer_rate_pm_s = get16(p + 11);
        c->watchdog_ms = get16(p + 13); c->intent_max_age_ms = get16(p + 15);
        c->steer_hold_ms = get16(p + 17); c->min_frame_rate_cfps = get16(p + 19);
        return wil_config_valid(c) ? WIL_OK : WIL_ERR_PAYLOAD;
    }
    case WIL_CAPS: {
        wil_caps_t *c = &m->u.caps;
        if (n != 11u) { return WIL_ERR_PAYLOAD; }
        c->hello_seq = p[0]; c->version = p[1]; c->min_version = p[2]; c->max_version = p[3];
        c->capabilities = get16(p + 4); c->max_level = p[6]; c->watchdog_ms = get16(p + 7);
        c->firmware = get16(p + 9);
        return WIL_OK;
    }
    case WIL_ACK:
        if (n != 2u) { return WIL_ERR_PAYLOAD; }
        m->u.ack.acked_seq = p[0]; m->u.ack.acked_type = p[1];
        return WIL_OK;
    case WIL_NACK:
        if (n != 3u || p[2] < 1u || p[2] > 5u) { return WIL_ERR_PAYLOAD; }
        m->u.nack.acked_seq = p[0]; m->u.nack.acked_type = p[1]; m->u.nack.reason = p[2];
        return WIL_OK;
    case WIL_STATUS: {
        wil_status_t *s = &m->u.status;
        if (n != 20u || p[0] > 3u) { return WIL_ERR_PAYLOAD; }
        s->state = p[0]; s->speed_level = p[1]; s->max_level = p[2];
        s->speed_pm = (int16_t)get16(p + 3); s->steering_pm = (int16_t)get16(p + 5);
        s->faults = get16(p + 7); s->watchdog_trips = get16(p + 9); s->rx_ok = get16(p + 11);
        s->rx_dropped = get16(p + 13); s->last_seq = p[15]; s->uptime_ms = get32(p + 16);
        return WIL_OK;
    }
    default:
        return WIL_ERR_TYPE;
    }
}

int wil_decode_frame(const uint8_t *encoded, size_t len, wil_msg_t *msg)
{
    uint8_t raw[WIL_MAX_RAW];
    size_t n = 0;
    int rc;
    if (len > WIL_MAX_ENCODED) {
        return WIL_ERR_LENGTH;
    }
    rc = wil_cobs_decode(encoded, len, raw, sizeof raw, &n);
    if (rc != WIL_OK) {
        return rc;
    }
    if (n < WIL_MIN_RAW || raw[3] > WIL_MAX_PAYLOAD || (size_t)raw[3] != n - WIL_MIN_RAW) {
        return WIL_ERR_LENGTH;
    }
    if (wil_crc16(raw, n - 2u) != get16(raw + n - 2u)) {
        return WIL_ERR_CRC;
    }
    msg->version = raw[0];
    msg->type = raw[1];
    msg->seq = raw[2];
    if (raw[0] != WIL_PROTOCOL_VERSION) {
        return WIL_ERR_VERSION;
    }
    return decode_payload(msg, raw + 4, n - WIL_MIN_RAW);
}

void wil_decoder_init(wil_decoder_t *dec)
{
    dec->len = 0;
    dec->overflow = 0;
}

int wil_decoder_push(wil_decoder_t *dec, uint8_t byte, wil_msg_t *msg)
{
    if (byte == 0) {
        size_t len = dec->len;
        dec->len = 0;
        if (dec->overflow) {
            dec->overflow = 0;
            return WIL_ERR_LENGTH;
        }
        if (len == 0) {
            return WIL_NEED_MORE;
        }
        return wil_decode_frame(dec->buf, len, msg);
    }
    if (dec->overflow) {
        return WIL_NEED_MORE;
    }
    if (dec->len >= WIL_MAX_ENCODED) {
        dec->overflow = 1;
        dec->len = 0;
        return WIL_NEED_MORE;
    }
    dec->buf[dec->len++] = byte;
    return WIL_NEED_MORE;
}
