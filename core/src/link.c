/* link.c - robot-link framing, CRC and decoder (see omnimpc/link.h, docs/protocol.md). */
#include "omnimpc/link.h"

#include <math.h>
#include <string.h>

/* ---- CRC ------------------------------------------------------------ */

uint16_t oml_crc16_accumulate(uint16_t crc, uint8_t byte)
{
    /* MAVLink's crc_accumulate(): CRC-16/MCRF4XX one byte at a time, no table */
    uint8_t t = (uint8_t)(byte ^ (uint8_t)(crc & 0xFFu));
    t = (uint8_t)(t ^ (uint8_t)(t << 4));
    return (uint16_t)((crc >> 8) ^ ((uint16_t)t << 8) ^ ((uint16_t)t << 3) ^ (uint16_t)(t >> 4));
}

uint16_t oml_crc16(const uint8_t *data, size_t n)
{
    uint16_t crc = OML_CRC_INIT;
    size_t i;
    if (!data) return crc;
    for (i = 0; i < n; ++i) crc = oml_crc16_accumulate(crc, data[i]);
    return crc;
}

/* ---- type table ----------------------------------------------------- */

typedef struct {
    uint8_t type;
    uint8_t extra;       /* == low ^ high byte of oml_crc16(schema); checked by test_link */
    const char *name;
    const char *schema;
} type_info;

/* The schema strings are part of the protocol (docs/protocol.md): changing a
 * payload layout changes its string, hence its CRC_EXTRA, so old and new
 * firmware reject each other's frames instead of misreading them. */
static const type_info TYPES[] = {
    {OML_MSG_COMMAND, 0xB5, "COMMAND",
     "omnimpc-link/3 COMMAND int16 u_mV[3] uint16 status_seq uint8 flags uint32 status_t_ms "
     "zero[12]"},
    {OML_MSG_PING, 0x28, "PING", "omnimpc-link/3 PING uint32 token zero[21]"},
    {OML_MSG_STATUS, 0xEB, "STATUS",
     "omnimpc-link/3 STATUS uint32 t_ms int32 counts[3] int16 u_mV[3] uint16 cmd_seq "
     "uint8 flags"},
    {OML_MSG_PONG, 0x7C, "PONG",
     "omnimpc-link/3 PONG uint32 token uint32 t_ms uint8 version uint16 period_ms "
     "uint16 watchdog_ms uint32 counts_per_rev uint16 rx_frames uint16 rx_crc_errors "
     "uint16 rx_framing_errors uint16 rx_lost"},
    {OML_MSG_POSE, 0x8F, "POSE",
     "omnimpc-link/3 POSE float32 pose[3] float32 twist[3] uint8 tick"},
    {OML_MSG_SESSION, 0xEC, "SESSION",
     "omnimpc-link/3 SESSION uint32 token uint8 nonce[8] uint16 rx_bad_signature "
     "uint16 rx_stale uint16 rx_unsigned uint16 rx_late zero[5]"},
    {OML_MSG_REFERENCE, 0xA8, "REFERENCE",
     "omnimpc-link/3 REFERENCE int16 xbar[3][3] uint16 status_seq uint32 status_t_ms "
     "uint8 flags"},
};

#define N_TYPES (sizeof(TYPES) / sizeof(TYPES[0]))

static const type_info *find_type(int type)
{
    size_t i;
    for (i = 0; i < N_TYPES; ++i)
        if ((int)TYPES[i].type == type) return &TYPES[i];
    return NULL;
}

int oml_type_known(int type) { return find_type(type) != NULL; }

uint8_t oml_crc_extra(int type)
{
    const type_info *t = find_type(type);
    return t ? t->extra : 0u;
}

const char *oml_schema(int type)
{
    const type_info *t = find_type(type);
    return t ? t->schema : NULL;
}

const char *oml_type_string(int type)
{
    const type_info *t = find_type(type);
    return t ? t->name : "UNKNOWN";
}

const char *oml_error_string(int error)
{
    switch (error) {
    case OML_OK: return "ok";
    case OML_ERR_NULL: return "null pointer";
    case OML_ERR_TYPE: return "wrong or unknown message type";
    case OML_ERR_RANGE: return "value out of range (NaN, inf or too large)";
    case OML_ERR_RESERVED: return "reserved bit or byte not zero";
    case OML_ERR_FRAMING: return "bad start marker or type";
    case OML_ERR_CRC: return "CRC mismatch";
    case OML_ERR_VERSION: return "signed frame of another protocol version";
    case OML_ERR_SIGNATURE: return "bad signature";
    case OML_ERR_STALE: return "stale timestamp (replay)";
    case OML_ERR_UNSIGNED: return "unsigned frame (a key is configured)";
    case OML_ERR_SESSION: return "session message before the session nonce is known";
    case OML_ERR_DIRECTION: return "signed with this end's own link id (a reflected frame)";
    default: return "unknown error";
    }
}

/* ---- little-endian fields ------------------------------------------- */

static void put_u16(uint8_t *p, uint16_t v)
{
    p[0] = (uint8_t)(v & 0xFFu);
    p[1] = (uint8_t)(v >> 8);
}

static void put_u32(uint8_t *p, uint32_t v)
{
    p[0] = (uint8_t)(v & 0xFFu);
    p[1] = (uint8_t)((v >> 8) & 0xFFu);
    p[2] = (uint8_t)((v >> 16) & 0xFFu);
    p[3] = (uint8_t)(v >> 24);
}

static uint16_t get_u16(const uint8_t *p) { return (uint16_t)(p[0] | (uint16_t)(p[1] << 8)); }

static uint32_t get_u32(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}

/* two's complement without relying on implementation-defined conversions */
static int16_t get_i16(const uint8_t *p)
{
    uint16_t u = get_u16(p);
    return (int16_t)((int32_t)u - ((u & 0x8000u) ? 65536 : 0));
}

static int32_t get_i32(const uint8_t *p)
{
    uint32_t u = get_u32(p);
    if (u & 0x80000000u) return (int32_t)(u - 0x80000000u) - (int32_t)0x7FFFFFFF - 1;
    return (int32_t)u;
}

static void put_f32(uint8_t *p, float f)
{
    uint32_t u;
    memcpy(&u, &f, sizeof u); /* IEEE-754 binary32 assumed (documented) */
    put_u32(p, u);
}

static float get_f32(const uint8_t *p)
{
    uint32_t u = get_u32(p);
    float f;
    memcpy(&f, &u, sizeof f);
    return f;
}

static int zero_from(const uint8_t *payload, size_t from)
{
    size_t i;
    for (i = from; i < OML_PAYLOAD_SIZE; ++i)
        if (payload[i] != 0u) return 0;
    return 1;
}

/* ---- frames --------------------------------------------------------- */

static uint16_t frame_crc(const uint8_t *bytes, size_t crc_offset, uint8_t extra)
{
    /* bytes 2..crc_offset-1 (type, seq, payload[, signature]), then the CRC_EXTRA of the type */
    uint16_t crc = OML_CRC_INIT;
    size_t i;
    for (i = 2; i < crc_offset; ++i) crc = oml_crc16_accumulate(crc, bytes[i]);
    return oml_crc16_accumulate(crc, extra);
}

int oml_frame_encode(const oml_frame *f, uint8_t out[OML_FRAME_SIZE])
{
    const type_info *t;
    if (!f || !out) return OML_ERR_NULL;
    t = find_type(f->type);
    if (!t) return OML_ERR_TYPE;
    out[0] = (uint8_t)OML_STX0;
    out[1] = (uint8_t)OML_STX1;
    out[2] = f->type;
    put_u16(out + 3, f->seq);
    memcpy(out + OML_HEADER_SIZE, f->payload, OML_PAYLOAD_SIZE);
    put_u16(out + OML_CRC_OFFSET, frame_crc(out, OML_CRC_OFFSET, t->extra));
    return OML_OK;
}

int oml_frame_decode(const uint8_t in[OML_FRAME_SIZE], oml_frame *f)
{
    const type_info *t;
    if (!in || !f) return OML_ERR_NULL;
    if (in[0] != OML_STX0 || in[1] != OML_STX1) return OML_ERR_FRAMING;
    t = find_type(in[2]);
    if (!t) return OML_ERR_FRAMING;
    if (frame_crc(in, OML_CRC_OFFSET, t->extra) != get_u16(in + OML_CRC_OFFSET)) return OML_ERR_CRC;
    f->type = in[2];
    f->seq = get_u16(in + 3);
    memcpy(f->payload, in + OML_HEADER_SIZE, OML_PAYLOAD_SIZE);
    f->auth = OML_AUTH_NONE;
    f->link_id = 0;
    f->timestamp = 0;
    memset(f->tag, 0, sizeof f->tag);
    return OML_OK;
}

int oml_frame_size(uint8_t stx1)
{
    if (stx1 == OML_STX1) return OML_FRAME_SIZE;
    if (stx1 == OML_STX1_SIGNED) return OML_SIGNED_FRAME_SIZE;
    return 0;
}

static uint64_t get_u48(const uint8_t *p)
{
    return (uint64_t)get_u32(p) | ((uint64_t)get_u16(p + 4) << 32);
}

static void put_u48(uint8_t *p, uint64_t v)
{
    put_u32(p, (uint32_t)(v & 0xFFFFFFFFu));
    put_u16(p + 4, (uint16_t)((v >> 32) & 0xFFFFu));
}

int oml_frame_decode_n(const uint8_t *in, size_t n, oml_frame *f)
{
    const type_info *t;
    if (!in || !f) return OML_ERR_NULL;
    if (n == OML_FRAME_SIZE) return oml_frame_decode(in, f);
    if (n != OML_SIGNED_FRAME_SIZE || in[0] != OML_STX0 || in[1] != OML_STX1_SIGNED)
        return OML_ERR_FRAMING;
    t = find_type(in[2]);
    if (!t) return OML_ERR_FRAMING;
    if (frame_crc(in, OML_SIGNED_CRC_OFFSET, t->extra) != get_u16(in + OML_SIGNED_CRC_OFFSET))
        return OML_ERR_CRC;
    if (in[OML_SIG_VERSION_OFFSET] != OML_PROTOCOL_VERSION) return OML_ERR_VERSION;
    f->type = in[2];
    f->seq = get_u16(in + 3);
    memcpy(f->payload, in + OML_HEADER_SIZE, OML_PAYLOAD_SIZE);
    f->auth = OML_AUTH_UNVERIFIED;
    f->link_id = in[OML_SIG_LINK_OFFSET];
    f->timestamp = get_u48(in + OML_SIG_TIME_OFFSET);
    memcpy(f->tag, in + OML_SIG_TAG_OFFSET, OML_SIG_TAG_SIZE);
    return OML_OK;
}

int oml_frame_validate(const oml_frame *f)
{
    const uint8_t *p;
    int i;
    if (!f) return OML_ERR_NULL;
    p = f->payload;
    switch (f->type) {
    case OML_MSG_COMMAND:
        if ((p[8] & OML_CMD_RESERVED) || !zero_from(p, 13)) return OML_ERR_RESERVED;
        return OML_OK;
    case OML_MSG_PING:
        return zero_from(p, 4) ? OML_OK : OML_ERR_RESERVED;
    case OML_MSG_STATUS:
        return (p[24] & OML_ST_RESERVED) ? OML_ERR_RESERVED : OML_OK;
    case OML_MSG_PONG:
        return OML_OK;
    case OML_MSG_POSE:
        for (i = 0; i < 6; ++i) {
            float v = get_f32(p + 4 * i);
            if (!isfinite(v)) return OML_ERR_RANGE;
        }
        return OML_OK;
    case OML_MSG_SESSION:
        return zero_from(p, 20) ? OML_OK : OML_ERR_RESERVED;
    case OML_MSG_REFERENCE:
        return (p[24] & OML_REF_RESERVED) ? OML_ERR_RESERVED : OML_OK;
    default:
        return OML_ERR_TYPE;
    }
}

/* ---- messages ------------------------------------------------------- */

static int begin(oml_frame *f, int type)
{
    if (!f) return OML_ERR_NULL;
    f->type = (uint8_t)type;
    memset(f->payload, 0, OML_PAYLOAD_SIZE);
    return OML_OK;
}

static int check_unpack(const oml_frame *f, const void *m, int type)
{
    if (!f || !m) return OML_ERR_NULL;
    if (f->type != (uint8_t)type) return OML_ERR_TYPE;
    return oml_frame_validate(f);
}

int oml_pack_command(const oml_command *m, oml_frame *f)
{
    int i;
    if (!m || begin(f, OML_MSG_COMMAND)) return OML_ERR_NULL;
    for (i = 0; i < 3; ++i) put_u16(f->payload + 2 * i, (uint16_t)m->u_mV[i]);
    put_u16(f->payload + 6, m->status_seq);
    f->payload[8] = m->flags;
    put_u32(f->payload + 9, m->status_t_ms);
    return oml_frame_validate(f);
}

int oml_unpack_command(const oml_frame *f, oml_command *m)
{
    int i, err = check_unpack(f, m, OML_MSG_COMMAND);
    if (err) return err;
    for (i = 0; i < 3; ++i) m->u_mV[i] = get_i16(f->payload + 2 * i);
    m->status_seq = get_u16(f->payload + 6);
    m->flags = f->payload[8];
    m->status_t_ms = get_u32(f->payload + 9);
    return OML_OK;
}

int oml_pack_reference(const oml_reference *m, oml_frame *f)
{
    int i, j;
    if (!m || begin(f, OML_MSG_REFERENCE)) return OML_ERR_NULL;
    for (i = 0; i < OML_REF_ROWS; ++i)
        for (j = 0; j < 3; ++j) put_u16(f->payload + 6 * i + 2 * j, (uint16_t)m->xbar[i][j]);
    put_u16(f->payload + 18, m->status_seq);
    put_u32(f->payload + 20, m->status_t_ms);
    f->payload[24] = m->flags;
    return oml_frame_validate(f);
}

int oml_unpack_reference(const oml_frame *f, oml_reference *m)
{
    int i, j, err = check_unpack(f, m, OML_MSG_REFERENCE);
    if (err) return err;
    for (i = 0; i < OML_REF_ROWS; ++i)
        for (j = 0; j < 3; ++j) m->xbar[i][j] = get_i16(f->payload + 6 * i + 2 * j);
    m->status_seq = get_u16(f->payload + 18);
    m->status_t_ms = get_u32(f->payload + 20);
    m->flags = f->payload[24];
    return OML_OK;
}

static double ref_lsb(int j) { return j < 2 ? OML_REF_V_PER_LSB : OML_REF_W_PER_LSB; }

int oml_reference_row_set(oml_reference *m, int row, const double x[3])
{
    int j, err = OML_OK;
    if (!m || !x) return OML_ERR_NULL;
    if (row < 0 || row >= OML_REF_ROWS) return OML_ERR_RANGE;
    for (j = 0; j < 3; ++j) {
        double c = x[j] / ref_lsb(j);
        if (!(c >= -32767.5 && c < 32767.5)) { /* also NaN */
            err = OML_ERR_RANGE;
            break;
        }
        m->xbar[row][j] = (int16_t)(c < 0.0 ? -floor(-c + 0.5) : floor(c + 0.5));
    }
    if (err)
        for (j = 0; j < 3; ++j) m->xbar[row][j] = 0;
    return err;
}

void oml_reference_row_get(const oml_reference *m, int row, double x[3])
{
    int j;
    if (!m || !x || row < 0 || row >= OML_REF_ROWS) return;
    for (j = 0; j < 3; ++j) x[j] = (double)m->xbar[row][j] * ref_lsb(j);
}

int oml_pack_ping(const oml_ping *m, oml_frame *f)
{
    if (!m || begin(f, OML_MSG_PING)) return OML_ERR_NULL;
    put_u32(f->payload, m->token);
    return OML_OK;
}

int oml_unpack_ping(const oml_frame *f, oml_ping *m)
{
    int err = check_unpack(f, m, OML_MSG_PING);
    if (err) return err;
    m->token = get_u32(f->payload);
    return OML_OK;
}

int oml_pack_status(const oml_status *m, oml_frame *f)
{
    int i;
    if (!m || begin(f, OML_MSG_STATUS)) return OML_ERR_NULL;
    put_u32(f->payload, m->t_ms);
    for (i = 0; i < 3; ++i) put_u32(f->payload + 4 + 4 * i, (uint32_t)m->counts[i]);
    for (i = 0; i < 3; ++i) put_u16(f->payload + 16 + 2 * i, (uint16_t)m->u_mV[i]);
    put_u16(f->payload + 22, m->cmd_seq);
    f->payload[24] = m->flags;
    return oml_frame_validate(f);
}

int oml_unpack_status(const oml_frame *f, oml_status *m)
{
    int i, err = check_unpack(f, m, OML_MSG_STATUS);
    if (err) return err;
    m->t_ms = get_u32(f->payload);
    for (i = 0; i < 3; ++i) m->counts[i] = get_i32(f->payload + 4 + 4 * i);
    for (i = 0; i < 3; ++i) m->u_mV[i] = get_i16(f->payload + 16 + 2 * i);
    m->cmd_seq = get_u16(f->payload + 22);
    m->flags = f->payload[24];
    return OML_OK;
}

int oml_pack_pong(const oml_pong *m, oml_frame *f)
{
    uint8_t *p;
    if (!m || begin(f, OML_MSG_PONG)) return OML_ERR_NULL;
    p = f->payload;
    put_u32(p, m->token);
    put_u32(p + 4, m->t_ms);
    p[8] = m->version;
    put_u16(p + 9, m->period_ms);
    put_u16(p + 11, m->watchdog_ms);
    put_u32(p + 13, m->counts_per_rev);
    put_u16(p + 17, m->rx_frames);
    put_u16(p + 19, m->rx_crc_errors);
    put_u16(p + 21, m->rx_framing_errors);
    put_u16(p + 23, m->rx_lost);
    return OML_OK;
}

int oml_unpack_pong(const oml_frame *f, oml_pong *m)
{
    const uint8_t *p;
    int err = check_unpack(f, m, OML_MSG_PONG);
    if (err) return err;
    p = f->payload;
    m->token = get_u32(p);
    m->t_ms = get_u32(p + 4);
    m->version = p[8];
    m->period_ms = get_u16(p + 9);
    m->watchdog_ms = get_u16(p + 11);
    m->counts_per_rev = get_u32(p + 13);
    m->rx_frames = get_u16(p + 17);
    m->rx_crc_errors = get_u16(p + 19);
    m->rx_framing_errors = get_u16(p + 21);
    m->rx_lost = get_u16(p + 23);
    return OML_OK;
}

int oml_pack_pose(const oml_pose *m, oml_frame *f)
{
    int i;
    if (!m || begin(f, OML_MSG_POSE)) return OML_ERR_NULL;
    for (i = 0; i < 3; ++i) put_f32(f->payload + 4 * i, m->pose[i]);
    for (i = 0; i < 3; ++i) put_f32(f->payload + 12 + 4 * i, m->twist[i]);
    f->payload[24] = m->tick;
    return oml_frame_validate(f);
}

int oml_unpack_pose(const oml_frame *f, oml_pose *m)
{
    int i, err = check_unpack(f, m, OML_MSG_POSE);
    if (err) return err;
    for (i = 0; i < 3; ++i) m->pose[i] = get_f32(f->payload + 4 * i);
    for (i = 0; i < 3; ++i) m->twist[i] = get_f32(f->payload + 12 + 4 * i);
    m->tick = f->payload[24];
    return OML_OK;
}

int oml_pack_session(const oml_session *m, oml_frame *f)
{
    uint8_t *p;
    if (!m || begin(f, OML_MSG_SESSION)) return OML_ERR_NULL;
    p = f->payload;
    put_u32(p, m->token);
    memcpy(p + 4, m->nonce, OML_NONCE_SIZE);
    put_u16(p + 12, m->rx_bad_signature);
    put_u16(p + 14, m->rx_stale);
    put_u16(p + 16, m->rx_unsigned);
    put_u16(p + 18, m->rx_late);
    return OML_OK;
}

int oml_unpack_session(const oml_frame *f, oml_session *m)
{
    const uint8_t *p;
    int err = check_unpack(f, m, OML_MSG_SESSION);
    if (err) return err;
    p = f->payload;
    m->token = get_u32(p);
    memcpy(m->nonce, p + 4, OML_NONCE_SIZE);
    m->rx_bad_signature = get_u16(p + 12);
    m->rx_stale = get_u16(p + 14);
    m->rx_unsigned = get_u16(p + 16);
    m->rx_late = get_u16(p + 18);
    return OML_OK;
}

/* ---- signing -------------------------------------------------------- */

int oml_type_in_session(int type)
{
    return type == OML_MSG_COMMAND || type == OML_MSG_STATUS || type == OML_MSG_POSE ||
           type == OML_MSG_REFERENCE;
}

int oml_auth_init(oml_auth *a, const uint8_t *key, size_t key_len, uint8_t link_id)
{
    if (!a || !key) return OML_ERR_NULL;
    memset(a, 0, sizeof *a);
    if (key_len != OML_KEY_SIZE) return OML_ERR_RANGE;
    oml_hmac_sha256_key(&a->key, key, key_len);
    a->link_id = link_id;
    return OML_OK;
}

void oml_auth_set_nonce(oml_auth *a, const uint8_t nonce[OML_NONCE_SIZE])
{
    if (!a || !nonce) return;
    memcpy(a->nonce, nonce, OML_NONCE_SIZE);
    a->have_nonce = 1;
    memset(a->rx, 0, sizeof a->rx);
}

void oml_auth_forget(oml_auth *a)
{
    if (a) memset(a->rx, 0, sizeof a->rx);
}

void oml_auth_clear(oml_auth *a)
{
    if (a) oml_wipe(a, sizeof *a);
}

/* Bytes 0..37 of the signed frame of f with link id and timestamp. */
static void signed_head(const oml_frame *f, uint8_t link_id, uint64_t ts, uint8_t out[38])
{
    out[0] = (uint8_t)OML_STX0;
    out[1] = (uint8_t)OML_STX1_SIGNED;
    out[2] = f->type;
    put_u16(out + 3, f->seq);
    memcpy(out + OML_HEADER_SIZE, f->payload, OML_PAYLOAD_SIZE);
    out[OML_SIG_VERSION_OFFSET] = (uint8_t)OML_PROTOCOL_VERSION;
    out[OML_SIG_LINK_OFFSET] = link_id;
    put_u48(out + OML_SIG_TIME_OFFSET, ts);
}

/* tag = the first 8 bytes of HMAC-SHA256(key, nonce || head); the nonce is
 * zero for handshake messages. */
static void frame_tag(const oml_auth *a, int type, const uint8_t head[38],
                      uint8_t tag[OML_SIG_TAG_SIZE])
{
    uint8_t msg[OML_NONCE_SIZE + OML_SIG_TAG_OFFSET], mac[OML_SHA256_DIGEST];
    if (oml_type_in_session(type))
        memcpy(msg, a->nonce, OML_NONCE_SIZE);
    else
        memset(msg, 0, OML_NONCE_SIZE);
    memcpy(msg + OML_NONCE_SIZE, head, OML_SIG_TAG_OFFSET);
    oml_hmac_sha256_msg(&a->key, msg, sizeof msg, mac);
    memcpy(tag, mac, OML_SIG_TAG_SIZE);
    oml_wipe(mac, sizeof mac);
}

int oml_frame_sign(oml_auth *a, const oml_frame *f, uint64_t now, uint8_t out[OML_SIGNED_FRAME_SIZE])
{
    const type_info *t;
    uint64_t ts;
    if (!a || !f || !out) return OML_ERR_NULL;
    t = find_type(f->type);
    if (!t) return OML_ERR_TYPE;
    if (oml_type_in_session(f->type) && !a->have_nonce) return OML_ERR_SESSION;
    if (a->tx_timestamp >= OML_TIMESTAMP_MAX) return OML_ERR_RANGE;
    ts = now & OML_TIMESTAMP_MAX;
    if (ts <= a->tx_timestamp) ts = a->tx_timestamp + 1u;
    signed_head(f, a->link_id, ts, out);
    frame_tag(a, f->type, out, out + OML_SIG_TAG_OFFSET);
    put_u16(out + OML_SIGNED_CRC_OFFSET, frame_crc(out, OML_SIGNED_CRC_OFFSET, t->extra));
    a->tx_timestamp = ts;
    return OML_OK;
}

int oml_auth_verify(oml_auth *a, oml_frame *f)
{
    uint8_t head[OML_SIG_TAG_OFFSET], tag[OML_SIG_TAG_SIZE];
    oml_auth_stream *s = NULL;
    int i, session, ok;
    if (!a || !f) return OML_ERR_NULL;
    if (f->auth == OML_AUTH_NONE) return OML_ERR_UNSIGNED;
    /* direction: the link id is in the tag; a frame of this end's own link id can only be
     * one of its own frames sent back (harmless while every type is one-way, refused
     * so that it stays harmless) */
    if (f->link_id == a->link_id) return OML_ERR_DIRECTION;
    session = oml_type_in_session(f->type);
    if (session && !a->have_nonce) return OML_ERR_SESSION;
    signed_head(f, f->link_id, f->timestamp, head);
    frame_tag(a, f->type, head, tag);
    ok = oml_ct_equal(tag, f->tag, OML_SIG_TAG_SIZE);
    if (!ok) return OML_ERR_SIGNATURE;
    if (session) {
        /* freshness: strictly newer than the last accepted on this link */
        for (i = 0; i < OML_AUTH_LINKS; ++i)
            if (a->rx[i].used && a->rx[i].link_id == f->link_id) s = &a->rx[i];
        if (s && f->timestamp <= s->timestamp) return OML_ERR_STALE;
        if (!s) {
            for (i = 0; i < OML_AUTH_LINKS && !s; ++i)
                if (!a->rx[i].used) s = &a->rx[i];
            if (!s) return OML_ERR_STALE; /* more links than tracked: freshness unknown */
            s->used = 1;
            s->link_id = f->link_id;
        }
        s->timestamp = f->timestamp;
    }
    f->auth = OML_AUTH_VERIFIED;
    return OML_OK;
}

void oml_fresh_init(oml_freshness *s)
{
    if (s) memset(s, 0, sizeof *s);
}

void oml_fresh_sent(oml_freshness *s, uint32_t t_ms)
{
    if (!s) return;
    s->sent[s->next] = t_ms;
    s->next = (uint8_t)((s->next + 1u) % OML_FRESH_STATUSES);
    if (s->n < OML_FRESH_STATUSES) ++s->n;
}

int oml_fresh_accept(oml_freshness *s, uint32_t status_t_ms)
{
    uint8_t i;
    int found = 0;
    if (!s) return 0;
    /* the frames sent, not the ticks: a robot that merged late ticks sent fewer STATUS
     * frames, and its last ones stay answerable */
    for (i = 0; i < s->n; ++i) found |= s->sent[i] == status_t_ms;
    if (!found) return 0;
    /* in order, each once: newer than the last answered (by less than 2^31 ms) */
    if (s->have_answered && (uint32_t)(status_t_ms - s->answered) - 1u >= 0x7FFFFFFFu)
        return 0;
    s->have_answered = 1;
    s->answered = status_t_ms;
    return 1;
}

int oml_volts_to_mV(double volts, int16_t *mV)
{
    double x, r;
    if (!mV) return OML_ERR_NULL;
    *mV = 0;
    if (!isfinite(volts)) return OML_ERR_RANGE;
    x = volts * 1000.0;
    r = x >= 0.0 ? floor(x + 0.5) : -floor(-x + 0.5);
    if (r > 32767.0 || r < -32767.0) return OML_ERR_RANGE;
    *mV = (int16_t)r;
    return OML_OK;
}

/* ---- decoder -------------------------------------------------------- */

void oml_decoder_init(oml_decoder *d)
{
    if (!d) return;
    memset(d, 0, sizeof *d);
    d->unit = OML_FRAME_SIZE;
    d->auth = NULL;
}

void oml_decoder_set_auth(oml_decoder *d, oml_auth *a)
{
    if (d) d->auth = a;
}

void oml_decoder_clear_counters(oml_decoder *d)
{
    if (!d) return;
    memset(&d->count, 0, sizeof d->count);
}

/* Could p[0..n) be the beginning of a frame? */
static int prefix_ok(const uint8_t *p, size_t n)
{
    if (n >= 1 && p[0] != OML_STX0) return 0;
    if (n >= 2 && p[1] != OML_STX1 && p[1] != OML_STX1_SIGNED) return 0;
    if (n >= 3 && !oml_type_known(p[2])) return 0;
    return 1;
}

/* Frame-sized chunks in a run of n unframeable bytes: ceil(n / unit). */
static uint32_t chunks(uint32_t n, uint32_t unit) { return n / unit + (n % unit != 0); }

/* Drop bytes from the front until what is left could start a frame.  Bytes
 * that belonged to a failed candidate are already accounted for by its CRC
 * error; the others are framing errors, one per frame-sized chunk of a run,
 * so that each of several frames in a row whose headers were hit counts. */
static void resync(oml_decoder *d)
{
    uint8_t i = 1, fresh;
    while (i < d->n && !prefix_ok(d->buf + i, (size_t)(d->n - i))) ++i;
    d->count.bytes_discarded += i;
    fresh = (uint8_t)(i > d->covered ? i - d->covered : 0);
    if (fresh) {
        uint32_t before;
        if (!d->in_run) {
            d->in_run = 1;
            d->run_len = 0;
        }
        before = d->run_len;
        d->run_len += fresh;
        d->count.framing_errors += chunks(d->run_len, d->unit) - chunks(before, d->unit);
    }
    d->covered = (uint8_t)(d->covered > i ? d->covered - i : 0);
    memmove(d->buf, d->buf + i, (size_t)(d->n - i));
    d->n = (uint8_t)(d->n - i);
}

static void track_seq(oml_decoder *d, uint16_t seq)
{
    if (d->have_seq && seq != d->next_seq) {
        uint16_t gap = (uint16_t)(seq - d->next_seq);
        if (gap < 0x8000u) {
            d->count.seq_lost += gap;
            ++d->count.seq_gaps;
        } else {
            ++d->count.seq_backwards;
        }
    }
    d->have_seq = 1;
    d->next_seq = (uint16_t)(seq + 1u);
}

/* The candidate of `size` bytes at the front is rejected: its bytes are
 * rescanned (from the second one) like a failed CRC; its seq is not trusted. */
static int reject(oml_decoder *d, uint32_t *counter, uint8_t size)
{
    ++*counter;
    d->in_run = 0;
    d->covered = size;
    resync(d);
    return 0;
}

/* Check the complete candidate of `size` bytes at the front of buf: 1 and *out
 * if it is delivered (the bytes after it stay held), 0 if rejected. */
static int candidate(oml_decoder *d, uint8_t size, oml_frame *out)
{
    oml_frame f;
    int err = oml_frame_decode_n(d->buf, size, &f);
    /* the prefix was checked: only the CRC or a signed frame's version can fail here */
    if (err == OML_ERR_VERSION) return reject(d, &d->count.invalid, size);
    if (err != OML_OK) return reject(d, &d->count.crc_errors, size);
    /* a good CRC on a bad payload: a sender bug, or a chance match in garbage */
    if (oml_frame_validate(&f) != OML_OK) return reject(d, &d->count.invalid, size);
    if (d->auth) {
        err = oml_auth_verify(d->auth, &f);
        if (err == OML_ERR_UNSIGNED) return reject(d, &d->count.unsigned_rejected, size);
        if (err == OML_ERR_STALE) return reject(d, &d->count.stale, size);
        if (err != OML_OK) return reject(d, &d->count.bad_signature, size);
    }
    memmove(d->buf, d->buf + size, (size_t)(d->n - size));
    d->n = (uint8_t)(d->n - size);
    d->unit = size;
    d->covered = 0;
    d->in_run = 0;
    track_seq(d, f.seq);
    ++d->count.frames;
    if (out) *out = f;
    return 1;
}

int oml_decoder_push(oml_decoder *d, uint8_t byte, oml_frame *out)
{
    if (!d) return 0;
    if (d->n >= OML_MAX_FRAME_SIZE) resync(d); /* not reached: a full buffer is checked */
    d->buf[d->n++] = byte;
    /* A rejected 48-byte candidate can leave a complete 32-byte frame after the
     * rescan, so check until what is held is shorter than the frame it starts. */
    for (;;) {
        int size;
        if (!prefix_ok(d->buf, d->n)) resync(d);
        if (d->n < 2) return 0;
        size = oml_frame_size(d->buf[1]);
        if (d->n < size) return 0;
        if (candidate(d, (uint8_t)size, out)) return 1;
    }
}

size_t oml_decoder_feed(oml_decoder *d, const uint8_t *data, size_t n, oml_frame *out, int *got)
{
    size_t i = 0;
    int g = 0;
    if (d && data)
        while (i < n && !g) g = oml_decoder_push(d, data[i++], out);
    if (got) *got = g;
    return i;
}
