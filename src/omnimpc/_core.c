/* CPython binding of the C99 core (omnimpc/omnimpc.h).
 *
 * Controller wraps omc_controller: memory is obtained once in __init__;
 * step() is one call of omc_step() with the inputs read straight from any
 * float64 buffer (or a sequence), and returns a StepResult (a small C type
 * holding the omc_result).  The module also exports the enums, limits,
 * defaults and version of the headers, so Python repeats none of them.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <structmember.h>

#include <limits.h>
#include <string.h>
#include <time.h>

#include "omnimpc/omnimpc.h"

/* numpy's C API: the fast path reads a float64 array's data without a buffer export */
#define NPY_NO_DEPRECATED_API NPY_1_7_API_VERSION
#include <numpy/arrayobject.h>

/* ---- helpers -------------------------------------------------------- */

/* A library that runs AVX code and returns without VZEROUPPER (proxsuite 0.8's
 * AVX-512 build does) leaves the upper vector state dirty; every SSE
 * instruction of the step then pays a transition penalty (measured: 2.5x
 * slower) until some AVX code clears it.  The step clears it first. */
#if defined(__GNUC__) && (defined(__x86_64__) || defined(__i386__))
static int have_avx = 0;
#define CLEAR_UPPER_STATE()                               \
    do {                                                  \
        if (have_avx) __asm__ __volatile__("vzeroupper"); \
    } while (0)
#define DETECT_AVX() (have_avx = __builtin_cpu_supports("avx"))
#else
#define CLEAR_UPPER_STATE() ((void)0)
#define DETECT_AVX() ((void)0)
#endif

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* The array rule of the API is omnimpc.arrays.as_float64 (one converter for every
 * argument).  The binding reads the two cases that need no conversion itself, without
 * creating an object: a native-endian float64 ndarray in C order, and a list or tuple
 * (nested one level) of exact floats and ints.  Everything else goes through
 * as_float64, which converts other real dtypes, byte orders and layouts once and refuses
 * text, mappings, generators, complex, datetime and object data by name. */
static PyObject *as_float64 = NULL; /* omnimpc.arrays.as_float64, imported on first use */

static int fast_ndarray(PyObject *obj)
{
    PyArrayObject *a = (PyArrayObject *)obj;
    return PyArray_Check(obj) && PyArray_TYPE(a) == NPY_DOUBLE && PyArray_ISNOTSWAPPED(a) &&
           PyArray_IS_C_CONTIGUOUS(a);
}

static int count_error(const char *name, Py_ssize_t n, Py_ssize_t got)
{
    PyErr_Format(PyExc_ValueError, "%s: expected %zd values, got %zd", name, n, got);
    return -1;
}

/* 1: read; 0: not a plain list/tuple of floats and ints (nothing set); -1: error set. */
static int read_list(PyObject *obj, double *out, Py_ssize_t n, const char *name)
{
    Py_ssize_t i, j, k = 0, len = PySequence_Fast_GET_SIZE(obj);
    PyObject **items = PySequence_Fast_ITEMS(obj);
    for (i = 0; i < len; ++i) {
        PyObject *item = items[i];
        Py_ssize_t jn = 1;
        PyObject **inner = &items[i];
        if (PyList_CheckExact(item) || PyTuple_CheckExact(item)) {
            jn = PySequence_Fast_GET_SIZE(item);
            inner = PySequence_Fast_ITEMS(item);
        }
        for (j = 0; j < jn; ++j) {
            PyObject *e = inner[j];
            double v;
            if (PyFloat_CheckExact(e)) {
                v = PyFloat_AS_DOUBLE(e);
            } else if (PyLong_CheckExact(e)) { /* exact: a bool takes the rule of as_float64 */
                v = PyLong_AsDouble(e);
                if (v == -1.0 && PyErr_Occurred()) { /* beyond a double: as_float64 says */
                    PyErr_Clear();
                    return 0;
                }
            } else {
                return 0;
            }
            if (k < n) out[k] = v;
            ++k;
        }
    }
    if (k != n) return count_error(name, n, k);
    return 1;
}

/* Read exactly n doubles of obj into out; a TypeError or ValueError naming `name`. */
static int read_doubles(PyObject *obj, double *out, Py_ssize_t n, const char *name)
{
    PyObject *conv;
    if (fast_ndarray(obj)) {
        PyArrayObject *a = (PyArrayObject *)obj;
        if (PyArray_SIZE(a) != n) return count_error(name, n, PyArray_SIZE(a));
        memcpy(out, PyArray_DATA(a), (size_t)n * sizeof(double));
        return 0;
    }
    if (PyList_CheckExact(obj) || PyTuple_CheckExact(obj)) {
        int rc = read_list(obj, out, n, name);
        if (rc != 0) return rc < 0 ? -1 : 0;
    }
    if (!as_float64) {
        PyObject *m = PyImport_ImportModule("omnimpc.arrays");
        if (!m) return -1;
        as_float64 = PyObject_GetAttrString(m, "as_float64");
        Py_DECREF(m);
        if (!as_float64) return -1;
    }
    conv = PyObject_CallFunction(as_float64, "sO", name, obj);
    if (!conv) return -1;
    if (!fast_ndarray(conv)) { /* as_float64 returns one; anything else is a bug here */
        Py_DECREF(conv);
        PyErr_Format(PyExc_SystemError, "%s: as_float64 returned no float64 array", name);
        return -1;
    }
    if (PyArray_SIZE((PyArrayObject *)conv) != n) {
        Py_ssize_t got = PyArray_SIZE((PyArrayObject *)conv);
        Py_DECREF(conv);
        return count_error(name, n, got);
    }
    memcpy(out, PyArray_DATA((PyArrayObject *)conv), (size_t)n * sizeof(double));
    Py_DECREF(conv);
    return 0;
}

/* The output of step_into: 3 writable native float64 values in one block, as an ndarray
 * or any buffer of format 'd'.  The dtype (kind, size and byte order) is checked, not the
 * item size, so object, integer, complex, datetime and big-endian buffers are refused by
 * name; *view is filled (and must be released) only for a non-ndarray buffer. */
static double *out_buffer(PyObject *obj, Py_buffer *view, int *have_view)
{
    static const char rule[] = "out: need a writable, C-contiguous float64 array of 3 values "
                               "in native byte order (e.g. numpy.empty(3))";
    *have_view = 0;
    if (PyArray_Check(obj)) {
        PyArrayObject *a = (PyArrayObject *)obj;
        if (!fast_ndarray(obj)) {
            PyErr_Format(PyExc_TypeError, "%s; got dtype %R%s", rule, (PyObject *)PyArray_DESCR(a),
                         PyArray_IS_C_CONTIGUOUS(a) ? "" : " (not C-contiguous)");
            return NULL;
        }
        if (!PyArray_ISWRITEABLE(a)) {
            PyErr_Format(PyExc_TypeError, "%s; got a read-only array", rule);
            return NULL;
        }
        if (PyArray_SIZE(a) != 3) {
            PyErr_Format(PyExc_ValueError, "%s; got %zd values", rule,
                         (Py_ssize_t)PyArray_SIZE(a));
            return NULL;
        }
        return (double *)PyArray_DATA(a);
    }
    if (!PyObject_CheckBuffer(obj)) {
        PyErr_Format(PyExc_TypeError, "%s; got %.80s", rule, Py_TYPE(obj)->tp_name);
        return NULL;
    }
    if (PyObject_GetBuffer(obj, view, PyBUF_WRITABLE | PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0) {
        PyErr_Clear();
        PyErr_Format(PyExc_TypeError, "%s; got a read-only or non-contiguous %.80s", rule,
                     Py_TYPE(obj)->tp_name);
        return NULL;
    }
    *have_view = 1;
    /* struct syntax: 'd' and '@d', '=d' are native doubles; '<d' is native on this host
     * only when it is little-endian */
    if (view->itemsize != (Py_ssize_t)sizeof(double) || !view->format ||
        !(strcmp(view->format, "d") == 0 || strcmp(view->format, "@d") == 0 ||
          strcmp(view->format, "=d") == 0 ||
          (PY_LITTLE_ENDIAN && strcmp(view->format, "<d") == 0) ||
          (!PY_LITTLE_ENDIAN && strcmp(view->format, ">d") == 0))) {
        PyErr_Format(PyExc_TypeError, "%s; got a buffer of format '%.20s'", rule,
                     view->format ? view->format : "B");
        return NULL;
    }
    if (view->len != 3 * (Py_ssize_t)sizeof(double)) {
        PyErr_Format(PyExc_ValueError, "%s; got %zd values", rule,
                     view->len / (Py_ssize_t)sizeof(double));
        return NULL;
    }
    return (double *)view->buf;
}

/* A float64 C-contiguous buffer of exactly n values, for setup data. */
static int read_array(PyObject *obj, double **out, Py_ssize_t n, const char *name)
{
    if (obj == Py_None) {
        if (n == 0) {
            *out = NULL;
            return 0;
        }
        PyErr_Format(PyExc_ValueError, "%s: required (%zd values)", name, n);
        return -1;
    }
    *out = PyMem_Malloc((size_t)(n > 0 ? n : 1) * sizeof(double));
    if (!*out) {
        PyErr_NoMemory();
        return -1;
    }
    if (read_doubles(obj, *out, n, name) < 0) {
        PyMem_Free(*out);
        *out = NULL;
        return -1;
    }
    return 0;
}

/* ---- StepResult ----------------------------------------------------- */

/* A C-level result type holding the omc_result by value: creating it is one
 * small allocation and a copy (not GC-tracked: it holds no objects).  The
 * tuples u, u_c, u_f, sgn are built only when read.  (A PyStructSequence
 * with its eleven fields built up front cost more than the QP solve;
 * benchmarks/step_call.py compares step() with step_into().) */
typedef struct {
    PyObject_HEAD
    omc_result r;
    double solve_time;
} StepResultObject;

static PyTypeObject StepResultType;

static PyObject *triple(const double *a)
{
    PyObject *t = PyTuple_New(3);
    Py_ssize_t i;
    if (!t) return NULL;
    for (i = 0; i < 3; ++i) {
        PyObject *v = PyFloat_FromDouble(a[i]);
        if (!v) {
            Py_DECREF(t);
            return NULL;
        }
        PyTuple_SET_ITEM(t, i, v);
    }
    return t;
}

static PyObject *SR_u(PyObject *o, void *c)
{
    (void)c;
    return triple(((StepResultObject *)o)->r.u);
}
static PyObject *SR_u_c(PyObject *o, void *c)
{
    (void)c;
    return triple(((StepResultObject *)o)->r.u_c);
}
static PyObject *SR_u_f(PyObject *o, void *c)
{
    (void)c;
    return triple(((StepResultObject *)o)->r.u_f);
}
static PyObject *SR_sgn(PyObject *o, void *c)
{
    (void)c;
    return triple(((StepResultObject *)o)->r.sgn);
}
static PyObject *SR_d_hat(PyObject *o, void *c)
{
    (void)c;
    return triple(((StepResultObject *)o)->r.d_hat);
}
static PyObject *SR_fallback(PyObject *o, void *c)
{
    (void)c;
    return PyBool_FromLong(((StepResultObject *)o)->r.fallback);
}

static PyGetSetDef SR_getset[] = {
    {"u", SR_u, NULL, "applied voltages u(k) = u_c(k) + u_f(k) [V] (tuple of 3)", NULL},
    {"u_c", SR_u_c, NULL, "MPC part u_c(k) [V] (tuple of 3)", NULL},
    {"u_f", SR_u_f, NULL, "friction compensation u_f(k), eq. (16) [V] (tuple of 3)", NULL},
    {"sgn", SR_sgn, NULL, "sign vector used for u_f (tuple of 3)", NULL},
    {"d_hat", SR_d_hat, NULL,
     "offset-free: estimated input disturbance [V] (tuple of 3; zeros without the observer)",
     NULL},
    {"fallback", SR_fallback, NULL, "True if u is the fallback plan, not this step's solution",
     NULL},
    {NULL, NULL, NULL, NULL, NULL},
};

static PyMemberDef SR_members[] = {
    {"status", T_INT, offsetof(StepResultObject, r.status), READONLY,
     "omc_status (an int; omnimpc.mpc.Status names it)"},
    {"iterations", T_INT, offsetof(StepResultObject, r.iterations), READONLY,
     "solver iterations"},
    {"solve_time", T_DOUBLE, offsetof(StepResultObject, solve_time), READONLY,
     "wall time of the C step [s]"},
    {"prim_res", T_DOUBLE, offsetof(StepResultObject, r.prim_res), READONLY,
     "primal residual of the QP solution"},
    {"dual_res", T_DOUBLE, offsetof(StepResultObject, r.dual_res), READONLY,
     "dual residual of the QP solution"},
    {"gap", T_DOUBLE, offsetof(StepResultObject, r.gap), READONLY,
     "complementarity of the QP solution"},
    {NULL, 0, 0, 0, NULL},
};

/* The fields in the order of repr() and _asdict(). */
static const char *const SR_field_names[] = {"u",        "u_c",        "u_f",      "status",
                                             "iterations", "fallback", "solve_time", "sgn",
                                             "prim_res", "dual_res",   "gap",      "d_hat"};
#define SR_NFIELDS ((Py_ssize_t)(sizeof SR_field_names / sizeof SR_field_names[0]))

static PyObject *SR_asdict(PyObject *o, PyObject *noargs)
{
    PyObject *d = PyDict_New();
    Py_ssize_t i;
    (void)noargs;
    if (!d) return NULL;
    for (i = 0; i < SR_NFIELDS; ++i) {
        PyObject *v = PyObject_GetAttrString(o, SR_field_names[i]);
        if (!v || PyDict_SetItemString(d, SR_field_names[i], v) < 0) {
            Py_XDECREF(v);
            Py_DECREF(d);
            return NULL;
        }
        Py_DECREF(v);
    }
    return d;
}

static PyObject *SR_repr(PyObject *o)
{
    PyObject *d = SR_asdict(o, NULL), *parts = NULL, *sep = NULL, *body = NULL, *out = NULL;
    Py_ssize_t i;
    if (!d) return NULL;
    parts = PyList_New(0);
    if (!parts) goto done;
    for (i = 0; i < SR_NFIELDS; ++i) {
        PyObject *s = PyUnicode_FromFormat("%s=%R", SR_field_names[i],
                                           PyDict_GetItemString(d, SR_field_names[i]));
        if (!s || PyList_Append(parts, s) < 0) {
            Py_XDECREF(s);
            goto done;
        }
        Py_DECREF(s);
    }
    sep = PyUnicode_FromString(", ");
    if (!sep) goto done;
    body = PyUnicode_Join(sep, parts);
    if (body) out = PyUnicode_FromFormat("StepResult(%U)", body);
done:
    Py_XDECREF(body);
    Py_XDECREF(sep);
    Py_XDECREF(parts);
    Py_DECREF(d);
    return out;
}

static PyMethodDef SR_methods[] = {
    {"_asdict", SR_asdict, METH_NOARGS, "The fields as a dict (tuples for the vectors)."},
    {NULL, NULL, 0, NULL},
};

static PyTypeObject StepResultType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "omnimpc._core.StepResult",
    .tp_basicsize = sizeof(StepResultObject),
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "Result of one MPC-COMP step (omc_result of omnimpc/mpc.h), read-only.\n\n"
              "u, u_c, u_f, sgn are tuples of 3 floats [V]; status is an int\n"
              "(omnimpc.mpc.Status names it); iterations, fallback, solve_time [s],\n"
              "prim_res, dual_res, gap describe the solve.",
    .tp_repr = SR_repr,
    .tp_methods = SR_methods,
    .tp_members = SR_members,
    .tp_getset = SR_getset,
};

/* tp_new is NULL: results come only from Controller.step. */
static PyObject *new_result(const omc_result *r, double solve_time)
{
    StepResultObject *o = PyObject_New(StepResultObject, &StepResultType);
    if (!o) return NULL;
    o->r = *r;
    o->solve_time = solve_time;
    return (PyObject *)o;
}

/* ---- Controller ----------------------------------------------------- */

typedef struct {
    PyObject_HEAD
    void *mem;
    omc_controller *ctrl;
    omc_config cfg;
    double *x, *xbar, *ubar;
} ControllerObject;

static void Controller_dealloc(ControllerObject *self)
{
    PyMem_Free(self->mem);
    PyMem_Free(self->x);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

static void free_setup(double **arrays, int n)
{
    int i;
    for (i = 0; i < n; ++i) PyMem_Free(arrays[i]);
}

/* Everything is built in new memory first; the object's old controller is
 * replaced (and freed) only once the new one is set up, so a failed second
 * __init__ leaves the previous controller working instead of a dangling
 * pointer into freed memory. */
static int Controller_init(ControllerObject *self, PyObject *args, PyObject *kw)
{
    static char *kwlist[] = {"hp", "hu", "bound_all", "compensate", "sign_mode", "ubar_mode",
                             "sign_threshold", "u_max", "method", "max_iter", "tol", "tau",
                             "F", "Mss", "Hr", "Gr", "Pz", "Pp", "polish", "sign_on", "sign_off",
                             "sign_ref", "observer", "d_max", "S", "Ad", "Bd", "L", NULL};
    omc_config c;
    PyObject *thr, *oF, *oM, *oH, *oG, *oPz, *oPp;
    PyObject *oOn = Py_None, *oOff = Py_None, *oRef = Py_None, *oS = Py_None, *oAd = Py_None,
             *oBd = Py_None, *oL = Py_None;
    omc_data data;
    double *arr[10] = {NULL, NULL, NULL, NULL, NULL, NULL, NULL, NULL, NULL, NULL};
    void *mem = NULL;
    double *x = NULL;
    omc_controller *ctrl = NULL;
    int err, nz, nb, nf, np;
    size_t size;
    omc_default_config(&c);
    if (!PyArg_ParseTupleAndKeywords(args, kw, "iippiiOdiiddOOOOOO|iOOOpdOOOO", kwlist, &c.hp,
                                     &c.hu, &c.bound_all, &c.compensate, &c.sign_mode,
                                     &c.ubar_mode, &thr, &c.u_max, &c.qp.method, &c.qp.max_iter,
                                     &c.qp.tol, &c.qp.tau, &oF, &oM, &oH, &oG, &oPz, &oPp,
                                     &c.qp.polish, &oOn, &oOff, &oRef, &c.observer, &c.d_max,
                                     &oS, &oAd, &oBd, &oL))
        return -1;
    if (read_doubles(thr, c.sign_threshold, 3, "sign_threshold") < 0) return -1;
    if ((oOn != Py_None && read_doubles(oOn, c.sign_on, 3, "sign_on") < 0) ||
        (oOff != Py_None && read_doubles(oOff, c.sign_off, 3, "sign_off") < 0) ||
        (oRef != Py_None && read_doubles(oRef, c.sign_ref, 3, "sign_ref") < 0))
        return -1;
    size = omc_calculate_size(&c);
    if (size == 0) {
        PyErr_Format(PyExc_ValueError, "horizons: hp = %d, hu = %d: need 1 <= hu <= %d, "
                     "hu <= hp <= %d", c.hp, c.hu, OMC_HU_MAX, OMC_HP_MAX);
        return -1;
    }
    mem = PyMem_Malloc(size);
    x = PyMem_Calloc((size_t)(3 + 3 * c.hp + 3 * c.hu), sizeof(double));
    if (!mem || !x) {
        PyErr_NoMemory();
        goto fail;
    }
    err = omc_assign(&c, mem, size, &ctrl);
    if (err != OMC_OK) {
        PyErr_Format(PyExc_ValueError, "controller config rejected: %s", omc_error_string(err));
        goto fail;
    }
    nz = omc_nz(ctrl);
    nb = omc_nb(ctrl);
    np = omc_np(ctrl);
    nf = nz - nb;
    if (read_array(oF, &arr[0], 9, "F") < 0 || read_array(oM, &arr[1], 9, "Mss") < 0 ||
        read_array(oH, &arr[2], nb * nb, "Hr") < 0 ||
        read_array(oG, &arr[3], nb * np, "Gr") < 0 ||
        read_array(oPz, &arr[4], nf * nb, "Pz") < 0 ||
        read_array(oPp, &arr[5], nf * np, "Pp") < 0 ||
        (oS != Py_None && read_array(oS, &arr[6], 9, "S") < 0) ||
        (c.observer && (read_array(oAd, &arr[7], 9, "Ad") < 0 ||
                        read_array(oBd, &arr[8], 9, "Bd") < 0 ||
                        read_array(oL, &arr[9], 18, "L") < 0)))
        goto fail;
    data.F = arr[0];
    data.Mss = arr[1];
    data.Hr = arr[2];
    data.Gr = arr[3];
    data.Pz = arr[4];
    data.Pp = arr[5];
    data.S = arr[6];
    data.Ad = arr[7];
    data.Bd = arr[8];
    data.L = arr[9];
    err = omc_setup(ctrl, &data);
    if (err != OMC_OK) {
        PyErr_Format(PyExc_ValueError, "controller setup rejected: %s", omc_error_string(err));
        goto fail;
    }
    free_setup(arr, 10);
    PyMem_Free(self->mem);
    PyMem_Free(self->x);
    self->mem = mem;
    self->x = x;
    self->xbar = x + 3;
    self->ubar = self->xbar + 3 * c.hp;
    self->ctrl = ctrl;
    self->cfg = c;
    return 0;
fail:
    free_setup(arr, 10);
    PyMem_Free(mem);
    PyMem_Free(x);
    return -1;
}

static int ready(ControllerObject *self)
{
    if (!self->ctrl) {
        PyErr_SetString(PyExc_RuntimeError, "Controller not set up");
        return 0;
    }
    return 1;
}

/* The inputs of one step, read into the caller's own memory: reading may run
 * Python code (a __float__, a buffer export) that lets another thread in, so
 * nothing is written into the controller before the step itself, which then
 * runs without releasing the GIL; threads sharing a controller get their own
 * answers (the step is a unit). */
typedef struct {
    double x[3];
    double xbar[3 * OMC_HP_MAX];
    double ubar[3 * OMC_HU_MAX];
    const double *ubar_used;
} step_inputs;

static int parse_step(ControllerObject *self, PyObject *const *args, Py_ssize_t nargs,
                      step_inputs *in)
{
    if (nargs < 2 || nargs > 3) {
        PyErr_SetString(PyExc_TypeError, "step(x, xbar[, ubar])");
        return -1;
    }
    if (read_doubles(args[0], in->x, 3, "x") < 0) return -1;
    if (read_doubles(args[1], in->xbar, 3 * self->cfg.hp, "xbar") < 0) return -1;
    in->ubar_used = self->ubar; /* zeros: ubar is only read in the 'given' mode */
    if (nargs == 3 && args[2] != Py_None) {
        if (self->cfg.ubar_mode != OMC_UBAR_GIVEN) {
            PyErr_SetString(PyExc_ValueError, "ubar given but the controller's ubar mode is "
                                              "not 'given'");
            return -1;
        }
        if (read_doubles(args[2], in->ubar, 3 * self->cfg.hu, "ubar") < 0) return -1;
        in->ubar_used = in->ubar;
    } else if (self->cfg.ubar_mode == OMC_UBAR_GIVEN) {
        PyErr_SetString(PyExc_ValueError, "ubar required by the controller's ubar mode");
        return -1;
    }
    return 0;
}

static PyObject *Controller_step(ControllerObject *self, PyObject *const *args,
                                 Py_ssize_t nargs)
{
    omc_result r;
    step_inputs in;
    double t0, t1;
    if (!ready(self) || parse_step(self, args, nargs, &in) < 0) return NULL;
    CLEAR_UPPER_STATE();
    t0 = now_s();
    omc_step(self->ctrl, in.x, in.xbar, in.ubar_used, &r);
    t1 = now_s();
    return new_result(&r, t1 - t0);
}

/* step_into(out, x, xbar[, ubar]) -> status: u written into a writable float64 buffer
 * of 3 values; no objects are created (the fast path for loops and benchmarks). */
static PyObject *Controller_step_into(ControllerObject *self, PyObject *const *args,
                                      Py_ssize_t nargs)
{
    omc_result r;
    step_inputs in;
    Py_buffer view;
    int have_view;
    double *u;
    PyObject *shifted[3];
    Py_ssize_t i;
    if (!ready(self)) return NULL;
    if (nargs < 3) {
        PyErr_SetString(PyExc_TypeError, "step_into(out, x, xbar[, ubar])");
        return NULL;
    }
    for (i = 1; i < nargs && i < 4; ++i) shifted[i - 1] = args[i];
    if (nargs > 4) {
        PyErr_SetString(PyExc_TypeError, "step_into(out, x, xbar[, ubar])");
        return NULL;
    }
    if (parse_step(self, shifted, nargs - 1, &in) < 0) return NULL;
    u = out_buffer(args[0], &view, &have_view);
    if (!u) {
        if (have_view) PyBuffer_Release(&view);
        return NULL;
    }
    CLEAR_UPPER_STATE();
    omc_step(self->ctrl, in.x, in.xbar, in.ubar_used, &r);
    memcpy(u, r.u, 3 * sizeof(double));
    if (have_view) PyBuffer_Release(&view);
    return PyLong_FromLong(r.status);
}

static PyObject *Controller_reset(ControllerObject *self, PyObject *noargs)
{
    (void)noargs;
    if (!ready(self)) return NULL;
    omc_reset(self->ctrl);
    Py_RETURN_NONE;
}

static PyObject *Controller_plan(ControllerObject *self, PyObject *noargs)
{
    const double *p;
    int i, nz;
    PyObject *out;
    (void)noargs;
    if (!ready(self)) return NULL;
    p = omc_plan(self->ctrl);
    nz = omc_nz(self->ctrl);
    out = PyTuple_New(nz);
    if (!out) return NULL;
    for (i = 0; i < nz; ++i) PyTuple_SET_ITEM(out, i, PyFloat_FromDouble(p[i]));
    return out;
}

static PyMethodDef Controller_methods[] = {
    {"step", (PyCFunction)(void (*)(void))Controller_step, METH_FASTCALL,
     "step($self, x, xbar, ubar=None, /)\n--\n\n"
     "One MPC-COMP step (omc_step): returns a StepResult."},
    {"step_into", (PyCFunction)(void (*)(void))Controller_step_into, METH_FASTCALL,
     "step_into($self, out, x, xbar, ubar=None, /)\n--\n\n"
     "One step writing u into out (writable float64 buffer of 3); returns the status."},
    {"reset", (PyCFunction)Controller_reset, METH_NOARGS,
     "reset($self, /)\n--\n\nForget the stored plan."},
    {"plan", (PyCFunction)Controller_plan, METH_NOARGS,
     "plan($self, /)\n--\n\n"
     "Input plan u(k..k+hu-1) of the last solved step (flat tuple) [V]."},
    {NULL, NULL, 0, NULL},
};

static PyTypeObject ControllerType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "omnimpc._core.Controller",
    .tp_basicsize = sizeof(ControllerObject),
    .tp_dealloc = (destructor)Controller_dealloc,
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "C controller (omc_controller); build it with omnimpc.mpc.MPCComp.",
    .tp_methods = Controller_methods,
    .tp_init = (initproc)Controller_init,
    .tp_new = PyType_GenericNew,
};

/* ---- QP solver, for tests and benchmarks ---------------------------- */

/* solve_qp(H, g, lb, ub, method, max_iter, tol, tau, polish) with the defaults of
 * omq_default_settings -> (z, y, status, iterations, prim_res, dual_res, gap) */
static PyObject *core_solve_qp(PyObject *self, PyObject *args, PyObject *kw)
{
    static char *kwlist[] = {"H", "g", "lb", "ub", "method", "max_iter", "tol", "tau", "polish",
                             NULL};
    PyObject *oH, *og, *ol, *ou, *res = NULL, *z = NULL, *y = NULL;
    omq_settings s;
    omq_info info;
    Py_ssize_t n;
    int i, err;
    double *buf = NULL;
    void *mem = NULL;
    omq_solver *qp;
    (void)self;
    omq_default_settings(&s);
    if (!PyArg_ParseTupleAndKeywords(args, kw, "OOOO|iiddi", kwlist, &oH, &og, &ol, &ou,
                                     &s.method, &s.max_iter, &s.tol, &s.tau, &s.polish))
        return NULL;
    n = PySequence_Size(og);
    if (n < 1 || n > OMQ_NMAX) {
        PyErr_Format(PyExc_ValueError, "g: length %zd out of range 1..%d", n, OMQ_NMAX);
        return NULL;
    }
    buf = PyMem_Malloc((size_t)(n * n + 5 * n) * sizeof(double));
    mem = PyMem_Malloc(omq_calculate_size((int)n));
    if (!buf || !mem) {
        PyErr_NoMemory();
        goto done;
    }
    if (read_doubles(oH, buf, n * n, "H") < 0 || read_doubles(og, buf + n * n, n, "g") < 0 ||
        read_doubles(ol, buf + n * n + n, n, "lb") < 0 ||
        read_doubles(ou, buf + n * n + 2 * n, n, "ub") < 0)
        goto done;
    err = omq_assign((int)n, mem, omq_calculate_size((int)n), &qp);
    if (err == OMQ_OK) err = omq_setup(qp, buf, &s);
    if (err != OMQ_OK) {
        PyErr_Format(PyExc_ValueError, "QP setup rejected: %s", omq_error_string(err));
        goto done;
    }
    omq_solve(qp, buf + n * n, buf + n * n + n, buf + n * n + 2 * n, buf + n * n + 3 * n,
              buf + n * n + 4 * n, &info);
    z = PyTuple_New(n);
    y = PyTuple_New(n);
    if (!z || !y) goto done;
    for (i = 0; i < (int)n; ++i) {
        PyTuple_SET_ITEM(z, i, PyFloat_FromDouble(buf[n * n + 3 * n + i]));
        PyTuple_SET_ITEM(y, i, PyFloat_FromDouble(buf[n * n + 4 * n + i]));
    }
    res = Py_BuildValue("(OOiiddd)", z, y, info.status, info.iterations, info.prim_res,
                        info.dual_res, info.gap);
done:
    Py_XDECREF(z);
    Py_XDECREF(y);
    PyMem_Free(buf);
    PyMem_Free(mem);
    return res;
}

static PyObject *core_version(PyObject *self, PyObject *noargs)
{
    (void)self;
    (void)noargs;
    return PyUnicode_FromString(omnimpc_version());
}

static PyObject *core_status_string(PyObject *self, PyObject *arg)
{
    long s = PyLong_AsLong(arg);
    (void)self;
    if (s == -1 && PyErr_Occurred()) return NULL;
    if (s < INT_MIN || s > INT_MAX) return PyUnicode_FromString(omc_status_string(-1));
    return PyUnicode_FromString(omc_status_string((int)s));
}

static PyMethodDef core_methods[] = {
    {"version", core_version, METH_NOARGS, "Version string of the C core (OMNIMPC_VERSION)."},
    {"status_string", core_status_string, METH_O, "Name of an omc_status value."},
    {"solve_qp", (PyCFunction)(void (*)(void))core_solve_qp, METH_VARARGS | METH_KEYWORDS,
     "solve_qp(H, g, lb, ub, method, max_iter, tol, tau, polish) -> "
     "(z, y, status, iterations, prim_res, dual_res, gap): the box QP solver of boxqp.h; "
     "settings default to omq_default_settings (DEFAULTS)."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef core_module = {
    PyModuleDef_HEAD_INIT, "_core",
    "C99 core of omnimpc (solver, controller step).\n\n"
    "Besides Controller, StepResult and solve_qp it exports what the headers\n"
    "define, so Python repeats none of it:\n\n"
    "ENUMS      {C enum type: {C name: value}} (omc_status, omq_status, ...)\n"
    "CONSTANTS  {C macro: value} (limits and defaults of mpc.h, boxqp.h)\n"
    "STATUS     {name: code} of omc_status (omnimpc.mpc.Status is built from it)\n"
    "VERSION    OMNIMPC_VERSION; also module constants such as DEFAULT_TOL.",
    -1, core_methods, NULL, NULL, NULL, NULL,
};

/* ---- exports of the headers ----------------------------------------- */

typedef struct {
    const char *name;
    long value;
} enum_entry;

#define E(x) {#x, (long)(x)}
static const enum_entry omc_status_entries[] = {
    E(OMC_STATUS_SOLVED), E(OMC_STATUS_MAX_ITER), E(OMC_STATUS_INFEASIBLE),
    E(OMC_STATUS_NUMERICAL), E(OMC_STATUS_INVALID_INPUT), {NULL, 0}};
static const enum_entry omc_error_entries[] = {
    E(OMC_OK), E(OMC_ERR_DIMENSION), E(OMC_ERR_MEMORY), E(OMC_ERR_DATA), E(OMC_ERR_SOLVER),
    E(OMC_ERR_NULL), {NULL, 0}};
static const enum_entry omc_sign_entries[] = {E(OMC_SIGN_ZERO), E(OMC_SIGN_REFERENCE),
                                              E(OMC_SIGN_ROBUST), {NULL, 0}};
static const enum_entry omc_ubar_entries[] = {E(OMC_UBAR_ZERO), E(OMC_UBAR_STEADY),
                                              E(OMC_UBAR_GIVEN), {NULL, 0}};
static const enum_entry omq_status_entries[] = {
    E(OMQ_SOLVED), E(OMQ_MAX_ITER), E(OMQ_INFEASIBLE), E(OMQ_NUMERICAL), E(OMQ_INVALID_INPUT),
    {NULL, 0}};
static const enum_entry omq_error_entries[] = {
    E(OMQ_OK), E(OMQ_ERR_DIMENSION), E(OMQ_ERR_MEMORY), E(OMQ_ERR_SETTINGS), E(OMQ_ERR_NOT_PD),
    E(OMQ_ERR_NULL), {NULL, 0}};
static const enum_entry omq_method_entries[] = {E(OMQ_METHOD_IPM), E(OMQ_METHOD_ACTIVE_SET),
                                                {NULL, 0}};
static const enum_entry int_constants[] = {
    E(OMNIMPC_VERSION_MAJOR), E(OMNIMPC_VERSION_MINOR), E(OMNIMPC_VERSION_PATCH),
    E(OMQ_NMAX), E(OMQ_DEFAULT_MAX_ITER), E(OMQ_MAX_ITER_LIMIT), E(OMQ_DEFAULT_WARM_START),
    E(OMQ_DEFAULT_POLISH), E(OMC_HU_MAX), E(OMC_HP_MAX), E(OMC_DEFAULT_HP), E(OMC_DEFAULT_HU),
    {NULL, 0}};
#undef E

typedef struct {
    const char *name;
    double value;
} real_entry;

#define R(x) {#x, (double)(x)}
static const real_entry real_constants[] = {
    R(OMQ_DEFAULT_TOL), R(OMQ_DEFAULT_TAU), R(OMC_INPUT_LIMIT), R(OMC_DEFAULT_U_MAX),
    R(OMC_DEFAULT_SIGN_THRESHOLD_V), R(OMC_DEFAULT_SIGN_THRESHOLD_VN),
    R(OMC_DEFAULT_SIGN_THRESHOLD_W), {NULL, 0.0}};
#undef R

/* d[key] = value, stealing the reference to value. */
static int set_item(PyObject *d, const char *key, PyObject *value)
{
    int rc;
    if (!value) return -1;
    rc = PyDict_SetItemString(d, key, value);
    Py_DECREF(value);
    return rc;
}

/* {C name: value}, and, if short is given, {name without prefix: value}. */
static PyObject *enum_dict(const enum_entry *e, size_t prefix, PyObject *shortnames)
{
    PyObject *d = PyDict_New();
    if (!d) return NULL;
    for (; e->name; ++e) {
        if (set_item(d, e->name, PyLong_FromLong(e->value)) < 0 ||
            (shortnames && set_item(shortnames, e->name + prefix, PyLong_FromLong(e->value)) < 0)) {
            Py_DECREF(d);
            return NULL;
        }
    }
    return d;
}

/* m.name = value, stealing the reference to value. */
static int add_object(PyObject *m, const char *name, PyObject *value)
{
    if (!value) return -1;
    if (PyModule_AddObject(m, name, value) < 0) {
        Py_DECREF(value);
        return -1;
    }
    return 0;
}

static int add_exports(PyObject *m)
{
    PyObject *enums = NULL, *consts = NULL, *status = NULL;
    const enum_entry *e;
    const real_entry *r;
    int rc = -1;
    enums = PyDict_New();
    consts = PyDict_New();
    status = PyDict_New();
    if (!enums || !consts || !status) goto done;
    if (set_item(enums, "omc_status", enum_dict(omc_status_entries, strlen("OMC_STATUS_"),
                                                status)) < 0 ||
        set_item(enums, "omc_error", enum_dict(omc_error_entries, 0, NULL)) < 0 ||
        set_item(enums, "omc_sign_mode", enum_dict(omc_sign_entries, 0, NULL)) < 0 ||
        set_item(enums, "omc_ubar_mode", enum_dict(omc_ubar_entries, 0, NULL)) < 0 ||
        set_item(enums, "omq_status", enum_dict(omq_status_entries, 0, NULL)) < 0 ||
        set_item(enums, "omq_error", enum_dict(omq_error_entries, 0, NULL)) < 0 ||
        set_item(enums, "omq_method", enum_dict(omq_method_entries, 0, NULL)) < 0)
        goto done;
    for (e = int_constants; e->name; ++e)
        if (set_item(consts, e->name, PyLong_FromLong(e->value)) < 0) goto done;
    for (r = real_constants; r->name; ++r)
        if (set_item(consts, r->name, PyFloat_FromDouble(r->value)) < 0) goto done;
    if (set_item(consts, "OMNIMPC_VERSION", PyUnicode_FromString(OMNIMPC_VERSION)) < 0) goto done;
    /* the names Python code uses */
    if (PyModule_AddStringConstant(m, "VERSION", OMNIMPC_VERSION) < 0 ||
        PyModule_AddStringConstant(m, "__version__", OMNIMPC_VERSION) < 0 ||
        PyModule_AddIntConstant(m, "METHOD_IPM", OMQ_METHOD_IPM) < 0 ||
        PyModule_AddIntConstant(m, "METHOD_ACTIVE_SET", OMQ_METHOD_ACTIVE_SET) < 0 ||
        PyModule_AddIntConstant(m, "HP_MAX", OMC_HP_MAX) < 0 ||
        PyModule_AddIntConstant(m, "HU_MAX", OMC_HU_MAX) < 0 ||
        PyModule_AddIntConstant(m, "NMAX", OMQ_NMAX) < 0 ||
        PyModule_AddIntConstant(m, "DEFAULT_HP", OMC_DEFAULT_HP) < 0 ||
        PyModule_AddIntConstant(m, "DEFAULT_HU", OMC_DEFAULT_HU) < 0 ||
        PyModule_AddIntConstant(m, "DEFAULT_MAX_ITER", OMQ_DEFAULT_MAX_ITER) < 0 ||
        PyModule_AddIntConstant(m, "MAX_ITER_LIMIT", OMQ_MAX_ITER_LIMIT) < 0 ||
        PyModule_AddIntConstant(m, "DEFAULT_POLISH", OMQ_DEFAULT_POLISH) < 0 ||
        add_object(m, "DEFAULT_TOL", PyFloat_FromDouble(OMQ_DEFAULT_TOL)) < 0 ||
        add_object(m, "DEFAULT_TAU", PyFloat_FromDouble(OMQ_DEFAULT_TAU)) < 0 ||
        add_object(m, "DEFAULT_U_MAX", PyFloat_FromDouble(OMC_DEFAULT_U_MAX)) < 0 ||
        add_object(m, "INPUT_LIMIT", PyFloat_FromDouble(OMC_INPUT_LIMIT)) < 0 ||
        add_object(m, "DEFAULT_SIGN_THRESHOLD",
                   Py_BuildValue("(ddd)", OMC_DEFAULT_SIGN_THRESHOLD_V,
                                 OMC_DEFAULT_SIGN_THRESHOLD_VN, OMC_DEFAULT_SIGN_THRESHOLD_W)) < 0)
        goto done;
    if (PyModule_AddObject(m, "ENUMS", enums) < 0) goto done;
    enums = NULL;
    if (PyModule_AddObject(m, "CONSTANTS", consts) < 0) goto done;
    consts = NULL;
    if (PyModule_AddObject(m, "STATUS", status) < 0) goto done;
    status = NULL;
    rc = 0;
done:
    Py_XDECREF(enums);
    Py_XDECREF(consts);
    Py_XDECREF(status);
    return rc;
}

PyMODINIT_FUNC PyInit__core(void)
{
    PyObject *m;
    DETECT_AVX();
    import_array();
    if (PyType_Ready(&ControllerType) < 0 || PyType_Ready(&StepResultType) < 0) return NULL;
    m = PyModule_Create(&core_module);
    if (!m) return NULL;
    Py_INCREF(&ControllerType);
    if (PyModule_AddObject(m, "Controller", (PyObject *)&ControllerType) < 0) {
        Py_DECREF(&ControllerType);
        goto fail;
    }
    Py_INCREF(&StepResultType);
    if (PyModule_AddObject(m, "StepResult", (PyObject *)&StepResultType) < 0) {
        Py_DECREF(&StepResultType);
        goto fail;
    }
    if (add_exports(m) < 0) goto fail;
    return m;
fail:
    Py_DECREF(m);
    return NULL;
}
