/* CPython binding of the C99 core (omnimpc/omnimpc.h).
 *
 * Controller wraps omc_controller: memory is obtained once in __init__;
 * step() is one call of omc_step() with the inputs read straight from any
 * float64 buffer (or a sequence), and returns a StepResult struct sequence.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <structmember.h>

#include <string.h>
#include <time.h>

#include "omnimpc/omnimpc.h"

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

/* Read exactly n doubles from obj into out (buffer of float64, or a sequence
 * of numbers, possibly nested one level).  Sets a ValueError naming `name`. */
static int read_doubles(PyObject *obj, double *out, Py_ssize_t n, const char *name)
{
    Py_buffer view;
    if (PyObject_CheckBuffer(obj) &&
        PyObject_GetBuffer(obj, &view, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) == 0) {
        int ok = view.itemsize == 8 && view.format && (strcmp(view.format, "d") == 0 ||
                                                       strcmp(view.format, "<d") == 0 ||
                                                       strcmp(view.format, "=d") == 0);
        if (ok && view.len == n * 8) {
            memcpy(out, view.buf, (size_t)n * sizeof(double));
            PyBuffer_Release(&view);
            return 0;
        }
        PyBuffer_Release(&view);
        if (ok) {
            PyErr_Format(PyExc_ValueError, "%s: expected %zd values, got %zd", name, n,
                         (Py_ssize_t)(view.len / 8));
            return -1;
        }
    }
    PyErr_Clear();
    {
        PyObject *seq = PySequence_Fast(obj, "");
        Py_ssize_t i, k = 0, len;
        if (!seq) {
            PyErr_Format(PyExc_TypeError, "%s: expected a sequence of %zd numbers", name, n);
            return -1;
        }
        len = PySequence_Fast_GET_SIZE(seq);
        for (i = 0; i < len; ++i) {
            PyObject *item = PySequence_Fast_GET_ITEM(seq, i);
            if (PyList_Check(item) || PyTuple_Check(item)) {
                Py_ssize_t jn = PySequence_Size(item), j;
                for (j = 0; j < jn; ++j) {
                    PyObject *e = PySequence_GetItem(item, j);
                    double v = e ? PyFloat_AsDouble(e) : -1.0;
                    Py_XDECREF(e);
                    if (PyErr_Occurred()) goto bad;
                    if (k < n) out[k] = v;
                    ++k;
                }
            } else {
                double v = PyFloat_AsDouble(item);
                if (PyErr_Occurred()) goto bad;
                if (k < n) out[k] = v;
                ++k;
            }
        }
        Py_DECREF(seq);
        if (k != n) {
            PyErr_Format(PyExc_ValueError, "%s: expected %zd values, got %zd", name, n, k);
            return -1;
        }
        return 0;
    bad:
        Py_DECREF(seq);
        PyErr_Clear();
        PyErr_Format(PyExc_TypeError, "%s: expected numbers", name);
        return -1;
    }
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

static PyTypeObject StepResultType;

static PyStructSequence_Field step_fields[] = {
    {"u", "applied voltages u(k) = u_c(k) + u_f(k) [V] (tuple of 3)"},
    {"u_c", "MPC part u_c(k) [V]"},
    {"u_f", "friction compensation u_f(k), eq. (16) [V]"},
    {"status", "omc_status: 0 solved, 1 max_iter, 2 infeasible, 3 numerical, 4 invalid_input"},
    {"iterations", "solver iterations"},
    {"fallback", "True if u is the fallback plan, not this step's solution"},
    {"solve_time", "wall time of the C step [s]"},
    {"sgn", "sign vector used for u_f"},
    {"prim_res", "primal residual of the QP solution"},
    {"dual_res", "dual residual of the QP solution"},
    {"gap", "complementarity of the QP solution"},
    {"d_hat", "offset-free: estimated input disturbance [V] (zeros without the observer)"},
    {NULL, NULL},
};

static PyStructSequence_Desc step_desc = {
    "omnimpc.StepResult",
    "Result of one MPC-COMP step (see omnimpc/mpc.h).  Field status is an int; "
    "omnimpc.mpc.Status gives its name.",
    step_fields,
    12,
};

static PyObject *triple(const double *a)
{
    return Py_BuildValue("(ddd)", a[0], a[1], a[2]);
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
    double *F = NULL, *M = NULL, *H = NULL, *G = NULL, *Pz = NULL, *Pp = NULL;
    double *S = NULL, *Ad = NULL, *Bd = NULL, *L = NULL;
    int err, nz, nb, nf, np, rc = -1;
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
        PyErr_Format(PyExc_ValueError, "horizons: hp = %d, hu = %d out of range", c.hp, c.hu);
        return -1;
    }
    PyMem_Free(self->mem);
    PyMem_Free(self->x);
    self->mem = PyMem_Malloc(size);
    self->x = PyMem_Malloc((size_t)(3 + 3 * c.hp + 3 * c.hu) * sizeof(double));
    if (!self->mem || !self->x) {
        PyErr_NoMemory();
        return -1;
    }
    self->xbar = self->x + 3;
    self->ubar = self->xbar + 3 * c.hp;
    err = omc_assign(&c, self->mem, size, &self->ctrl);
    if (err != OMC_OK) {
        PyErr_Format(PyExc_ValueError, "controller config rejected: %s", omc_error_string(err));
        return -1;
    }
    nz = omc_nz(self->ctrl);
    nb = omc_nb(self->ctrl);
    np = omc_np(self->ctrl);
    nf = nz - nb;
    if (read_array(oF, &F, 9, "F") < 0 || read_array(oM, &M, 9, "Mss") < 0 ||
        read_array(oH, &H, nb * nb, "Hr") < 0 || read_array(oG, &G, nb * np, "Gr") < 0 ||
        read_array(oPz, &Pz, nf * nb, "Pz") < 0 || read_array(oPp, &Pp, nf * np, "Pp") < 0 ||
        (oS != Py_None && read_array(oS, &S, 9, "S") < 0) ||
        (c.observer && (read_array(oAd, &Ad, 9, "Ad") < 0 || read_array(oBd, &Bd, 9, "Bd") < 0 ||
                        read_array(oL, &L, 18, "L") < 0)))
        goto done;
    data.F = F;
    data.Mss = M;
    data.Hr = H;
    data.Gr = G;
    data.Pz = Pz;
    data.Pp = Pp;
    data.S = S;
    data.Ad = Ad;
    data.Bd = Bd;
    data.L = L;
    err = omc_setup(self->ctrl, &data);
    if (err != OMC_OK) {
        PyErr_Format(PyExc_ValueError, "controller setup rejected: %s", omc_error_string(err));
        self->ctrl = NULL;
        goto done;
    }
    self->cfg = c;
    rc = 0;
done:
    PyMem_Free(F);
    PyMem_Free(M);
    PyMem_Free(H);
    PyMem_Free(G);
    PyMem_Free(Pz);
    PyMem_Free(Pp);
    PyMem_Free(S);
    PyMem_Free(Ad);
    PyMem_Free(Bd);
    PyMem_Free(L);
    return rc;
}

static int ready(ControllerObject *self)
{
    if (!self->ctrl) {
        PyErr_SetString(PyExc_RuntimeError, "Controller not set up");
        return 0;
    }
    return 1;
}

static int parse_step(ControllerObject *self, PyObject *const *args, Py_ssize_t nargs, int extra)
{
    if (nargs < 2 + extra || nargs > 3 + extra) {
        PyErr_SetString(PyExc_TypeError, "step(x, xbar[, ubar])");
        return -1;
    }
    if (read_doubles(args[0], self->x, 3, "x") < 0) return -1;
    if (read_doubles(args[1], self->xbar, 3 * self->cfg.hp, "xbar") < 0) return -1;
    if (nargs == 3 + extra && args[2 + extra] != Py_None) {
        if (self->cfg.ubar_mode != OMC_UBAR_GIVEN) {
            PyErr_SetString(PyExc_ValueError, "ubar given but the controller's ubar mode is "
                                              "not 'given'");
            return -1;
        }
        if (read_doubles(args[2 + extra], self->ubar, 3 * self->cfg.hu, "ubar") < 0) return -1;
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
    double t0, t1;
    PyObject *res;
    if (!ready(self) || parse_step(self, args, nargs, 0) < 0) return NULL;
    CLEAR_UPPER_STATE();
    t0 = now_s();
    omc_step(self->ctrl, self->x, self->xbar, self->ubar, &r);
    t1 = now_s();
    res = PyStructSequence_New(&StepResultType);
    if (!res) return NULL;
    PyStructSequence_SET_ITEM(res, 0, triple(r.u));
    PyStructSequence_SET_ITEM(res, 1, triple(r.u_c));
    PyStructSequence_SET_ITEM(res, 2, triple(r.u_f));
    PyStructSequence_SET_ITEM(res, 3, PyLong_FromLong(r.status));
    PyStructSequence_SET_ITEM(res, 4, PyLong_FromLong(r.iterations));
    PyStructSequence_SET_ITEM(res, 5, PyBool_FromLong(r.fallback));
    PyStructSequence_SET_ITEM(res, 6, PyFloat_FromDouble(t1 - t0));
    PyStructSequence_SET_ITEM(res, 7, triple(r.sgn));
    PyStructSequence_SET_ITEM(res, 8, PyFloat_FromDouble(r.prim_res));
    PyStructSequence_SET_ITEM(res, 9, PyFloat_FromDouble(r.dual_res));
    PyStructSequence_SET_ITEM(res, 10, PyFloat_FromDouble(r.gap));
    PyStructSequence_SET_ITEM(res, 11, triple(r.d_hat));
    if (PyErr_Occurred()) {
        Py_DECREF(res);
        return NULL;
    }
    return res;
}

/* step_into(out, x, xbar[, ubar]) -> status: u written into a writable float64 buffer
 * of 3 values; no objects are created (the fast path for loops and benchmarks). */
static PyObject *Controller_step_into(ControllerObject *self, PyObject *const *args,
                                      Py_ssize_t nargs)
{
    omc_result r;
    Py_buffer out;
    PyObject *shifted[3];
    Py_ssize_t i;
    if (!ready(self)) return NULL;
    if (nargs < 3) {
        PyErr_SetString(PyExc_TypeError, "step_into(out, x, xbar[, ubar])");
        return NULL;
    }
    for (i = 1; i < nargs && i < 4; ++i) shifted[i - 1] = args[i];
    if (parse_step(self, shifted, nargs - 1, 0) < 0) return NULL;
    if (PyObject_GetBuffer(args[0], &out, PyBUF_WRITABLE | PyBUF_C_CONTIGUOUS) < 0) return NULL;
    if (out.len != 3 * (Py_ssize_t)sizeof(double) || out.itemsize != 8) {
        PyBuffer_Release(&out);
        PyErr_SetString(PyExc_ValueError, "out: need a writable float64 buffer of 3 values");
        return NULL;
    }
    CLEAR_UPPER_STATE();
    omc_step(self->ctrl, self->x, self->xbar, self->ubar, &r);
    memcpy(out.buf, r.u, 3 * sizeof(double));
    PyBuffer_Release(&out);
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
     "step(x, xbar[, ubar]) -> StepResult: one MPC-COMP step (one C call)."},
    {"step_into", (PyCFunction)(void (*)(void))Controller_step_into, METH_FASTCALL,
     "step_into(out, x, xbar[, ubar]) -> status: write u into out (3 float64)."},
    {"reset", (PyCFunction)Controller_reset, METH_NOARGS, "Forget the stored plan."},
    {"plan", (PyCFunction)Controller_plan, METH_NOARGS,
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

/* solve_qp(H, g, lb, ub, method=0, max_iter=50, tol=1e-10, tau=0.995, polish=2)
 *   -> (z, y, status, iterations, prim_res, dual_res, gap) */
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
    return PyUnicode_FromString(omc_status_string((int)s));
}

static PyMethodDef core_methods[] = {
    {"version", core_version, METH_NOARGS, "Version string of the C core."},
    {"status_string", core_status_string, METH_O, "Name of an omc_status value."},
    {"solve_qp", (PyCFunction)(void (*)(void))core_solve_qp, METH_VARARGS | METH_KEYWORDS,
     "solve_qp(H, g, lb, ub, method=0, max_iter=50, tol=1e-10, tau=0.995, polish=2) -> "
     "(z, y, status, iterations, prim_res, dual_res, gap): the box QP solver of boxqp.h."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef core_module = {
    PyModuleDef_HEAD_INIT, "_core", "C99 core of omnimpc (solver, controller step).", -1,
    core_methods, NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit__core(void)
{
    PyObject *m;
    DETECT_AVX();
    if (PyType_Ready(&ControllerType) < 0) return NULL;
    if (StepResultType.tp_name == NULL &&
        PyStructSequence_InitType2(&StepResultType, &step_desc) < 0)
        return NULL;
    m = PyModule_Create(&core_module);
    if (!m) return NULL;
    Py_INCREF(&ControllerType);
    if (PyModule_AddObject(m, "Controller", (PyObject *)&ControllerType) < 0) return NULL;
    Py_INCREF(&StepResultType);
    if (PyModule_AddObject(m, "StepResult", (PyObject *)&StepResultType) < 0) return NULL;
    PyModule_AddIntConstant(m, "METHOD_IPM", OMQ_METHOD_IPM);
    PyModule_AddIntConstant(m, "METHOD_ACTIVE_SET", OMQ_METHOD_ACTIVE_SET);
    PyModule_AddIntConstant(m, "INPUT_LIMIT", (long)OMC_INPUT_LIMIT);
    return m;
}
