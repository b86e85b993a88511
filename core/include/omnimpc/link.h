/*
 * link.h - framing of the robot link (docs/protocol.md), shared by the PC
 * (through the Python binding omnimpc._link) and the robot's firmware.
 *
 * Every frame is 32 bytes (the original XBee packet size):
 *
 *     0     STX0 0xFD       start marker, first byte
 *     1     STX1 0x4F       start marker, second byte ('O')
 *     2     type            oml_msg_type; codes are >= 4 bits apart
 *     3-4   seq             uint16 LE, per sender, +1 per frame sent
 *     5-29  payload         25 bytes, layout per type (oml_* structs below)
 *     30-31 crc             uint16 LE, CRC-16/MCRF4XX of bytes 2..29 then
 *                           the type's CRC_EXTRA byte (as MAVLink v2)
 *
 * Multi-byte fields are little endian; floats are IEEE-754 binary32.
 * The message structs hold wire units (mV, ms, counts): no hidden scaling;
 * oml_volts_to_mV() is the one checked conversion from volts.
 *
 * The decoder takes one byte at a time, resynchronises after garbage by
 * rescanning the bytes it holds, delivers only frames whose marker, type,
 * CRC and payload are valid, and counts what it rejected.  No allocation,
 * no printing, no global state.
 */
#ifndef OMNIMPC_LINK_H
#define OMNIMPC_LINK_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define OML_PROTOCOL_VERSION 1
#define OML_FRAME_SIZE 32
#define OML_HEADER_SIZE 5
#define OML_PAYLOAD_SIZE 25
#define OML_CRC_OFFSET 30
#define OML_STX0 0xFDu
#define OML_STX1 0x4Fu
#define OML_CRC_INIT 0xFFFFu

/* Message types.  The codes are pairwise >= 4 bits apart (a first-order
 * Reed-Muller code), so up to three flipped bits never turn one valid type
 * into another, and the CRC then sees the right CRC_EXTRA. */
typedef enum {
    OML_MSG_COMMAND = 0x3C, /* PC -> robot: motor voltages */
    OML_MSG_PING = 0x5A,    /* PC -> robot: echo request */
    OML_MSG_STATUS = 0xC3,  /* robot -> PC: time, encoders, applied voltages, flags */
    OML_MSG_PONG = 0xA5,    /* robot -> PC: echo reply + robot description + rx counters */
    OML_MSG_POSE = 0x96     /* robot -> PC: the robot's pose and twist estimate */
} oml_msg_type;

/* COMMAND.flags */
#define OML_CMD_ENABLE 0x01u      /* 1: drive u; 0: motors off (u ignored) */
#define OML_CMD_RESERVED 0xFEu

/* STATUS.flags: about the control period that ended at t_ms */
#define OML_ST_ENABLED 0x01u      /* motors were driven (not zeroed) */
#define OML_ST_WATCHDOG 0x02u     /* zeroed: no valid COMMAND for the watchdog time (or since
                                     power-up) */
#define OML_ST_STALE 0x04u        /* no COMMAND arrived during the period: the previous one was
                                     held, or the motors zeroed */
#define OML_ST_SATURATED 0x08u    /* a commanded voltage was clipped to the robot's limit */
#define OML_ST_EMULATED 0x10u     /* the robot is the emulator: POSE is ground truth */
#define OML_ST_RESERVED 0xE0u

typedef enum {
    OML_OK = 0,
    OML_ERR_NULL = 1,      /* a NULL pointer */
    OML_ERR_TYPE = 2,      /* unknown message type, or the frame is not of the unpacked type */
    OML_ERR_RANGE = 3,     /* value not representable: NaN, inf, out of the field's range */
    OML_ERR_RESERVED = 4,  /* a reserved bit or byte is not zero */
    OML_ERR_FRAMING = 5,   /* start marker or type byte wrong */
    OML_ERR_CRC = 6        /* CRC mismatch */
} oml_error;

/* A frame without its marker and CRC: what the decoder delivers. */
typedef struct {
    uint8_t type;
    uint16_t seq;
    uint8_t payload[OML_PAYLOAD_SIZE];
} oml_frame;

/* ---- messages (wire units) ------------------------------------------ */

typedef struct {
    int16_t u_mV[3];        /* motor voltages u1..u3 [mV] */
    uint16_t status_seq;    /* seq of the STATUS frame this command was computed from */
    uint8_t flags;          /* OML_CMD_* */
} oml_command;              /* payload: 0 u_mV[3], 6 status_seq, 8 flags, 9..24 zero */

typedef struct {
    uint32_t token;         /* opaque, echoed in PONG (e.g. the PC's clock [us]) */
} oml_ping;                 /* payload: 0 token, 4..24 zero */

typedef struct {
    uint32_t t_ms;          /* robot time at the end of the period [ms] */
    int32_t counts[3];      /* cumulative encoder counts of wheels 1..3 (wrap mod 2^32) */
    int16_t u_mV[3];        /* voltages applied during the period [mV] */
    uint16_t cmd_seq;       /* seq of the COMMAND in effect at the end of the period */
    uint8_t flags;          /* OML_ST_* */
} oml_status;               /* payload: 0 t_ms, 4 counts[3], 16 u_mV[3], 22 cmd_seq, 24 flags */

typedef struct {
    uint32_t token;         /* the PING's token */
    uint32_t t_ms;          /* robot time [ms] */
    uint8_t version;        /* OML_PROTOCOL_VERSION of the robot */
    uint16_t period_ms;     /* control period of the robot's time base [ms] */
    uint16_t watchdog_ms;   /* watchdog timeout [ms] */
    uint32_t counts_per_rev;/* encoder counts per wheel revolution */
    uint16_t rx_frames;     /* the robot decoder's counters, mod 2^16 */
    uint16_t rx_crc_errors;
    uint16_t rx_framing_errors;
    uint16_t rx_lost;
} oml_pong;                 /* payload: 0 token, 4 t_ms, 8 version, 9 period_ms, 11 watchdog_ms,
                               13 counts_per_rev, 17 rx_frames, 19 rx_crc, 21 rx_framing,
                               23 rx_lost */

typedef struct {
    float pose[3];          /* x [m], y [m], theta [rad] (continuous, not wrapped) */
    float twist[3];         /* v [m/s], v_n [m/s], w [rad/s] (body frame) */
    uint8_t tick;           /* (t_ms / period_ms) mod 256 of the STATUS it goes with */
} oml_pose;                 /* payload: 0 pose[3], 12 twist[3], 24 tick */

/* ---- CRC ------------------------------------------------------------ */

/* CRC-16/MCRF4XX (MAVLink's x25 CRC): reflected poly 0x1021 (0x8408),
 * init 0xFFFF, no final xor.  oml_crc16("123456789", 9) == 0x6F91. */
uint16_t oml_crc16_accumulate(uint16_t crc, uint8_t byte);
uint16_t oml_crc16(const uint8_t *data, size_t n);
/* MAVLink-style CRC_EXTRA of a type (0 for an unknown type): the low byte
 * xor the high byte of oml_crc16() of its schema string. */
uint8_t oml_crc_extra(int type);
/* The schema string the CRC_EXTRA is derived from (NULL if unknown). */
const char *oml_schema(int type);

/* ---- types, errors -------------------------------------------------- */

int oml_type_known(int type);
const char *oml_type_string(int type);   /* "COMMAND", ..., "UNKNOWN" */
const char *oml_error_string(int error);

/* ---- frames --------------------------------------------------------- */

/* The 32 wire bytes of f.  OML_ERR_TYPE for an unknown type. */
int oml_frame_encode(const oml_frame *f, uint8_t out[OML_FRAME_SIZE]);
/* Check marker, type and CRC of 32 bytes and copy them into f
 * (OML_ERR_FRAMING / OML_ERR_CRC); the payload is not validated. */
int oml_frame_decode(const uint8_t in[OML_FRAME_SIZE], oml_frame *f);
/* Validate f's payload for its type (reserved bits and bytes zero, floats finite). */
int oml_frame_validate(const oml_frame *f);

/* pack: message -> f->type and f->payload (f->seq untouched); the same checks
 * as oml_frame_validate.  unpack: f -> message, OML_ERR_TYPE if f is another type. */
int oml_pack_command(const oml_command *m, oml_frame *f);
int oml_unpack_command(const oml_frame *f, oml_command *m);
int oml_pack_ping(const oml_ping *m, oml_frame *f);
int oml_unpack_ping(const oml_frame *f, oml_ping *m);
int oml_pack_status(const oml_status *m, oml_frame *f);
int oml_unpack_status(const oml_frame *f, oml_status *m);
int oml_pack_pong(const oml_pong *m, oml_frame *f);
int oml_unpack_pong(const oml_frame *f, oml_pong *m);
int oml_pack_pose(const oml_pose *m, oml_frame *f);
int oml_unpack_pose(const oml_frame *f, oml_pose *m);

/* volts -> mV, rounded half away from zero; OML_ERR_RANGE (and *mV = 0) for
 * NaN, inf or |volts| > 32.767 V.  mV -> volts is mV / 1000.0. */
int oml_volts_to_mV(double volts, int16_t *mV);

/* ---- decoder -------------------------------------------------------- */

typedef struct {
    uint32_t frames;          /* valid frames delivered */
    uint32_t crc_errors;      /* complete 32-byte candidates whose CRC failed */
    uint32_t framing_errors;  /* bytes that could not start a frame (bad marker or type),
                                 outside any failed candidate: ceil(n / 32) for a run of n */
    uint32_t bytes_discarded; /* bytes that were not part of a delivered frame */
    uint32_t invalid;         /* good CRC but invalid payload (a sender bug, or a chance
                                 match): rescanned like a CRC failure, its seq ignored */
    uint32_t seq_lost;        /* frames missing according to the sequence numbers */
    uint32_t seq_gaps;        /* jumps forward in the sequence (each loses >= 1 frame) */
    uint32_t seq_backwards;   /* repeated or older seq (duplicate, sender restart): not lost */
} oml_counters;

typedef struct {
    uint8_t buf[OML_FRAME_SIZE];
    uint8_t n;                /* bytes held in buf */
    uint8_t covered;          /* leading bytes of buf that were part of a failed candidate */
    uint8_t in_run;           /* a run of unframeable bytes is being counted */
    uint8_t have_seq;         /* next_seq is known */
    uint16_t next_seq;
    uint32_t run_len;         /* length of that run [bytes] */
    oml_counters count;
} oml_decoder;

void oml_decoder_init(oml_decoder *d);
/* Zero the counters; keep the state (bytes held, expected seq). */
void oml_decoder_clear_counters(oml_decoder *d);
/* Feed one byte.  Returns 1 and fills *out when it completes a valid frame,
 * else 0 (never more than one frame per byte). */
int oml_decoder_push(oml_decoder *d, uint8_t byte, oml_frame *out);

#ifdef __cplusplus
}
#endif

#endif
