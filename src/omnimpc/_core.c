/* CPython binding of the C99 core (omnimpc/omnimpc.h). */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include "omnimpc/omnimpc.h"

static PyObject *core_version(PyObject *self, PyObject *args)
{
    (void)self;
    (void)args;
    return PyUnicode_FromString(omnimpc_version());
}

static PyMethodDef core_methods[] = {
    {"version", core_version, METH_NOARGS, "Version string of the C core."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef core_module = {
    PyModuleDef_HEAD_INIT, "_core", "C99 core of omnimpc (solver, controller step).", -1,
    core_methods, NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit__core(void)
{
    return PyModule_Create(&core_module);
}
