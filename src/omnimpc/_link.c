/* CPython binding of the robot-link framing (omnimpc/link.h). Placeholder until link.c lands. */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

static struct PyModuleDef link_module = {
    PyModuleDef_HEAD_INIT, "_link", "Robot-link framing and CRC (C core).", -1,
    NULL, NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit__link(void)
{
    return PyModule_Create(&link_module);
}
