/* Argument parsing and validation for quadgen._kernels: see args.h. */
#include "args.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

int qg_value_error(const char *fmt, ...)
{
    char buf[512];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    PyErr_SetString(PyExc_ValueError, buf);
    return -1;
}

int qg_parse(const qg_signature *sig, PyObject *const *args, Py_ssize_t nargsf, PyObject *kwnames,
             PyObject **out)
{
    Py_ssize_t nargs = PyVectorcall_NARGS(nargsf);
    int i;
    for (i = 0; i < sig->nargs; i++) out[i] = NULL;
    if (nargs > sig->npos) {
        PyErr_Format(PyExc_TypeError, "%s() takes %d positional arguments but %zd were given",
                     sig->fname, sig->npos, nargs);
        return -1;
    }
    for (i = 0; i < nargs; i++) out[i] = args[i];
    if (kwnames != NULL) {
        Py_ssize_t nkw = PyTuple_GET_SIZE(kwnames), k;
        for (k = 0; k < nkw; k++) {
            PyObject *key = PyTuple_GET_ITEM(kwnames, k);
            const char *kname = PyUnicode_AsUTF8(key);
            int found = -1;
            if (kname == NULL) return -1;
            for (i = 0; i < sig->nargs; i++) {
                if (strcmp(kname, sig->names[i]) == 0) { found = i; break; }
            }
            if (found < 0) {
                PyErr_Format(PyExc_TypeError, "%s() got an unexpected keyword argument '%s'",
                             sig->fname, kname);
                return -1;
            }
            if (out[found] != NULL) {
                PyErr_Format(PyExc_TypeError, "%s() got multiple values for argument '%s'",
                             sig->fname, kname);
                return -1;
            }
            out[found] = args[nargs + k];
        }
    }
    for (i = 0; i < sig->nrequired; i++) {
        if (out[i] == NULL) {
            PyErr_Format(PyExc_TypeError, "%s() missing required argument '%s'", sig->fname,
                         sig->names[i]);
            return -1;
        }
    }
    return 0;
}

static void format_shape(char *buf, size_t len, int ndim, const npy_intp *shape)
{
    size_t used = (size_t)snprintf(buf, len, "(");
    int i;
    for (i = 0; i < ndim && used < len; i++)
        used += (size_t)snprintf(buf + used, len - used, i ? ", %ld" : "%ld", (long)shape[i]);
    if (used < len) snprintf(buf + used, len - used, ndim == 1 ? ",)" : ")");
}

static int check_array_type(const char *fname, const char *argname, PyObject *obj)
{
    if (!PyArray_Check(obj)) {
        PyErr_Format(PyExc_TypeError,
                     "%s(): argument '%s' must be a numpy.ndarray of float64, got %.80s", fname,
                     argname, Py_TYPE(obj)->tp_name);
        return -1;
    }
    if (PyArray_TYPE((PyArrayObject *)obj) != NPY_DOUBLE) {
        PyObject *descr = PyObject_Str((PyObject *)PyArray_DESCR((PyArrayObject *)obj));
        PyErr_Format(PyExc_TypeError, "%s(): argument '%s' must have dtype float64, got %U", fname,
                     argname, descr ? descr : Py_None);
        Py_XDECREF(descr);
        return -1;
    }
    if (!PyArray_ISNOTSWAPPED((PyArrayObject *)obj)) {
        /* a '>f8' array on a little-endian machine is NPY_DOUBLE too: its bytes would be misread */
        PyErr_Format(PyExc_TypeError,
                     "%s(): argument '%s' must have dtype float64 in native byte order (use "
                     "numpy.ascontiguousarray(a, dtype=float))",
                     fname, argname);
        return -1;
    }
    if (!PyArray_IS_C_CONTIGUOUS((PyArrayObject *)obj)) {
        PyErr_Format(PyExc_ValueError,
                     "%s(): argument '%s' must be C-contiguous (use numpy.ascontiguousarray)",
                     fname, argname);
        return -1;
    }
    if (!PyArray_ISALIGNED((PyArrayObject *)obj)) {
        PyErr_Format(PyExc_ValueError, "%s(): argument '%s' must be an aligned array (use a copy)",
                     fname, argname);
        return -1;
    }
    return 0;
}

static int check_finite(const char *fname, const char *argname, const double *d, npy_intp n)
{
    npy_intp i;
    for (i = 0; i < n; i++) {
        if (!isfinite(d[i])) {
            PyErr_Format(PyExc_ValueError, "%s(): argument '%s' contains a non-finite value (%s)",
                         fname, argname, isnan(d[i]) ? "nan" : "inf");
            return -1;
        }
    }
    return 0;
}

static int check_shape(const char *fname, const char *argname, PyObject *obj, int ndim,
                       const npy_intp *shape)
{
    PyArrayObject *a;
    int i, ok;
    if (check_array_type(fname, argname, obj) < 0) return -1;
    a = (PyArrayObject *)obj;
    ok = PyArray_NDIM(a) == ndim;
    for (i = 0; ok && i < ndim; i++) ok = PyArray_DIM(a, i) == shape[i];
    if (!ok) {
        char want[64], got[64];
        format_shape(want, sizeof want, ndim, shape);
        format_shape(got, sizeof got, PyArray_NDIM(a), PyArray_DIMS(a));
        PyErr_Format(PyExc_ValueError, "%s(): argument '%s' must have shape %s, got %s", fname,
                     argname, want, got);
        return -1;
    }
    return 0;
}

int qg_array(const char *fname, const char *argname, PyObject *obj, int ndim, const npy_intp *shape,
             const double **data)
{
    if (check_shape(fname, argname, obj, ndim, shape) < 0) return -1;
    *data = (const double *)PyArray_DATA((PyArrayObject *)obj);
    return check_finite(fname, argname, *data, PyArray_SIZE((PyArrayObject *)obj));
}

int qg_output(const char *fname, const char *argname, PyObject *obj, npy_intp n, double **data)
{
    if (check_shape(fname, argname, obj, 1, &n) < 0) return -1;
    if (!PyArray_ISWRITEABLE((PyArrayObject *)obj)) {
        PyErr_Format(PyExc_ValueError, "%s(): argument '%s' must be writeable", fname, argname);
        return -1;
    }
    *data = (double *)PyArray_DATA((PyArrayObject *)obj);
    return 0;
}

int qg_vector(const char *fname, const char *argname, PyObject *obj, npy_intp n, const double **data)
{
    return qg_array(fname, argname, obj, 1, &n, data);
}

int qg_matrix3(const char *fname, const char *argname, PyObject *obj, double *out)
{
    static const npy_intp shape[2] = {3, 3};
    const double *d;
    if (qg_array(fname, argname, obj, 2, shape, &d) < 0) return -1;
    memcpy(out, d, 9 * sizeof(double));
    return 0;
}

double qg_orthonormality_error(const double *R)
{
    double worst = 0.0;
    int i, j, k;
    for (i = 0; i < 3; i++) {
        for (j = 0; j < 3; j++) {
            double dot = 0.0;
            for (k = 0; k < 3; k++) dot += R[3 * k + i] * R[3 * k + j];
            dot = fabs(dot - (i == j ? 1.0 : 0.0));
            if (!(dot <= worst)) worst = dot; /* NaN propagates */
        }
    }
    return worst;
}

int qg_rotation(const char *fname, const char *argname, PyObject *obj, double *out)
{
    double det, err;
    if (qg_matrix3(fname, argname, obj, out) < 0) return -1;
    err = qg_orthonormality_error(out);
    if (err > QG_SO3_TOL) {
        return qg_value_error("%s(): argument '%s' is not a rotation matrix: |R^T R - I| = %g > %g",
                              fname, argname, err, QG_SO3_TOL);
    }
    det = out[0] * (out[4] * out[8] - out[5] * out[7]) - out[1] * (out[3] * out[8] - out[5] * out[6]) +
          out[2] * (out[3] * out[7] - out[4] * out[6]);
    if (det <= 0.0) {
        PyErr_Format(PyExc_ValueError, "%s(): argument '%s' is a reflection (det R < 0), not in SO(3)",
                     fname, argname);
        return -1;
    }
    return 0;
}

int qg_spd(const char *fname, const char *argname, PyObject *obj, double *out)
{
    const double *d;
    double m1, m2, m3;
    if (check_array_type(fname, argname, obj) < 0) return -1;
    if (PyArray_NDIM((PyArrayObject *)obj) == 1) {
        static const npy_intp n3 = 3;
        if (qg_array(fname, argname, obj, 1, &n3, &d) < 0) return -1;
        memset(out, 0, 9 * sizeof(double));
        out[0] = d[0];
        out[4] = d[1];
        out[8] = d[2];
    } else {
        if (PyArray_NDIM((PyArrayObject *)obj) != 2) {
            PyErr_Format(PyExc_ValueError, "%s(): argument '%s' must have shape (3, 3) or (3,)", fname, argname);
            return -1;
        }
        if (qg_matrix3(fname, argname, obj, out) < 0) return -1;
    }
    if (fabs(out[1] - out[3]) > 1e-12 * fabs(out[0]) || fabs(out[2] - out[6]) > 1e-12 * fabs(out[0]) ||
        fabs(out[5] - out[7]) > 1e-12 * fabs(out[0])) {
        PyErr_Format(PyExc_ValueError, "%s(): argument '%s' must be symmetric", fname, argname);
        return -1;
    }
    m1 = out[0];
    m2 = out[0] * out[4] - out[1] * out[3];
    m3 = out[0] * (out[4] * out[8] - out[5] * out[7]) - out[1] * (out[3] * out[8] - out[5] * out[6]) +
         out[2] * (out[3] * out[7] - out[4] * out[6]);
    if (!(m1 > 0.0 && m2 > 0.0 && m3 > 0.0)) {
        PyErr_Format(PyExc_ValueError, "%s(): argument '%s' must be positive definite", fname, argname);
        return -1;
    }
    return 0;
}

int qg_scalar(const char *fname, const char *argname, PyObject *obj, int positive, double *out)
{
    double v;
    if (PyFloat_CheckExact(obj)) {
        v = PyFloat_AS_DOUBLE(obj);
    } else {
        /* real numbers: Python int/float (not bool), numpy integer/floating scalars, 0-d numpy
           integer/floating arrays, other objects with __index__; never a sized array */
        int zero_d = PyArray_Check(obj) && PyArray_NDIM((PyArrayObject *)obj) == 0 &&
                     (PyArray_ISFLOAT((PyArrayObject *)obj) || PyArray_ISINTEGER((PyArrayObject *)obj));
        int ok = !PyBool_Check(obj) && !PyArray_IsScalar(obj, Bool) &&
                 (PyFloat_Check(obj) || PyLong_Check(obj) || PyArray_IsScalar(obj, Integer) ||
                  PyArray_IsScalar(obj, Floating) || zero_d || (PyIndex_Check(obj) && !PyArray_Check(obj)));
        if (!ok) {
            PyErr_Format(PyExc_TypeError, "%s(): argument '%s' must be a real number, got %.80s", fname,
                         argname, Py_TYPE(obj)->tp_name);
            return -1;
        }
        v = PyFloat_AsDouble(obj);
        if (v == -1.0 && PyErr_Occurred()) {
            /* e.g. an int beyond the float64 range: re-raise naming the argument */
            int overflow = PyErr_ExceptionMatches(PyExc_OverflowError);
            PyErr_Clear();
            PyErr_Format(overflow ? PyExc_ValueError : PyExc_TypeError,
                         "%s(): argument '%s' cannot be converted to a float64 (%s)", fname, argname,
                         overflow ? "out of range" : Py_TYPE(obj)->tp_name);
            return -1;
        }
    }
    if (!isfinite(v)) {
        PyErr_Format(PyExc_ValueError, "%s(): argument '%s' must be finite, got %R", fname, argname, obj);
        return -1;
    }
    if (positive && !(v > 0.0)) {
        PyErr_Format(PyExc_ValueError, "%s(): argument '%s' must be > 0, got %R", fname, argname, obj);
        return -1;
    }
    *out = v;
    return 0;
}

int qg_check_finite_output(const char *fname, const double *out, npy_intp n)
{
    npy_intp i;
    for (i = 0; i < n; i++) {
        if (!isfinite(out[i])) {
            PyErr_Format(PyExc_ValueError,
                         "%s(): result is not finite (inputs too large for float64, or a singular "
                         "configuration such as zero net thrust or thrust parallel to the yaw direction)",
                         fname);
            return -1;
        }
    }
    return 0;
}
