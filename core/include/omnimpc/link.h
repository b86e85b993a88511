/*
 * link.h - framing and signing of the robot link (docs/protocol.md), shared
 * by the PC (a shared library called through cffi: omnimpc/link/_ffi.py reads
 * these declarations) and the robot's firmware.
 *
 * An unsigned frame is 32 bytes (the original XBee packet size):
 *
 *     0     STX0 0xFD       start marker, first byte
 *     1     STX1 0x4F       start marker, second byte ('O')
 *     2     type            oml_msg_type; codes are >= 4 bits apart
 *     3-4   seq             uint16 LE, per sender, +1 per frame sent
 *     5-29  payload         25 bytes, layout per type (oml_* structs below)
 *     30-31 crc             uint16 LE, CRC-16/MCRF4XX of bytes 2..29 then
 *                           the type's CRC_EXTRA byte (as MAVLink v2)
 *
 * A signed frame (protocol version 2, docs/protocol.md "Signed frames") is
 * 48 bytes: the same header and payload, STX1 = 0xB0, then
 *
 *     30    version         OML_PROTOCOL_VERSION
 *     31    link_id         the sender's link
 *     32-37 timestamp       uint48 LE, 10 us units, strictly increasing per link
 *     38-45 tag             first 8 bytes of HMAC-SHA256(key, nonce || bytes 0..37)
 *     46-47 crc             CRC-16/MCRF4XX of bytes 2..45 then CRC_EXTRA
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

#include "omnimpc/sha256.h"

#ifdef __cplusplus
extern "C" {
#endif

#define OML_PROTOCOL_VERSION 3
#define OML_FRAME_SIZE 32
#define OML_HEADER_SIZE 5
#define OML_PAYLOAD_SIZE 25
#define OML_CRC_OFFSET 30
#define OML_STX0 0xFDu
#define OML_STX1 0x4Fu
#define OML_CRC_INIT 0xFFFFu

/* signed frames */
#define OML_STX1_SIGNED 0xB0u     /* ~STX1: 8 bits from the unsigned marker */
#define OML_SIGNED_FRAME_SIZE 48
#define OML_MAX_FRAME_SIZE 48
#define OML_SIG_VERSION_OFFSET 30
#define OML_SIG_LINK_OFFSET 31
#define OML_SIG_TIME_OFFSET 32
#define OML_SIG_TAG_OFFSET 38
#define OML_SIG_TAG_SIZE 8
#define OML_SIGNED_CRC_OFFSET 46
#define OML_KEY_SIZE 32
#define OML_NONCE_SIZE 8
#define OML_AUTH_LINKS 4          /* links whose timestamps a receiver tracks */
#define OML_TIMESTAMP_MAX 281474976710655ull /* 2^48 - 1 */

/* Message types.  The codes are pairwise >= 4 bits apart (a first-order
 * Reed-Muller code), so up to three flipped bits never turn one valid type
 * into another, and the CRC then sees the right CRC_EXTRA. */
typedef enum {
    OML_MSG_COMMAND = 0x3C, /* PC -> robot: motor voltages */
    OML_MSG_PING = 0x5A,    /* PC -> robot: echo request */
    OML_MSG_STATUS = 0xC3,  /* robot -> PC: time, encoders, applied voltages, flags */
    OML_MSG_PONG = 0xA5,    /* robot -> PC: echo reply + robot description + rx counters */
    OML_MSG_POSE = 0x96,    /* robot -> PC: the robot's pose and twist estimate */
    OML_MSG_SESSION = 0x69, /* robot -> PC: after each PONG when signing: session nonce,
                               reject counters */
    OML_MSG_REFERENCE = 0x66 /* PC -> robot (onboard mode): body-velocity references for
                               the robot's own controller */
} oml_msg_type;

/* COMMAND.flags */
#define OML_CMD_ENABLE 0x01u      /* 1: drive u; 0: motors off (u ignored) */
#define OML_CMD_RESERVED 0xFEu

/* Freshness (docs/protocol.md sec. 6, "Freshness"): a COMMAND or REFERENCE that drives
 * is applied only if it answers one of the last OML_FRESH_STATUSES STATUS frames the
 * robot sent (its status_t_ms), each STATUS answered at most once, in order. */
#define OML_FRESH_STATUSES 3

/* REFERENCE: rows, units and flags (docs/protocol.md, REFERENCE) */
#define OML_REF_ROWS 3            /* x(k+1..k+3) of the STATUS it was computed from */
#define OML_REF_V_PER_LSB 1e-4    /* v, v_n: 0.1 mm/s per count (+-3.2767 m/s) */
#define OML_REF_W_PER_LSB 1e-3    /* w: 1 mrad/s per count (+-32.767 rad/s) */
#define OML_REF_ENABLE 0x01u      /* 1: track the references; 0: motors off */
#define OML_REF_RESERVED 0xFEu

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
    OML_ERR_CRC = 6,       /* CRC mismatch */
    OML_ERR_VERSION = 7,   /* a signed frame of another protocol version */
    OML_ERR_SIGNATURE = 8, /* signed, but the tag is wrong (another key, another session) */
    OML_ERR_STALE = 9,     /* signed, but the timestamp is not newer than the link's last */
    OML_ERR_UNSIGNED = 10, /* unsigned frame where a key is configured */
    OML_ERR_SESSION = 11,  /* session message without a session nonce (no handshake yet) */
    OML_ERR_DIRECTION = 12 /* signed with the receiver's own link id: a reflected frame */
} oml_error;

/* oml_frame.auth */
#define OML_AUTH_NONE 0u        /* an unsigned frame */
#define OML_AUTH_UNVERIFIED 1u  /* a signed frame, its tag not checked (no key) */
#define OML_AUTH_VERIFIED 2u    /* a signed frame whose tag and timestamp were checked */

/* A frame without its marker and CRC: what the decoder delivers.  The last
 * four fields are about signing; oml_frame_encode() ignores them. */
typedef struct {
    uint8_t type;
    uint16_t seq;
    uint8_t payload[OML_PAYLOAD_SIZE];
    uint8_t auth;           /* OML_AUTH_* */
    uint8_t link_id;        /* signed frames: the sender's link */
    uint64_t timestamp;     /* signed frames: 10 us units, 48 bits */
    uint8_t tag[OML_SIG_TAG_SIZE]; /* signed frames: the truncated HMAC */
} oml_frame;

/* ---- messages (wire units) ------------------------------------------ */

typedef struct {
    int16_t u_mV[3];        /* motor voltages u1..u3 [mV] */
    uint16_t status_seq;    /* seq of the STATUS frame this command was computed from */
    uint8_t flags;          /* OML_CMD_* */
    uint32_t status_t_ms;   /* t_ms of that STATUS: the robot's clock, for freshness */
} oml_command;              /* payload: 0 u_mV[3], 6 status_seq, 8 flags, 9 status_t_ms,
                               13..24 zero */

typedef struct {
    int16_t xbar[OML_REF_ROWS][3]; /* [v, v_n, w] of x(k+1..k+3), wire units: v, v_n in
                                      OML_REF_V_PER_LSB, w in OML_REF_W_PER_LSB */
    uint16_t status_seq;    /* seq of the STATUS frame the references were computed from */
    uint32_t status_t_ms;   /* t_ms of that STATUS (freshness, as for COMMAND) */
    uint8_t flags;          /* OML_REF_* */
} oml_reference;            /* payload: 0 xbar[3][3] row by row, 18 status_seq, 20 status_t_ms,
                               24 flags */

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

typedef struct {
    uint32_t token;         /* the PING's token */
    uint8_t nonce[OML_NONCE_SIZE]; /* the robot's session nonce */
    uint16_t rx_bad_signature; /* the robot decoder's reject counters, mod 2^16 */
    uint16_t rx_stale;
    uint16_t rx_unsigned;
    uint16_t rx_late;       /* driving frames ignored: answering no recent STATUS (sec. 6) */
} oml_session;              /* payload: 0 token, 4 nonce[8], 12 rx_bad_signature, 14 rx_stale,
                               16 rx_unsigned, 18 rx_late, 20..24 zero */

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
/* Wire size of a frame whose second byte is stx1: 32, 48, or 0 (not a marker). */
int oml_frame_size(uint8_t stx1);
/* Like oml_frame_decode() for n = 32 (unsigned) or 48 (signed) bytes; a signed
 * frame also needs its version byte right (OML_ERR_VERSION) and comes out
 * with auth = OML_AUTH_UNVERIFIED, its link id, timestamp and tag. */
int oml_frame_decode_n(const uint8_t *in, size_t n, oml_frame *f);

/* ---- signing (docs/protocol.md, "Signed frames") --------------------- */

/* Is type a session message (COMMAND, STATUS, POSE: its tag covers the
 * session nonce and its timestamp must increase) rather than a handshake
 * message (PING, PONG, SESSION: no nonce, freshness from the PING token)? */
int oml_type_in_session(int type);

typedef struct {
    uint8_t used;
    uint8_t link_id;
    uint64_t timestamp;     /* the last accepted on this link */
} oml_auth_stream;

/* One end's signing state: the key (as precomputed HMAC states), its own
 * link id and last timestamp sent, the session nonce, and the last timestamp
 * accepted from each peer link. */
typedef struct {
    oml_hmac_key key;
    uint8_t link_id;
    uint8_t have_nonce;
    uint8_t nonce[OML_NONCE_SIZE];
    uint64_t tx_timestamp;  /* the last timestamp sent (0: none yet) */
    oml_auth_stream rx[OML_AUTH_LINKS];
} oml_auth;

/* Key a (key_len must be OML_KEY_SIZE: OML_ERR_RANGE otherwise), no nonce. */
int oml_auth_init(oml_auth *a, const uint8_t *key, size_t key_len, uint8_t link_id);
/* Start a session: the robot at power-up with a fresh random nonce (its
 * firmware's entropy source), the PC with the nonce of a SESSION reply.
 * Forgets the timestamps accepted so far (the robot's clock restarts with it). */
void oml_auth_set_nonce(oml_auth *a, const uint8_t nonce[OML_NONCE_SIZE]);
/* Forget the timestamps accepted from the peers (keep key and nonce): the robot at
 * each verified PING, a new PC session whose clock may be behind the last one's
 * (docs/protocol.md sec. 8); a replay this opens is dead by freshness (sec. 6). */
void oml_auth_forget(oml_auth *a);
/* Wipe the key. */
void oml_auth_clear(oml_auth *a);
/* The 48 wire bytes of f, signed with timestamp max(now, last sent + 1)
 * (now in 10 us units); f's auth fields are ignored.  OML_ERR_TYPE,
 * OML_ERR_SESSION (a session message before the nonce is known),
 * OML_ERR_RANGE (the 48-bit timestamp would overflow). */
int oml_frame_sign(oml_auth *a, const oml_frame *f, uint64_t now, uint8_t out[OML_SIGNED_FRAME_SIZE]);
/* Check a decoded frame: OML_ERR_UNSIGNED (auth NONE), OML_ERR_DIRECTION (its link id is
 * this end's own: one of its own frames reflected back), OML_ERR_SESSION,
 * OML_ERR_SIGNATURE (tag compared in constant time), OML_ERR_STALE (session
 * message not newer than its link's last); on OML_OK the link's timestamp is
 * updated and f->auth becomes OML_AUTH_VERIFIED. */
int oml_auth_verify(oml_auth *a, oml_frame *f);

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
int oml_pack_session(const oml_session *m, oml_frame *f);
int oml_unpack_session(const oml_frame *f, oml_session *m);
int oml_pack_reference(const oml_reference *m, oml_frame *f);
int oml_unpack_reference(const oml_frame *f, oml_reference *m);
/* One row [v, v_n, w] (m/s, m/s, rad/s) -> wire units, rounded half away from
 * zero; OML_ERR_RANGE (and the row zeroed) for NaN, inf or out of range. */
int oml_reference_row_set(oml_reference *m, int row, const double x[3]);
/* Wire units -> [v, v_n, w] of one row. */
void oml_reference_row_get(const oml_reference *m, int row, double x[3]);

/* Freshness (docs/protocol.md sec. 6): the t_ms of the last OML_FRESH_STATUSES STATUS
 * frames the robot sent, and the status_t_ms of the last driving frame it applied. */
typedef struct {
    uint32_t sent[OML_FRESH_STATUSES]; /* ring of STATUS time stamps [ms] */
    uint8_t n;              /* how many are held (up to OML_FRESH_STATUSES) */
    uint8_t next;           /* where the next goes */
    uint8_t have_answered;
    uint32_t answered;      /* status_t_ms of the last frame applied */
} oml_freshness;

/* Forget everything (a start-up). */
void oml_fresh_init(oml_freshness *s);
/* A STATUS stamped t_ms was sent. */
void oml_fresh_sent(oml_freshness *s, uint32_t t_ms);
/* Does a driving frame carrying status_t_ms answer one of the last STATUS frames sent,
 * newer than the one the last applied frame answered (times mod 2^32)?  If so 1, and it
 * is now the last answered; else 0 (ignore the frame). */
int oml_fresh_accept(oml_freshness *s, uint32_t status_t_ms);

/* volts -> mV, rounded half away from zero; OML_ERR_RANGE (and *mV = 0) for
 * NaN, inf or |volts| > 32.767 V.  mV -> volts is mV / 1000.0. */
int oml_volts_to_mV(double volts, int16_t *mV);

/* ---- decoder -------------------------------------------------------- */

typedef struct {
    uint32_t frames;          /* valid frames delivered */
    uint32_t crc_errors;      /* complete 32-byte candidates whose CRC failed */
    uint32_t framing_errors;  /* bytes that could not start a frame (bad marker or type),
                                 outside any failed candidate: ceil(n / unit) for a run of n,
                                 unit the size of the last frame delivered (32 or 48) */
    uint32_t bytes_discarded; /* bytes that were not part of a delivered frame */
    uint32_t invalid;         /* good CRC but invalid payload (a sender bug, or a chance
                                 match): rescanned like a CRC failure, its seq ignored */
    uint32_t seq_lost;        /* frames missing according to the sequence numbers */
    uint32_t seq_gaps;        /* jumps forward in the sequence (each loses >= 1 frame) */
    uint32_t seq_backwards;   /* repeated or older seq (duplicate, sender restart): not lost */
    /* with a key (oml_decoder_set_auth): good CRC and payload, rejected because */
    uint32_t bad_signature;   /* its tag is wrong, or a session message came before the nonce */
    uint32_t stale;           /* its timestamp is not newer than the link's last (a replay) */
    uint32_t unsigned_rejected; /* it is not signed */
} oml_counters;

typedef struct {
    uint8_t buf[OML_MAX_FRAME_SIZE];
    uint8_t n;                /* bytes held in buf */
    uint8_t covered;          /* leading bytes of buf that were part of a failed candidate */
    uint8_t in_run;           /* a run of unframeable bytes is being counted */
    uint8_t have_seq;         /* next_seq is known */
    uint8_t unit;             /* size of the last frame delivered (32 before the first): a run
                                 of unframeable bytes counts one framing error per unit */
    uint16_t next_seq;
    uint32_t run_len;         /* length of that run [bytes] */
    oml_counters count;
    oml_auth *auth;           /* NULL: no key, signed and unsigned frames are accepted */
} oml_decoder;

void oml_decoder_init(oml_decoder *d);
/* With a: only signed frames that oml_auth_verify() accepts are delivered
 * (the others counted by reason); NULL: no key (the default). */
void oml_decoder_set_auth(oml_decoder *d, oml_auth *a);
/* Zero the counters; keep the state (bytes held, expected seq). */
void oml_decoder_clear_counters(oml_decoder *d);
/* Feed one byte.  Returns 1 and fills *out when it completes a valid frame,
 * else 0 (never more than one frame per byte). */
int oml_decoder_push(oml_decoder *d, uint8_t byte, oml_frame *out);
/* Push data[0..n) up to and including the first byte that completes a frame;
 * returns the bytes consumed, *got = 1 with *out filled if a frame came. */
size_t oml_decoder_feed(oml_decoder *d, const uint8_t *data, size_t n, oml_frame *out, int *got);

#ifdef __cplusplus
}
#endif

#endif
