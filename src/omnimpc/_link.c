/* CPython binding of the robot-link framing (omnimpc/link.h, docs/protocol.md).
 *
 * encode_*() build the 32 wire bytes of one frame from SI values (volts are
 * converted to mV by oml_volts_to_mV(): NaN, inf and out-of-range values
 * raise ValueError naming the field).  Decoder wraps oml_decoder: feed()
 * takes any bytes-like object and returns the messages it completed, as
 * struct sequences (Command, Ping, Status, Pong, Pose).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <float.h>
#include <math.h>
#include <string.h>

#include "omnimpc/link.h"

/* ---- argument helpers ----------------------------------------------- */

/* An integer in [0, max]; ValueError naming `name` otherwise. */
static int get_uint(PyObject *obj, const char *name, unsigned long long max,
                    unsigned long long *out)
{
    int overflow = 0;
    long long v;
    if (!PyLong_Check(obj) && !PyIndex_Check(obj)) {
        PyErr_Format(PyExc_TypeError, "%s = %R: expected an integer", name, obj);
        return -1;
    }
    v = PyLong_AsLongLongAndOverflow(obj, &overflow);
    if (v == -1 && PyErr_Occurred()) return -1;
    if (overflow || v < 0 || (unsigned long long)v > max) {
        PyErr_Format(PyExc_ValueError, "%s = %R: must be an integer in 0..%llu", name, obj, max);
        return -1;
    }
    *out = (unsigned long long)v;
    return 0;
}

static int get_u16(PyObject *obj, const char *name, uint16_t *out)
{
    unsigned long long v;
    if (get_uint(obj, name, 0xFFFFu, &v) < 0) return -1;
    *out = (uint16_t)v;
    return 0;
}

/* Any integer, reduced mod 2^32 as on the wire (time stamps, encoder counts). */
static int get_wrap32(PyObject *obj, const char *name, uint32_t *out)
{
    unsigned long long v;
    PyObject *index;
    if (!PyLong_Check(obj) && !PyIndex_Check(obj)) {
        PyErr_Format(PyExc_TypeError, "%s = %R: expected an integer", name, obj);
        return -1;
    }
    index = PyNumber_Index(obj);
    if (!index) return -1;
    v = PyLong_AsUnsignedLongLongMask(index);
    Py_DECREF(index);
    if (v == (unsigned long long)-1 && PyErr_Occurred()) return -1;
    *out = (uint32_t)(v & 0xFFFFFFFFull);
    return 0;
}

/* Exactly 3 items of a sequence as new references. */
static int get_three(PyObject *obj, const char *name, PyObject *items[3])
{
    PyObject *seq = PySequence_Fast(obj, "");
    Py_ssize_t i;
    if (!seq) {
        PyErr_Format(PyExc_TypeError, "%s: expected a sequence of 3 values", name);
        return -1;
    }
    if (PySequence_Fast_GET_SIZE(seq) != 3) {
        PyErr_Format(PyExc_ValueError, "%s: expected 3 values, got %zd", name,
                     PySequence_Fast_GET_SIZE(seq));
        Py_DECREF(seq);
        return -1;
    }
    for (i = 0; i < 3; ++i) {
        items[i] = PySequence_Fast_GET_ITEM(seq, i);
        Py_INCREF(items[i]);
    }
    Py_DECREF(seq);
    return 0;
}

static void drop_three(PyObject *items[3])
{
    Py_DECREF(items[0]);
    Py_DECREF(items[1]);
    Py_DECREF(items[2]);
}

/* Three voltages [V] -> mV, refusing NaN, inf and |u| > 32.767 V. */
static int get_volts(PyObject *obj, const char *name, int16_t mV[3])
{
    PyObject *items[3];
    int i;
    if (get_three(obj, name, items) < 0) return -1;
    for (i = 0; i < 3; ++i) {
        double v = PyFloat_AsDouble(items[i]);
        if (v == -1.0 && PyErr_Occurred()) {
            PyErr_Clear();
            PyErr_Format(PyExc_TypeError, "%s[%d] = %R: expected a number [V]", name, i,
                         items[i]);
            drop_three(items);
            return -1;
        }
        if (oml_volts_to_mV(v, &mV[i]) != OML_OK) {
            PyErr_Format(PyExc_ValueError, "%s[%d] = %R V: %s", name, i, items[i],
                         isfinite(v) ? "outside +-32.767 V (int16 mV on the wire)"
                                     : "not finite; NaN/inf is never sent");
            drop_three(items);
            return -1;
        }
    }
    drop_three(items);
    return 0;
}

/* Three finite numbers representable as float32. */
static int get_floats(PyObject *obj, const char *name, float out[3])
{
    PyObject *items[3];
    int i;
    if (get_three(obj, name, items) < 0) return -1;
    for (i = 0; i < 3; ++i) {
        double v = PyFloat_AsDouble(items[i]);
        if (v == -1.0 && PyErr_Occurred()) {
            PyErr_Clear();
            PyErr_Format(PyExc_TypeError, "%s[%d] = %R: expected a number", name, i, items[i]);
            drop_three(items);
            return -1;
        }
        if (!isfinite(v) || fabs(v) > (double)FLT_MAX) {
            PyErr_Format(PyExc_ValueError, "%s[%d] = %R: must be finite and within float32",
                         name, i, items[i]);
            drop_three(items);
            return -1;
        }
        out[i] = (float)v;
    }
    drop_three(items);
    return 0;
}

static int get_counts(PyObject *obj, int32_t out[3])
{
    PyObject *items[3];
    int i;
    static const char *names[3] = {"counts[0]", "counts[1]", "counts[2]"};
    if (get_three(obj, "counts", items) < 0) return -1;
    for (i = 0; i < 3; ++i) {
        uint32_t u;
        if (get_wrap32(items[i], names[i], &u) < 0) {
            drop_three(items);
            return -1;
        }
        /* two's complement of the wrapped value */
        out[i] = (u & 0x80000000u) ? (int32_t)(u - 0x80000000u) - (int32_t)0x7FFFFFFF - 1
                                   : (int32_t)u;
    }
    drop_three(items);
    return 0;
}

static PyObject *frame_bytes(oml_frame *f, int pack_err, uint16_t seq)
{
    uint8_t out[OML_FRAME_SIZE];
    if (pack_err != OML_OK) {
        PyErr_Format(PyExc_ValueError, "cannot encode %s: %s", oml_type_string(f->type),
                     oml_error_string(pack_err));
        return NULL;
    }
    f->seq = seq;
    if (oml_frame_encode(f, out) != OML_OK) {
        PyErr_SetString(PyExc_ValueError, "cannot encode frame");
        return NULL;
    }
    return PyBytes_FromStringAndSize((const char *)out, OML_FRAME_SIZE);
}

/* ---- message types --------------------------------------------------- */

static PyTypeObject CommandType, PingType, StatusType, PongType, PoseType;

static PyStructSequence_Field command_fields[] = {
    {"seq", "frame sequence number"},
    {"u", "motor voltages u1..u3 [V] (tuple)"},
    {"u_mV", "the same as sent [mV] (tuple of int)"},
    {"status_seq", "seq of the STATUS this command was computed from"},
    {"flags", "CMD_* bits (CMD_ENABLE)"},
    {NULL, NULL},
};
static PyStructSequence_Desc command_desc = {"omnimpc.link.Command",
                                             "PC -> robot: motor voltages.", command_fields, 5};

static PyStructSequence_Field ping_fields[] = {
    {"seq", "frame sequence number"},
    {"token", "opaque value echoed in the PONG"},
    {NULL, NULL},
};
static PyStructSequence_Desc ping_desc = {"omnimpc.link.Ping", "PC -> robot: echo request.",
                                          ping_fields, 2};

static PyStructSequence_Field status_fields[] = {
    {"seq", "frame sequence number"},
    {"t_ms", "robot time at the end of the period [ms]"},
    {"counts", "cumulative encoder counts of wheels 1..3 (int32, wrap mod 2^32)"},
    {"u", "voltages applied during the period [V]"},
    {"u_mV", "the same [mV]"},
    {"cmd_seq", "seq of the COMMAND in effect at the end of the period"},
    {"flags", "ST_* bits"},
    {NULL, NULL},
};
static PyStructSequence_Desc status_desc = {
    "omnimpc.link.Status", "robot -> PC: time stamp, encoders, applied voltages, flags.",
    status_fields, 7};

static PyStructSequence_Field pong_fields[] = {
    {"seq", "frame sequence number"},
    {"token", "the PING's token"},
    {"t_ms", "robot time [ms]"},
    {"version", "protocol version of the robot"},
    {"period_ms", "control period of the robot [ms]"},
    {"watchdog_ms", "watchdog timeout [ms]"},
    {"counts_per_rev", "encoder counts per wheel revolution"},
    {"rx_frames", "frames the robot decoded (mod 2^16)"},
    {"rx_crc_errors", "CRC failures seen by the robot (mod 2^16)"},
    {"rx_framing_errors", "framing errors seen by the robot (mod 2^16)"},
    {"rx_lost", "frames the robot found missing by seq (mod 2^16)"},
    {NULL, NULL},
};
static PyStructSequence_Desc pong_desc = {
    "omnimpc.link.Pong", "robot -> PC: echo reply, robot description, robot-side counters.",
    pong_fields, 11};

static PyStructSequence_Field pose_fields[] = {
    {"seq", "frame sequence number"},
    {"pose", "x [m], y [m], theta [rad] (float32 values)"},
    {"twist", "v [m/s], v_n [m/s], w [rad/s] (float32 values)"},
    {"tick", "(t_ms / period_ms) mod 256 of the STATUS it belongs to"},
    {NULL, NULL},
};
static PyStructSequence_Desc pose_desc = {
    "omnimpc.link.Pose", "robot -> PC: the robot's pose and twist estimate.", pose_fields, 4};

static PyObject *mv_tuple(const int16_t mv[3], int volts)
{
    if (volts)
        return Py_BuildValue("(ddd)", mv[0] / 1000.0, mv[1] / 1000.0, mv[2] / 1000.0);
    return Py_BuildValue("(iii)", (int)mv[0], (int)mv[1], (int)mv[2]);
}

static PyObject *new_message(PyTypeObject *type, PyObject **items, int n)
{
    PyObject *r;
    int i;
    for (i = 0; i < n; ++i)
        if (!items[i]) goto fail;
    r = PyStructSequence_New(type);
    if (!r) goto fail;
    for (i = 0; i < n; ++i) PyStructSequence_SET_ITEM(r, i, items[i]);
    return r;
fail:
    for (i = 0; i < n; ++i) Py_XDECREF(items[i]);
    return NULL;
}

/* A validated frame as its message object. */
static PyObject *message_from_frame(const oml_frame *f)
{
    PyObject *it[11];
    switch (f->type) {
    case OML_MSG_COMMAND: {
        oml_command m;
        if (oml_unpack_command(f, &m) != OML_OK) break;
        it[0] = PyLong_FromLong(f->seq);
        it[1] = mv_tuple(m.u_mV, 1);
        it[2] = mv_tuple(m.u_mV, 0);
        it[3] = PyLong_FromLong(m.status_seq);
        it[4] = PyLong_FromLong(m.flags);
        return new_message(&CommandType, it, 5);
    }
    case OML_MSG_PING: {
        oml_ping m;
        if (oml_unpack_ping(f, &m) != OML_OK) break;
        it[0] = PyLong_FromLong(f->seq);
        it[1] = PyLong_FromUnsignedLong(m.token);
        return new_message(&PingType, it, 2);
    }
    case OML_MSG_STATUS: {
        oml_status m;
        if (oml_unpack_status(f, &m) != OML_OK) break;
        it[0] = PyLong_FromLong(f->seq);
        it[1] = PyLong_FromUnsignedLong(m.t_ms);
        it[2] = Py_BuildValue("(lll)", (long)m.counts[0], (long)m.counts[1], (long)m.counts[2]);
        it[3] = mv_tuple(m.u_mV, 1);
        it[4] = mv_tuple(m.u_mV, 0);
        it[5] = PyLong_FromLong(m.cmd_seq);
        it[6] = PyLong_FromLong(m.flags);
        return new_message(&StatusType, it, 7);
    }
    case OML_MSG_PONG: {
        oml_pong m;
        if (oml_unpack_pong(f, &m) != OML_OK) break;
        it[0] = PyLong_FromLong(f->seq);
        it[1] = PyLong_FromUnsignedLong(m.token);
        it[2] = PyLong_FromUnsignedLong(m.t_ms);
        it[3] = PyLong_FromLong(m.version);
        it[4] = PyLong_FromLong(m.period_ms);
        it[5] = PyLong_FromLong(m.watchdog_ms);
        it[6] = PyLong_FromUnsignedLong(m.counts_per_rev);
        it[7] = PyLong_FromLong(m.rx_frames);
        it[8] = PyLong_FromLong(m.rx_crc_errors);
        it[9] = PyLong_FromLong(m.rx_framing_errors);
        it[10] = PyLong_FromLong(m.rx_lost);
        return new_message(&PongType, it, 11);
    }
    case OML_MSG_POSE: {
        oml_pose m;
        if (oml_unpack_pose(f, &m) != OML_OK) break;
        it[0] = PyLong_FromLong(f->seq);
        it[1] = Py_BuildValue("(ddd)", (double)m.pose[0], (double)m.pose[1], (double)m.pose[2]);
        it[2] = Py_BuildValue("(ddd)", (double)m.twist[0], (double)m.twist[1],
                              (double)m.twist[2]);
        it[3] = PyLong_FromLong(m.tick);
        return new_message(&PoseType, it, 4);
    }
    default:
        break;
    }
    PyErr_Format(PyExc_ValueError, "frame of type 0x%02X does not unpack", (unsigned)f->type);
    return NULL;
}

/* ---- encoders -------------------------------------------------------- */

static PyObject *link_encode_command(PyObject *self, PyObject *args, PyObject *kw)
{
    static char *kwlist[] = {"seq", "u", "status_seq", "flags", NULL};
    PyObject *oseq, *ou, *ostat = NULL, *oflags = NULL;
    uint16_t seq, status_seq = 0, flags = OML_CMD_ENABLE;
    oml_command m;
    oml_frame f;
    (void)self;
    if (!PyArg_ParseTupleAndKeywords(args, kw, "OO|OO", kwlist, &oseq, &ou, &ostat, &oflags))
        return NULL;
    if (get_u16(oseq, "seq", &seq) < 0 || get_volts(ou, "u", m.u_mV) < 0) return NULL;
    if (ostat && get_u16(ostat, "status_seq", &status_seq) < 0) return NULL;
    if (oflags && get_u16(oflags, "flags", &flags) < 0) return NULL;
    if (flags > 0xFFu || (flags & OML_CMD_RESERVED)) {
        PyErr_Format(PyExc_ValueError, "flags = %u: only CMD_ENABLE (1) is defined",
                     (unsigned)flags);
        return NULL;
    }
    m.status_seq = status_seq;
    m.flags = (uint8_t)flags;
    return frame_bytes(&f, oml_pack_command(&m, &f), seq);
}

static PyObject *link_encode_ping(PyObject *self, PyObject *args, PyObject *kw)
{
    static char *kwlist[] = {"seq", "token", NULL};
    PyObject *oseq, *otok;
    uint16_t seq;
    unsigned long long tok;
    oml_ping m;
    oml_frame f;
    (void)self;
    if (!PyArg_ParseTupleAndKeywords(args, kw, "OO", kwlist, &oseq, &otok)) return NULL;
    if (get_u16(oseq, "seq", &seq) < 0 || get_uint(otok, "token", 0xFFFFFFFFu, &tok) < 0)
        return NULL;
    m.token = (uint32_t)tok;
    return frame_bytes(&f, oml_pack_ping(&m, &f), seq);
}

static PyObject *link_encode_status(PyObject *self, PyObject *args, PyObject *kw)
{
    static char *kwlist[] = {"seq", "t_ms", "counts", "u", "cmd_seq", "flags", NULL};
    PyObject *oseq, *ot, *oc, *ou, *ocmd, *oflags;
    uint16_t seq, flags;
    oml_status m;
    oml_frame f;
    (void)self;
    if (!PyArg_ParseTupleAndKeywords(args, kw, "OOOOOO", kwlist, &oseq, &ot, &oc, &ou, &ocmd,
                                     &oflags))
        return NULL;
    if (get_u16(oseq, "seq", &seq) < 0 || get_wrap32(ot, "t_ms", &m.t_ms) < 0 ||
        get_counts(oc, m.counts) < 0 || get_volts(ou, "u", m.u_mV) < 0 ||
        get_u16(ocmd, "cmd_seq", &m.cmd_seq) < 0 || get_u16(oflags, "flags", &flags) < 0)
        return NULL;
    if (flags > 0xFFu || (flags & OML_ST_RESERVED)) {
        PyErr_Format(PyExc_ValueError, "flags = %u: reserved bits set (defined: 0x1F)",
                     (unsigned)flags);
        return NULL;
    }
    m.flags = (uint8_t)flags;
    return frame_bytes(&f, oml_pack_status(&m, &f), seq);
}

static PyObject *link_encode_pong(PyObject *self, PyObject *args, PyObject *kw)
{
    static char *kwlist[] = {"seq", "token", "t_ms", "period_ms", "watchdog_ms",
                             "counts_per_rev", "rx_frames", "rx_crc_errors",
                             "rx_framing_errors", "rx_lost", "version", NULL};
    PyObject *oseq, *otok, *ot, *oper, *owd, *ocpr;
    PyObject *orx = NULL, *ocrc = NULL, *ofrm = NULL, *olost = NULL, *over = NULL;
    uint16_t seq, version = OML_PROTOCOL_VERSION;
    unsigned long long tok, cpr, rx[4] = {0, 0, 0, 0};
    oml_pong m;
    oml_frame f;
    (void)self;
    if (!PyArg_ParseTupleAndKeywords(args, kw, "OOOOOO|OOOOO", kwlist, &oseq, &otok, &ot, &oper,
                                     &owd, &ocpr, &orx, &ocrc, &ofrm, &olost, &over))
        return NULL;
    if (get_u16(oseq, "seq", &seq) < 0 || get_uint(otok, "token", 0xFFFFFFFFu, &tok) < 0 ||
        get_wrap32(ot, "t_ms", &m.t_ms) < 0 || get_u16(oper, "period_ms", &m.period_ms) < 0 ||
        get_u16(owd, "watchdog_ms", &m.watchdog_ms) < 0 ||
        get_uint(ocpr, "counts_per_rev", 0xFFFFFFFFu, &cpr) < 0)
        return NULL;
    /* robot-side counters are sent mod 2^16 */
    if ((orx && get_uint(orx, "rx_frames", 0xFFFFFFFFu, &rx[0]) < 0) ||
        (ocrc && get_uint(ocrc, "rx_crc_errors", 0xFFFFFFFFu, &rx[1]) < 0) ||
        (ofrm && get_uint(ofrm, "rx_framing_errors", 0xFFFFFFFFu, &rx[2]) < 0) ||
        (olost && get_uint(olost, "rx_lost", 0xFFFFFFFFu, &rx[3]) < 0))
        return NULL;
    if (over && get_u16(over, "version", &version) < 0) return NULL;
    if (version > 0xFFu) {
        PyErr_Format(PyExc_ValueError, "version = %u: must be in 0..255", (unsigned)version);
        return NULL;
    }
    m.token = (uint32_t)tok;
    m.version = (uint8_t)version;
    m.counts_per_rev = (uint32_t)cpr;
    m.rx_frames = (uint16_t)(rx[0] & 0xFFFFu);
    m.rx_crc_errors = (uint16_t)(rx[1] & 0xFFFFu);
    m.rx_framing_errors = (uint16_t)(rx[2] & 0xFFFFu);
    m.rx_lost = (uint16_t)(rx[3] & 0xFFFFu);
    return frame_bytes(&f, oml_pack_pong(&m, &f), seq);
}

static PyObject *link_encode_pose(PyObject *self, PyObject *args, PyObject *kw)
{
    static char *kwlist[] = {"seq", "pose", "twist", "tick", NULL};
    PyObject *oseq, *op, *otw, *otick;
    uint16_t seq;
    unsigned long long tick;
    oml_pose m;
    oml_frame f;
    (void)self;
    if (!PyArg_ParseTupleAndKeywords(args, kw, "OOOO", kwlist, &oseq, &op, &otw, &otick))
        return NULL;
    if (get_u16(oseq, "seq", &seq) < 0 || get_floats(op, "pose", m.pose) < 0 ||
        get_floats(otw, "twist", m.twist) < 0 || get_uint(otick, "tick", 255u, &tick) < 0)
        return NULL;
    m.tick = (uint8_t)tick;
    return frame_bytes(&f, oml_pack_pose(&m, &f), seq);
}

/* ---- other functions ------------------------------------------------- */

static PyObject *link_crc16(PyObject *self, PyObject *args, PyObject *kw)
{
    static char *kwlist[] = {"data", "crc", NULL};
    Py_buffer view;
    PyObject *ocrc = NULL;
    uint16_t crc = OML_CRC_INIT;
    Py_ssize_t i;
    (void)self;
    if (!PyArg_ParseTupleAndKeywords(args, kw, "y*|O", kwlist, &view, &ocrc)) return NULL;
    if (ocrc && get_u16(ocrc, "crc", &crc) < 0) {
        PyBuffer_Release(&view);
        return NULL;
    }
    for (i = 0; i < view.len; ++i) crc = oml_crc16_accumulate(crc, ((const uint8_t *)view.buf)[i]);
    PyBuffer_Release(&view);
    return PyLong_FromLong(crc);
}

static int arg_type(PyObject *arg, int *type)
{
    long t = PyLong_AsLong(arg);
    if (t == -1 && PyErr_Occurred()) return -1;
    *type = (t < 0 || t > 255) ? -1 : (int)t;
    return 0;
}

static PyObject *link_crc_extra(PyObject *self, PyObject *arg)
{
    int t;
    (void)self;
    if (arg_type(arg, &t) < 0) return NULL;
    if (!oml_type_known(t)) {
        PyErr_Format(PyExc_ValueError, "type = %R: unknown message type", arg);
        return NULL;
    }
    return PyLong_FromLong(oml_crc_extra(t));
}

static PyObject *link_schema(PyObject *self, PyObject *arg)
{
    int t;
    (void)self;
    if (arg_type(arg, &t) < 0) return NULL;
    if (!oml_type_known(t)) {
        PyErr_Format(PyExc_ValueError, "type = %R: unknown message type", arg);
        return NULL;
    }
    return PyUnicode_FromString(oml_schema(t));
}

static PyObject *link_type_name(PyObject *self, PyObject *arg)
{
    int t;
    (void)self;
    if (arg_type(arg, &t) < 0) return NULL;
    return PyUnicode_FromString(oml_type_string(t));
}

static PyObject *link_volts_to_mV(PyObject *self, PyObject *arg)
{
    double v = PyFloat_AsDouble(arg);
    int16_t mv;
    (void)self;
    if (v == -1.0 && PyErr_Occurred()) return NULL;
    if (oml_volts_to_mV(v, &mv) != OML_OK) {
        PyErr_Format(PyExc_ValueError, "u = %R V: %s", arg,
                     isfinite(v) ? "outside +-32.767 V" : "not finite");
        return NULL;
    }
    return PyLong_FromLong(mv);
}

/* decode_frame(data32) -> message; ValueError saying why it is rejected. */
static PyObject *link_decode_frame(PyObject *self, PyObject *arg)
{
    Py_buffer view;
    oml_frame f;
    int err;
    (void)self;
    if (PyObject_GetBuffer(arg, &view, PyBUF_SIMPLE) < 0) return NULL;
    if (view.len != OML_FRAME_SIZE) {
        PyErr_Format(PyExc_ValueError, "frame: %zd bytes, expected %d", view.len, OML_FRAME_SIZE);
        PyBuffer_Release(&view);
        return NULL;
    }
    err = oml_frame_decode((const uint8_t *)view.buf, &f);
    PyBuffer_Release(&view);
    if (err == OML_OK) err = oml_frame_validate(&f);
    if (err != OML_OK) {
        PyErr_Format(PyExc_ValueError, "frame rejected: %s", oml_error_string(err));
        return NULL;
    }
    return message_from_frame(&f);
}

/* ---- Decoder --------------------------------------------------------- */

typedef struct {
    PyObject_HEAD
    oml_decoder dec;
    oml_counters at_frame; /* the counters when the last valid frame was delivered */
} DecoderObject;

static int Decoder_init(DecoderObject *self, PyObject *args, PyObject *kw)
{
    static char *kwlist[] = {NULL};
    if (!PyArg_ParseTupleAndKeywords(args, kw, "", kwlist)) return -1;
    oml_decoder_init(&self->dec);
    memset(&self->at_frame, 0, sizeof self->at_frame);
    return 0;
}

static PyObject *Decoder_feed(DecoderObject *self, PyObject *arg)
{
    Py_buffer view;
    PyObject *out;
    Py_ssize_t i;
    if (PyObject_GetBuffer(arg, &view, PyBUF_SIMPLE) < 0) return NULL;
    out = PyList_New(0);
    if (!out) goto done;
    for (i = 0; i < view.len; ++i) {
        oml_frame f;
        PyObject *msg;
        if (!oml_decoder_push(&self->dec, ((const uint8_t *)view.buf)[i], &f)) continue;
        self->at_frame = self->dec.count;
        msg = message_from_frame(&f);
        if (!msg || PyList_Append(out, msg) < 0) {
            Py_XDECREF(msg);
            Py_CLEAR(out);
            goto done;
        }
        Py_DECREF(msg);
    }
done:
    PyBuffer_Release(&view);
    return out;
}

static PyObject *Decoder_counters(DecoderObject *self, PyObject *args, PyObject *kw)
{
    static char *kwlist[] = {"at_last_frame", NULL};
    int at_last = 0;
    const oml_counters *c;
    if (!PyArg_ParseTupleAndKeywords(args, kw, "|p", kwlist, &at_last)) return NULL;
    c = at_last ? &self->at_frame : &self->dec.count;
    return Py_BuildValue("{sksksksksksksksk}", "frames", (unsigned long)c->frames, "crc_errors",
                         (unsigned long)c->crc_errors, "framing_errors",
                         (unsigned long)c->framing_errors, "bytes_discarded",
                         (unsigned long)c->bytes_discarded, "invalid", (unsigned long)c->invalid,
                         "seq_lost", (unsigned long)c->seq_lost, "seq_gaps",
                         (unsigned long)c->seq_gaps, "seq_backwards",
                         (unsigned long)c->seq_backwards);
}

/* Restart counting at the last valid frame: what was counted after it (a frame
 * being rejected when the read ended) is kept, so that the counters describe
 * exactly the frames after that one. */
static PyObject *Decoder_clear_counters(DecoderObject *self, PyObject *noargs)
{
    oml_counters *c = &self->dec.count;
    const oml_counters *a = &self->at_frame;
    (void)noargs;
    c->frames -= a->frames;
    c->crc_errors -= a->crc_errors;
    c->framing_errors -= a->framing_errors;
    c->bytes_discarded -= a->bytes_discarded;
    c->invalid -= a->invalid;
    c->seq_lost -= a->seq_lost;
    c->seq_gaps -= a->seq_gaps;
    c->seq_backwards -= a->seq_backwards;
    memset(&self->at_frame, 0, sizeof self->at_frame);
    Py_RETURN_NONE;
}

static PyObject *Decoder_reset(DecoderObject *self, PyObject *noargs)
{
    (void)noargs;
    oml_decoder_init(&self->dec);
    memset(&self->at_frame, 0, sizeof self->at_frame);
    Py_RETURN_NONE;
}

static PyObject *Decoder_get_pending(DecoderObject *self, void *closure)
{
    (void)closure;
    return PyLong_FromLong(self->dec.n);
}

static PyObject *Decoder_get_next_seq(DecoderObject *self, void *closure)
{
    (void)closure;
    if (!self->dec.have_seq) Py_RETURN_NONE;
    return PyLong_FromLong(self->dec.next_seq);
}

static PyMethodDef Decoder_methods[] = {
    {"feed", (PyCFunction)Decoder_feed, METH_O,
     "feed(data) -> list of messages completed by these bytes (any bytes-like object)."},
    {"counters", (PyCFunction)(void (*)(void))Decoder_counters, METH_VARARGS | METH_KEYWORDS,
     "counters(at_last_frame=False) -> dict: frames, crc_errors, framing_errors, "
     "bytes_discarded, invalid, seq_lost, seq_gaps, seq_backwards (see oml_counters).  "
     "at_last_frame: as they were when the last valid frame was delivered, so errors after "
     "it (a frame still being rejected) are left out."},
    {"clear_counters", (PyCFunction)Decoder_clear_counters, METH_NOARGS,
     "Restart the counters at the last valid frame (errors counted after it are kept, so "
     "the counters cover exactly the frames after it); keep the bytes held and the "
     "expected sequence number."},
    {"reset", (PyCFunction)Decoder_reset, METH_NOARGS, "Forget everything (a new link)."},
    {NULL, NULL, 0, NULL},
};

static PyGetSetDef Decoder_getset[] = {
    {"pending", (getter)Decoder_get_pending, NULL, "bytes held of an incomplete frame", NULL},
    {"next_seq", (getter)Decoder_get_next_seq, NULL,
     "sequence number expected next (None before the first frame)", NULL},
    {NULL, NULL, NULL, NULL, NULL},
};

static PyTypeObject DecoderType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "omnimpc._link.Decoder",
    .tp_basicsize = sizeof(DecoderObject),
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "Byte-stream decoder of the robot link (oml_decoder): resynchronises after "
              "garbage, delivers only valid frames, counts what it rejects.",
    .tp_methods = Decoder_methods,
    .tp_getset = Decoder_getset,
    .tp_init = (initproc)Decoder_init,
    .tp_new = PyType_GenericNew,
};

/* ---- module ---------------------------------------------------------- */

static PyMethodDef link_methods[] = {
    {"encode_command", (PyCFunction)(void (*)(void))link_encode_command,
     METH_VARARGS | METH_KEYWORDS,
     "encode_command(seq, u, status_seq=0, flags=CMD_ENABLE) -> 32 bytes; u: 3 voltages [V]."},
    {"encode_ping", (PyCFunction)(void (*)(void))link_encode_ping, METH_VARARGS | METH_KEYWORDS,
     "encode_ping(seq, token) -> 32 bytes; token: 0..2^32-1."},
    {"encode_status", (PyCFunction)(void (*)(void))link_encode_status,
     METH_VARARGS | METH_KEYWORDS,
     "encode_status(seq, t_ms, counts, u, cmd_seq, flags) -> 32 bytes; t_ms and counts are "
     "taken mod 2^32; u [V]."},
    {"encode_pong", (PyCFunction)(void (*)(void))link_encode_pong, METH_VARARGS | METH_KEYWORDS,
     "encode_pong(seq, token, t_ms, period_ms, watchdog_ms, counts_per_rev, rx_frames=0, "
     "rx_crc_errors=0, rx_framing_errors=0, rx_lost=0, version=PROTOCOL_VERSION) -> 32 bytes."},
    {"encode_pose", (PyCFunction)(void (*)(void))link_encode_pose, METH_VARARGS | METH_KEYWORDS,
     "encode_pose(seq, pose, twist, tick) -> 32 bytes; pose [m, m, rad], twist [m/s, m/s, "
     "rad/s] as float32."},
    {"decode_frame", link_decode_frame, METH_O,
     "decode_frame(data) -> message for exactly one 32-byte frame; ValueError if rejected."},
    {"crc16", (PyCFunction)(void (*)(void))link_crc16, METH_VARARGS | METH_KEYWORDS,
     "crc16(data, crc=0xFFFF) -> CRC-16/MCRF4XX of data, continuing from crc."},
    {"crc_extra", link_crc_extra, METH_O, "CRC_EXTRA byte of a message type."},
    {"schema", link_schema, METH_O, "Schema string a type's CRC_EXTRA is derived from."},
    {"type_name", link_type_name, METH_O, "Name of a message type ('UNKNOWN' if unknown)."},
    {"volts_to_mV", link_volts_to_mV, METH_O,
     "volts_to_mV(u) -> int: the wire value of a voltage (half away from zero)."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef link_module = {
    PyModuleDef_HEAD_INIT, "_link", "Robot-link framing and CRC (C core, omnimpc/link.h).", -1,
    link_methods, NULL, NULL, NULL, NULL,
};

static int add_type(PyObject *m, const char *name, PyTypeObject *type)
{
    Py_INCREF(type);
    if (PyModule_AddObject(m, name, (PyObject *)type) < 0) {
        Py_DECREF(type);
        return -1;
    }
    return 0;
}

PyMODINIT_FUNC PyInit__link(void)
{
    PyObject *m;
    if (PyType_Ready(&DecoderType) < 0) return NULL;
    if ((CommandType.tp_name == NULL && PyStructSequence_InitType2(&CommandType, &command_desc) < 0) ||
        (PingType.tp_name == NULL && PyStructSequence_InitType2(&PingType, &ping_desc) < 0) ||
        (StatusType.tp_name == NULL && PyStructSequence_InitType2(&StatusType, &status_desc) < 0) ||
        (PongType.tp_name == NULL && PyStructSequence_InitType2(&PongType, &pong_desc) < 0) ||
        (PoseType.tp_name == NULL && PyStructSequence_InitType2(&PoseType, &pose_desc) < 0))
        return NULL;
    m = PyModule_Create(&link_module);
    if (!m) return NULL;
    if (add_type(m, "Decoder", &DecoderType) < 0 || add_type(m, "Command", &CommandType) < 0 ||
        add_type(m, "Ping", &PingType) < 0 || add_type(m, "Status", &StatusType) < 0 ||
        add_type(m, "Pong", &PongType) < 0 || add_type(m, "Pose", &PoseType) < 0) {
        Py_DECREF(m);
        return NULL;
    }
    PyModule_AddIntConstant(m, "PROTOCOL_VERSION", OML_PROTOCOL_VERSION);
    PyModule_AddIntConstant(m, "FRAME_SIZE", OML_FRAME_SIZE);
    PyModule_AddIntConstant(m, "PAYLOAD_SIZE", OML_PAYLOAD_SIZE);
    PyModule_AddIntConstant(m, "STX0", OML_STX0);
    PyModule_AddIntConstant(m, "STX1", OML_STX1);
    PyModule_AddIntConstant(m, "MSG_COMMAND", OML_MSG_COMMAND);
    PyModule_AddIntConstant(m, "MSG_PING", OML_MSG_PING);
    PyModule_AddIntConstant(m, "MSG_STATUS", OML_MSG_STATUS);
    PyModule_AddIntConstant(m, "MSG_PONG", OML_MSG_PONG);
    PyModule_AddIntConstant(m, "MSG_POSE", OML_MSG_POSE);
    PyModule_AddIntConstant(m, "CMD_ENABLE", OML_CMD_ENABLE);
    PyModule_AddIntConstant(m, "ST_ENABLED", OML_ST_ENABLED);
    PyModule_AddIntConstant(m, "ST_WATCHDOG", OML_ST_WATCHDOG);
    PyModule_AddIntConstant(m, "ST_STALE", OML_ST_STALE);
    PyModule_AddIntConstant(m, "ST_SATURATED", OML_ST_SATURATED);
    PyModule_AddIntConstant(m, "ST_EMULATED", OML_ST_EMULATED);
    return m;
}
