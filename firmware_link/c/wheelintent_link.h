/*
 * wheelintent_link.h - reference codec of the wheelintent serial protocol, version 1.
 *
 * Specification: docs/PROTOCOL.md. Test vectors: firmware_link/vectors.json.
 * Portable C99: no dynamic memory, no libc beyond stdint.h, stddef.h and string.h,
 * no global state (every function is re-entrant). Drop this header and
 * wheelintent_link.c into the firmware project.
 *
 * Frame on the wire:  COBS(version, type, seq, len, payload[len], crc16 LE) 0x00
 * CRC-16/IBM-3740 (CCITT-FALSE): poly 0x1021, init 0xFFFF, no reflection, xorout 0,
 * check("123456789") = 0x29B1. All multi-byte fields are little-endian.
 */
#ifndef WHEELINTENT_LINK_H
#define WHEELINTENT_LINK_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define WIL_PROTOCOL_VERSION 1u
#define WIL_MAX_PAYLOAD 48u
#define WIL_MIN_RAW 6u                        /* header 4 + crc 2 */
#define WIL_MAX_RAW (WIL_MIN_RAW + WIL_MAX_PAYLOAD)
#define WIL_MAX_ENCODED (WIL_MAX_RAW + 1u)    /* COBS adds one byte per 254 */
#define WIL_MAX_WIRE (WIL_MAX_ENCODED + 1u)   /* plus the 0x00 delimiter */
#define WIL_MAX_MOTION_CLASS 16u

/* Message types: bit 7 set = sent by the microcontroller. */
enum wil_type {
    WIL_HELLO = 0x01, WIL_HEARTBEAT = 0x02, WIL_INTENT = 0x03, WIL_STOP = 0x04, WIL_CONFIG = 0x05,
    WIL_CAPS = 0x81, WIL_ACK = 0x82, WIL_NACK = 0x83, WIL_STATUS = 0x84
};

enum wil_direction { WIL_STRAIGHT = 0, WIL_LEFT = 1, WIL_RIGHT = 2 };
enum wil_speed { WIL_KEEP = 0, WIL_FASTER = 1, WIL_SLOWER = 2 };
enum wil_nack_reason {
    WIL_NACK_BAD_VALUE = 1, WIL_NACK_NOT_READY = 2, WIL_NACK_STALE = 3,
    WIL_NACK_NOT_TRACKING = 4, WIL_NACK_UNSUPPORTED = 5
};
enum wil_state { WIL_NO_SESSION = 0, WIL_IDLE = 1, WIL_DRIVING = 2, WIL_STOPPING = 3 };
enum wil_fault {
    WIL_FAULT_WATCHDOG = 1, WIL_FAULT_TRACKING_LOST = 2, WIL_FAULT_LOW_FRAME_RATE = 4,
    WIL_FAULT_STOPPED = 8, WIL_FAULT_NO_SESSION = 16
};

/* Results. Decoding errors are the drop reasons of PROTOCOL.md section 2. */
enum wil_result {
    WIL_OK = 0,
    WIL_NEED_MORE = 1,       /* stream decoder: no complete frame yet */
    WIL_ERR_COBS = -1,
    WIL_ERR_LENGTH = -2,
    WIL_ERR_CRC = -3,
    WIL_ERR_VERSION = -4,
    WIL_ERR_TYPE = -5,
    WIL_ERR_PAYLOAD = -6,
    WIL_ERR_ARG = -7         /* encoder: field out of range or output buffer too small */
};

typedef struct { uint8_t min_version, max_version; uint16_t capabilities; uint32_t host_time_ms; } wil_hello_t;
typedef struct { uint8_t tracking; uint16_t frame_rate_cfps; uint32_t host_time_ms; } wil_heartbeat_t;
typedef struct {
    uint8_t direction, speed;
    uint16_t confidence_e4;              /* 0..10000 */
    uint32_t window_timestamp_ms;
    uint8_t motion_class_len;            /* 0..16 */
    char motion_class[WIL_MAX_MOTION_CLASS + 1u];   /* NUL-terminated, printable ASCII */
} wil_intent_t;
typedef struct { uint8_t reason_len; uint8_t reason[WIL_MAX_PAYLOAD]; } wil_stop_t;  /* UTF-8, not checked */
typedef struct {
    uint8_t max_level;
    uint16_t max_speed_pm, max_steer_pm, accel_pm_s, decel_pm_s, stop_decel_pm_s, steer_rate_pm_s,
        watchdog_ms, intent_max_age_ms, steer_hold_ms, min_frame_rate_cfps;
} wil_config_t;
typedef struct {
    uint8_t hello_seq, version, min_version, max_version;
    uint16_t capabilities;
    uint8_t max_level;
    uint16_t watchdog_ms, firmware;
} wil_caps_t;
typedef struct { uint8_t acked_seq, acked_type; } wil_ack_t;
typedef struct { uint8_t acked_seq, acked_type, reason; } wil_nack_t;
typedef struct {
    uint8_t state, speed_level, max_level;
    int16_t speed_pm, steering_pm;
    uint16_t faults, watchdog_trips, rx_ok, rx_dropped;
    uint8_t last_seq;
    uint32_t uptime_ms;
} wil_status_t;

typedef struct {
    uint8_t version, type, seq;
    union {
        wil_hello_t hello; wil_heartbeat_t heartbeat; wil_intent_t intent; wil_stop_t stop;
        wil_config_t config; wil_caps_t caps; wil_ack_t ack; wil_nack_t nack; wil_status_t status;
    } u;
} wil_msg_t;

/* CRC-16/IBM-3740 of data[0..len). */
uint16_t wil_crc16(const uint8_t *data, size_t len);

/* COBS-encode in[0..len) into out (capacity >= len + len / 254 + 1); returns the encoded size. */
size_t wil_cobs_encode(const uint8_t *in, size_t len, uint8_t *out);

/* COBS-decode in[0..len) (no delimiter) into out[0..cap); WIL_OK, WIL_ERR_COBS or WIL_ERR_LENGTH. */
int wil_cobs_decode(const uint8_t *in, size_t len, uint8_t *out, size_t cap, size_t *out_len);

/* Encode msg (version, type, seq and the union member of its type) as wire bytes including the
 * trailing 0x00 into out[0..cap), cap >= WIL_MAX_WIRE is always enough. */
int wil_encode(const wil_msg_t *msg, uint8_t *out, size_t cap, size_t *out_len);

/* Check and decode one COBS frame (without its delimiter). On WIL_ERR_VERSION, WIL_ERR_TYPE and
 * WIL_ERR_PAYLOAD the CRC was good and msg->version/type/seq are filled in (for a NACK). */
int wil_decode_frame(const uint8_t *encoded, size_t len, wil_msg_t *msg);

/* Defaults and range check of CONFIG (PROTOCOL.md section 3). wil_config_valid: 1 valid, 0 not. */
void wil_config_default(wil_config_t *cfg);
int wil_config_valid(const wil_config_t *cfg);

/* Stream decoder: push received bytes one at a time. Returns WIL_NEED_MORE until a 0x00 ends a
 * frame, then the result of wil_decode_frame for it. A run longer than WIL_MAX_ENCODED bytes is
 * discarded up to the next 0x00 and reported once as WIL_ERR_LENGTH. Empty frames are skipped. */
typedef struct { uint8_t buf[WIL_MAX_ENCODED]; size_t len; uint8_t overflow; } wil_decoder_t;
void wil_decoder_init(wil_decoder_t *dec);
int wil_decoder_push(wil_decoder_t *dec, uint8_t byte, wil_msg_t *msg);

#ifdef __cplusplus
}
#endif
#endif /* WHEELINTENT_LINK_H */
