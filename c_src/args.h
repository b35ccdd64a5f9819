/*
 * Argument parsing and validation for quadgen._kernels (hand-written, not generated).
 *
 * Every array argument must be a C-contiguous, aligned numpy.ndarray of native-byte-order float64
 * with an exact shape and finite entries; scalars are real Python or numpy numbers. Failures raise
 * TypeError (wrong type or dtype) or ValueError (shape, layout, non-finite value, physical domain)
 * naming the argument.
 */
#ifndef QUADGEN_ARGS_H
#define QUADGEN_ARGS_H

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#define NPY_NO_DEPRECATED_API NPY_1_7_API_VERSION
#define PY_ARRAY_UNIQUE_SYMBOL quadgen_ARRAY_API
#ifndef QG_MODULE_MAIN
#define NO_IMPORT_ARRAY
#endif
#include <numpy/arrayobject.h>

#define QG_MAX_ARGS 24

/* Keyword table of one entry point: npos positional-or-keyword names, then keyword-only. */
typedef struct {
    const char *fname;
    int npos;      /* positional-or-keyword parameters */
    int nargs;     /* total parameters */
    int nrequired; /* the first nrequired parameters are required; later ones default to NULL */
    const char *names[QG_MAX_ARGS];
} qg_signature;

/* Raise ValueError with a printf-formatted message (C values: %g, %ld, ...); returns -1. */
int qg_value_error(const char *fmt, ...);

/* Fill out[0..nargs) from a vectorcall (args, nargsf, kwnames); 0 on success, -1 with an error. */
int qg_parse(const qg_signature *sig, PyObject *const *args, Py_ssize_t nargsf, PyObject *kwnames,
             PyObject **out);

/* A float64 C-contiguous ndarray of exactly ndim dims with the given shape, finite entries. */
int qg_array(const char *fname, const char *argname, PyObject *obj, int ndim, const npy_intp *shape,
             const double **data);

/* A writeable output vector of shape (n,) (float64, C-contiguous); its values are not checked. */
int qg_output(const char *fname, const char *argname, PyObject *obj, npy_intp n, double **data);

/* A vector of length n (shape (n,)). */
int qg_vector(const char *fname, const char *argname, PyObject *obj, npy_intp n, const double **data);

/* A (3, 3) matrix copied row-major into out[9]. */
int qg_matrix3(const char *fname, const char *argname, PyObject *obj, double *out);

/* Tolerance on |R^T R - I| (entrywise) for a matrix to count as a rotation. */
#define QG_SO3_TOL 1e-6

/* max |R^T R - I| entrywise of a row-major 3x3 matrix (NaN if R has NaN). */
double qg_orthonormality_error(const double *R);

/* A rotation matrix: (3, 3), |R^T R - I| <= QG_SO3_TOL entrywise and det R > 0; copied row-major. */
int qg_rotation(const char *fname, const char *argname, PyObject *obj, double *out);

/* A (3, 3) symmetric positive definite matrix or its (3,) positive diagonal (J, K2), row-major. */
int qg_spd(const char *fname, const char *argname, PyObject *obj, double *out);

/* A finite Python number; positive != 0 demands > 0. */
int qg_scalar(const char *fname, const char *argname, PyObject *obj, int positive, double *out);

/* Raise ValueError if any of out[0..n) is not finite (a kernel hit a singular case). */
int qg_check_finite_output(const char *fname, const double *out, npy_intp n);

#endif
