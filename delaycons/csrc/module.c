/* The Python face of delaycons._native: an empty module.

   The package's compiled kernels (armstep.c, logdet.c) are plain C functions that Python
   reaches through ctypes (delaycons/native.py); this module only lets the import system find
   and load the shared library. */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT,
    .m_name = "_native",
    .m_doc = "Compiled kernels of delaycons, reached through ctypes (delaycons.native).",
    .m_size = -1,
};

PyMODINIT_FUNC PyInit__native(void)
{
    return PyModule_Create(&module);
}
