/*
 * quadgen._kernels: CPython entry points over the CasADi-generated kernels in generated/.
 *
 * Hand-written. Each entry validates its arguments (args.h), packs them into the flat buffers
 * of the generated calling convention (R row-major, X = [x, v, R, Omega]) and evaluates the
 * kernel into freshly allocated outputs; nothing else is allocated per call. The batched CBF
 * entry evaluates N obstacles in one C loop.
 */
#define QG_MODULE_MAIN
#include "args.h"

#include <math.h>
#include <string.h>

#include "quadgen_kernels.h"

/* ---- generated-kernel evaluation ------------------------------------------------------- */

typedef int (*qg_kernel)(const casadi_real **arg, casadi_real **res, casadi_int *iw, casadi_real *w,
                         int mem);

#define QG_MAX(a, b) ((a) > (b) ? (a) : (b))
#define QG_SZ_W                                                                                      \
    QG_MAX(QG_MAX(QG_MAX(quadgen_cbf_terms_SZ_W, quadgen_position_clf_SZ_W),                        \
                  QG_MAX(quadgen_attitude_clf_eq15_SZ_W, quadgen_attitude_clf_eq3_SZ_W)),            \
           QG_MAX(QG_MAX(quadgen_attitude_command_SZ_W, quadgen_dynamics_rhs_SZ_W),                  \
                  QG_MAX(quadgen_rk4_step_SZ_W,                                                      \
                         QG_MAX(quadgen_position_cbf_SZ_W, quadgen_speed_cbf_SZ_W))))
#define QG_SZ_IW                                                                                     \
    QG_MAX(QG_MAX(QG_MAX(quadgen_cbf_terms_SZ_IW, quadgen_position_clf_SZ_IW),                      \
                  QG_MAX(quadgen_attitude_clf_eq15_SZ_IW, quadgen_attitude_clf_eq3_SZ_IW)),          \
           QG_MAX(QG_MAX(quadgen_attitude_command_SZ_IW, quadgen_dynamics_rhs_SZ_IW),                \
                  QG_MAX(quadgen_rk4_step_SZ_IW,                                                     \
                         QG_MAX(quadgen_position_cbf_SZ_IW, quadgen_speed_cbf_SZ_IW))))

/* Work memory shared by all kernels; calls hold the GIL, so one buffer suffices. */
static casadi_real qg_w[QG_SZ_W + 1];
static casadi_int qg_iw[QG_SZ_IW + 1];

static int qg_eval(const char *fname, qg_kernel k, const double **arg, double **res)
{
    if (k(arg, res, qg_iw, qg_w, 0) != 0) {
        PyErr_Format(PyExc_RuntimeError, "%s(): generated kernel reported an error", fname);
        return -1;
    }
    return 0;
}

/* ---- result types (named tuples built in C) --------------------------------------------- */

static PyTypeObject CbfTermsType, PositionClfType, AttitudeClfType, AttitudeCommandType, PositionCbfType,
    SpeedCbfType;

static PyStructSequence_Field cbf_fields[] = {
    {"s", "r . R e3"},
    {"g_hat", "augmented safety function, eq. (6)"},
    {"g_hat_dot", "its time derivative along eq. (5)"},
    {"h", "h_hat = gamma g_hat + g_hat_dot, eq. (10)"},
    {"Gamma1", "coefficient of F in h_hat_dot, eq. (12)"},
    {"Gamma2", "coefficient of M in h_hat_dot (3,), eq. (12)"},
    {"Gamma3", "drift part of h_hat_dot, eq. (12)"},
    {NULL, NULL}};
static PyStructSequence_Desc cbf_desc = {"quadgen.CbfTerms", "Augmented CBF terms (paper eqs. 6, 10, 12).",
                                         cbf_fields, 7};

static PyStructSequence_Field pos_fields[] = {
    {"V", "V_x of eq. (14)"}, {"LfV", "drift part of V_x'"}, {"LgV", "coefficient of f in V_x' (3,)"},
    {NULL, NULL}};
static PyStructSequence_Desc pos_desc = {"quadgen.PositionClf", "Position CLF (paper eq. 14).", pos_fields, 3};

static PyStructSequence_Field att_fields[] = {
    {"V", "attitude CLF value"},
    {"LfV", "drift part of V'"},
    {"LgV", "coefficient of M in V' (3,)"},
    {"e_R", "attitude error (3,)"},
    {"e_Omega", "angular velocity error (3,)"},
    {NULL, NULL}};
static PyStructSequence_Desc att_desc = {"quadgen.AttitudeClf", "Geometric attitude CLF (eq. 15 or eq. 3).",
                                         att_fields, 5};

static PyStructSequence_Field cmd_fields[] = {
    {"F_c", "commanded thrust |f* + m g e3|"}, {"R_c", "commanded attitude (3, 3)"}, {NULL, NULL}};
static PyStructSequence_Desc cmd_desc = {"quadgen.AttitudeCommand", "Thrust and attitude command (§5).",
                                         cmd_fields, 2};

static PyStructSequence_Field pcbf_fields[] = {
    {"h", "h0 = |x - x_o|^2 - beta_p b"},
    {"h_dot", "its time derivative"},
    {"A", "coefficient of the virtual force f in psi2 = A . f + c"},
    {"c", "drift part of psi2 (exponential CBF row A . f + c >= 0)"},
    {NULL, NULL}};
static PyStructSequence_Desc pcbf_desc = {"quadgen.PositionCbf",
                                          "Position-level exponential CBF of the virtual system m v' = f.",
                                          pcbf_fields, 4};

static PyStructSequence_Field vcbf_fields[] = {
    {"h", "h_v = v_max^2 - |v|^2"}, {"A", "coefficient of f in h_v' (3,)"}, {"c", "alpha h_v"}, {NULL, NULL}};
static PyStructSequence_Desc vcbf_desc = {"quadgen.SpeedCbf", "Speed barrier of the virtual system m v' = f.",
                                          vcbf_fields, 3};

/* New float64 array of shape dims; its data pointer in *data. */
static PyObject *new_array(int ndim, npy_intp d0, npy_intp d1, double **data)
{
    npy_intp dims[2] = {d0, d1};
    PyObject *a = PyArray_SimpleNew(ndim, dims, NPY_DOUBLE);
    if (a != NULL) *data = (double *)PyArray_DATA((PyArrayObject *)a);
    return a;
}

/* Fill a struct sequence from n objects (steals them); NULL on any missing item. */
static PyObject *pack(PyTypeObject *type, PyObject **items, int n)
{
    PyObject *r;
    int i;
    for (i = 0; i < n; i++) {
        if (items[i] == NULL) {
            for (i = 0; i < n; i++) Py_XDECREF(items[i]);
            return NULL;
        }
    }
    r = PyStructSequence_New(type);
    if (r == NULL) {
        for (i = 0; i < n; i++) Py_DECREF(items[i]);
        return NULL;
    }
    for (i = 0; i < n; i++) PyStructSequence_SET_ITEM(r, i, items[i]);
    return r;
}

/* x, v, R, Omega -> X[18]; R checked to be in SO(3). */
static int parse_state(const char *fname, PyObject **o, double *X)
{
    const double *x, *v, *W;
    if (qg_vector(fname, "x", o[0], 3, &x) < 0 || qg_vector(fname, "v", o[1], 3, &v) < 0 ||
        qg_rotation(fname, "R", o[2], X + 6) < 0 || qg_vector(fname, "Omega", o[3], 3, &W) < 0)
        return -1;
    memcpy(X, x, 3 * sizeof(double));
    memcpy(X + 3, v, 3 * sizeof(double));
    memcpy(X + 15, W, 3 * sizeof(double));
    return 0;
}

/* m, J, g, beta, gamma -> the shared CBF parameters. */
typedef struct {
    double m, J[9], g, beta, gamma;
} cbf_params;

static int parse_cbf_params(const char *fname, PyObject **o, cbf_params *p)
{
    if (qg_scalar(fname, "m", o[0], 1, &p->m) < 0 || qg_spd(fname, "J", o[1], p->J) < 0 ||
        qg_scalar(fname, "g", o[2], 0, &p->g) < 0 || qg_scalar(fname, "beta", o[3], 0, &p->beta) < 0 ||
        qg_scalar(fname, "gamma", o[4], 0, &p->gamma) < 0)
        return -1;
    return 0;
}

static int check_radius_squared(const char *fname, const char *argname, double b)
{
    if (!(b > 0.0)) {
        return qg_value_error("%s(): %s = radius^2 must be > 0, got %g", fname, argname, b);
    }
    return 0;
}

/* An (N, 12) obstacle array [xo, vo, ao, b, bdot, bddot] with every b = radius^2 > 0. */
static int parse_obstacles(const char *fn, PyObject *obj, const double **obs, npy_intp *n)
{
    npy_intp i, shape[2] = {0, 12};
    if (PyArray_Check(obj) && PyArray_NDIM((PyArrayObject *)obj) == 2)
        shape[0] = PyArray_DIM((PyArrayObject *)obj, 0); /* otherwise qg_array reports the shape */
    if (qg_array(fn, "obstacles", obj, 2, shape, obs) < 0) return -1;
    for (i = 0; i < shape[0]; i++) {
        if (!((*obs)[12 * i + 9] > 0.0))
            return qg_value_error("%s(): obstacles[%ld, 9] = radius^2 must be > 0, got %g", fn, (long)i,
                                  (*obs)[12 * i + 9]);
    }
    *n = shape[0];
    return 0;
}

/* ---- cbf_terms --------------------------------------------------------------------------- */

static const qg_signature sig_cbf = {
    "cbf_terms", 10, 18, 18,
    {"x", "v", "R", "Omega", "xo", "vo", "ao", "b", "bdot", "bddot", "m", "J", "g", "beta", "gamma", "a1",
     "a2", "a3"}};

static PyObject *py_cbf_terms(PyObject *self, PyObject *const *args, Py_ssize_t nargsf, PyObject *kw)
{
    const char *fn = sig_cbf.fname;
    PyObject *o[18], *items[7];
    double X[18], obst[12], sig[3], sc[6], *G2;
    const double *xo, *vo, *ao;
    cbf_params p;
    int i;
    (void)self;
    if (qg_parse(&sig_cbf, args, nargsf, kw, o) < 0 || parse_state(fn, o, X) < 0 ||
        qg_vector(fn, "xo", o[4], 3, &xo) < 0 || qg_vector(fn, "vo", o[5], 3, &vo) < 0 ||
        qg_vector(fn, "ao", o[6], 3, &ao) < 0 || qg_scalar(fn, "b", o[7], 0, &obst[9]) < 0 ||
        qg_scalar(fn, "bdot", o[8], 0, &obst[10]) < 0 || qg_scalar(fn, "bddot", o[9], 0, &obst[11]) < 0 ||
        check_radius_squared(fn, "b", obst[9]) < 0 || parse_cbf_params(fn, o + 10, &p) < 0 ||
        qg_scalar(fn, "a1", o[15], 0, &sig[0]) < 0 || qg_scalar(fn, "a2", o[16], 0, &sig[1]) < 0 ||
        qg_scalar(fn, "a3", o[17], 0, &sig[2]) < 0)
        return NULL;
    memcpy(obst, xo, 3 * sizeof(double));
    memcpy(obst + 3, vo, 3 * sizeof(double));
    memcpy(obst + 6, ao, 3 * sizeof(double));
    items[5] = new_array(1, 3, 0, &G2);
    if (items[5] == NULL) return NULL;
    {
        const double *arg[8] = {X, obst, sig, &p.m, p.J, &p.g, &p.beta, &p.gamma};
        double *res[7] = {&sc[0], &sc[1], &sc[2], &sc[3], &sc[4], G2, &sc[5]};
        if (qg_eval(fn, quadgen_cbf_terms, arg, res) < 0 || qg_check_finite_output(fn, sc, 6) < 0 ||
            qg_check_finite_output(fn, G2, 3) < 0) {
            Py_DECREF(items[5]);
            return NULL;
        }
    }
    for (i = 0; i < 5; i++) items[i] = PyFloat_FromDouble(sc[i]);
    items[6] = PyFloat_FromDouble(sc[5]);
    return pack(&CbfTermsType, items, 7);
}

/* ---- cbf_terms_batch --------------------------------------------------------------------- */

static const qg_signature sig_batch = {
    "cbf_terms_batch", 6, 11, 11,
    {"x", "v", "R", "Omega", "obstacles", "sigma", "m", "J", "g", "beta", "gamma"}};

static PyObject *py_cbf_terms_batch(PyObject *self, PyObject *const *args, Py_ssize_t nargsf,
                                    PyObject *kw)
{
    const char *fn = sig_batch.fname;
    PyObject *o[11], *items[7];
    double X[18], *out[7];
    const double *obs, *sig;
    cbf_params p;
    npy_intp n, i, shape[2];
    int k;
    (void)self;
    if (qg_parse(&sig_batch, args, nargsf, kw, o) < 0 || parse_state(fn, o, X) < 0 ||
        parse_obstacles(fn, o[4], &obs, &n) < 0)
        return NULL;
    shape[0] = n;
    shape[1] = 3;
    if (qg_array(fn, "sigma", o[5], 2, shape, &sig) < 0 || parse_cbf_params(fn, o + 6, &p) < 0) return NULL;
    for (k = 0; k < 7; k++) items[k] = new_array(k == 5 ? 2 : 1, n, 3, &out[k]);
    if ((items[0] = pack(&CbfTermsType, items, 7)) == NULL) return NULL;
    {
        const double *arg[8] = {X, NULL, NULL, &p.m, p.J, &p.g, &p.beta, &p.gamma};
        double *res[7];
        for (i = 0; i < n; i++) {
            arg[1] = obs + 12 * i;
            arg[2] = sig + 3 * i;
            for (k = 0; k < 7; k++) res[k] = out[k] + (k == 5 ? 3 * i : i);
            if (qg_eval(fn, quadgen_cbf_terms, arg, res) < 0) break;
        }
    }
    for (k = 0; k < 7 && !PyErr_Occurred(); k++) qg_check_finite_output(fn, out[k], k == 5 ? 3 * n : n);
    if (PyErr_Occurred()) {
        Py_DECREF(items[0]);
        return NULL;
    }
    return items[0];
}

/* ---- position_cbf_batch ------------------------------------------------------------------ */

static const qg_signature sig_pcbf = {
    "position_cbf_batch", 3, 7, 7, {"x", "v", "obstacles", "m", "beta", "alpha1", "alpha2"}};

static PyObject *py_position_cbf_batch(PyObject *self, PyObject *const *args, Py_ssize_t nargsf,
                                       PyObject *kw)
{
    const char *fn = sig_pcbf.fname;
    PyObject *o[7], *items[4];
    double m, beta, a1, a2, *out[4];
    const double *x, *v, *obs;
    npy_intp n, i;
    int k;
    (void)self;
    if (qg_parse(&sig_pcbf, args, nargsf, kw, o) < 0 || qg_vector(fn, "x", o[0], 3, &x) < 0 ||
        qg_vector(fn, "v", o[1], 3, &v) < 0)
        return NULL;
    if (parse_obstacles(fn, o[2], &obs, &n) < 0) return NULL;
    if (qg_scalar(fn, "m", o[3], 1, &m) < 0 || qg_scalar(fn, "beta", o[4], 1, &beta) < 0 ||
        qg_scalar(fn, "alpha1", o[5], 0, &a1) < 0 || qg_scalar(fn, "alpha2", o[6], 0, &a2) < 0)
        return NULL;
    for (k = 0; k < 4; k++) items[k] = new_array(k == 2 ? 2 : 1, n, 3, &out[k]);
    if ((items[0] = pack(&PositionCbfType, items, 4)) == NULL) return NULL;
    {
        const double *arg[7] = {x, v, NULL, &m, &beta, &a1, &a2};
        double *res[4];
        for (i = 0; i < n; i++) {
            arg[2] = obs + 12 * i;
            for (k = 0; k < 4; k++) res[k] = out[k] + (k == 2 ? 3 * i : i);
            if (qg_eval(fn, quadgen_position_cbf, arg, res) < 0) break;
        }
    }
    for (k = 0; k < 4 && !PyErr_Occurred(); k++) qg_check_finite_output(fn, out[k], k == 2 ? 3 * n : n);
    if (PyErr_Occurred()) {
        Py_DECREF(items[0]);
        return NULL;
    }
    return items[0];
}

/* ---- speed_cbf --------------------------------------------------------------------------- */

static const qg_signature sig_vcbf = {"speed_cbf", 1, 4, 4, {"v", "m", "v_max", "alpha"}};

static PyObject *py_speed_cbf(PyObject *self, PyObject *const *args, Py_ssize_t nargsf, PyObject *kw)
{
    const char *fn = sig_vcbf.fname;
    PyObject *o[4], *items[3];
    const double *v;
    double m, vmax, alpha, h, c, *A;
    (void)self;
    if (qg_parse(&sig_vcbf, args, nargsf, kw, o) < 0 || qg_vector(fn, "v", o[0], 3, &v) < 0 ||
        qg_scalar(fn, "m", o[1], 1, &m) < 0 || qg_scalar(fn, "v_max", o[2], 1, &vmax) < 0 ||
        qg_scalar(fn, "alpha", o[3], 0, &alpha) < 0)
        return NULL;
    if ((items[1] = new_array(1, 3, 0, &A)) == NULL) return NULL;
    {
        const double *arg[4] = {v, &m, &vmax, &alpha};
        double *res[3] = {&h, A, &c};
        if (qg_eval(fn, quadgen_speed_cbf, arg, res) < 0 || qg_check_finite_output(fn, &h, 1) < 0 ||
            qg_check_finite_output(fn, A, 3) < 0 || qg_check_finite_output(fn, &c, 1) < 0) {
            Py_DECREF(items[1]);
            return NULL;
        }
    }
    items[0] = PyFloat_FromDouble(h);
    items[2] = PyFloat_FromDouble(c);
    return pack(&SpeedCbfType, items, 3);
}

/* ---- project_halfspaces (hand-written solver, not a generated formula) --------------------- */

/* min 1/2 (f - f0)^T Q (f - f0)  s.t.  A f + c >= 0, f in R^3, Q^-1 given. Exact by enumeration:
 * for active sets S of 1, 2, 3 rows (in that order) solve (A_S Q^-1 A_S^T) lam = -(A_S f0 + c_S);
 * the first S with lam >= 0 whose point f = f0 + Q^-1 A_S^T lam satisfies every row is a KKT point,
 * hence the unique optimum (strictly convex cost). A KKT point with at most 3 linearly independent
 * active rows always exists when the rows are feasible (Caratheodory), so none found means the
 * rows are infeasible: then the candidate with the smallest worst violation is returned. */
#define QG_PROJ_MAX 64

static int solve_small(int n, double *G, double *b)
{ /* Gaussian elimination with partial pivoting, n <= 3, in place; 0 if singular */
    int i, j, k, p;
    double scale = 0.0;
    for (i = 0; i < n * n; i++) scale = fabs(G[i]) > scale ? fabs(G[i]) : scale;
    if (!(scale > 0.0)) return 0;
    for (k = 0; k < n; k++) {
        p = k;
        for (i = k + 1; i < n; i++)
            if (fabs(G[i * n + k]) > fabs(G[p * n + k])) p = i;
        if (!(fabs(G[p * n + k]) > 1e-12 * scale)) return 0;
        if (p != k) {
            for (j = 0; j < n; j++) {
                double t = G[k * n + j];
                G[k * n + j] = G[p * n + j];
                G[p * n + j] = t;
            }
            { double t = b[k]; b[k] = b[p]; b[p] = t; }
        }
        for (i = k + 1; i < n; i++) {
            double f = G[i * n + k] / G[k * n + k];
            for (j = k; j < n; j++) G[i * n + j] -= f * G[k * n + j];
            b[i] -= f * b[k];
        }
    }
    for (k = n - 1; k >= 0; k--) {
        double s = b[k];
        for (j = k + 1; j < n; j++) s -= G[k * n + j] * b[j];
        b[k] = s / G[k * n + k];
    }
    return 1;
}

static const qg_signature sig_proj = {"project_halfspaces", 4, 5, 4, {"f0", "Qinv", "A", "c", "tol"}};

static PyObject *py_project_halfspaces(PyObject *self, PyObject *const *args, Py_ssize_t nargsf, PyObject *kw)
{
    const char *fn = sig_proj.fname;
    PyObject *o[5], *fo, *res;
    const double *f0, *A, *c;
    double Qi[9], W[QG_PROJ_MAX * 3], tol = 1e-9, best_viol = HUGE_VAL, best[3], *f;
    npy_intp n, shape[2];
    int i, j, k, l, s, idx[3], feasible = 0, found = 0;
    (void)self;
    if (qg_parse(&sig_proj, args, nargsf, kw, o) < 0 || qg_vector(fn, "f0", o[0], 3, &f0) < 0 ||
        qg_spd(fn, "Qinv", o[1], Qi) < 0)
        return NULL;
    if (PyArray_Check(o[2]) && PyArray_NDIM((PyArrayObject *)o[2]) == 2)
        n = PyArray_DIM((PyArrayObject *)o[2], 0);
    else
        n = -1;
    shape[0] = n < 0 ? 0 : n;
    shape[1] = 3;
    if (qg_array(fn, "A", o[2], 2, shape, &A) < 0 || qg_vector(fn, "c", o[3], shape[0], &c) < 0) return NULL;
    if (o[4] != NULL && qg_scalar(fn, "tol", o[4], 0, &tol) < 0) return NULL;
    if (n > QG_PROJ_MAX) return PyErr_Format(PyExc_ValueError, "%s(): at most %d rows, got %ld", fn, QG_PROJ_MAX, (long)n), NULL;
    if ((fo = new_array(1, 3, 0, &f)) == NULL) return NULL;
    memcpy(f, f0, 3 * sizeof(double));
    for (i = 0; i < n; i++) { /* W_i = Q^-1 a_i */
        for (j = 0; j < 3; j++) W[3 * i + j] = Qi[3 * j] * A[3 * i] + Qi[3 * j + 1] * A[3 * i + 1] + Qi[3 * j + 2] * A[3 * i + 2];
    }
    {
        double worst = HUGE_VAL;
        for (i = 0; i < n; i++) {
            double r = A[3 * i] * f0[0] + A[3 * i + 1] * f0[1] + A[3 * i + 2] * f0[2] + c[i];
            worst = r < worst ? r : worst;
        }
        if (n == 0 || worst >= -tol) feasible = found = 1;
        else { best_viol = -worst; memcpy(best, f0, sizeof best); }
    }
    for (s = 1; s <= 3 && !found && s <= n; s++) {
        for (i = 0; i < s; i++) idx[i] = i;
        for (;;) {
            double G[9], b[3], cand[3], worst = HUGE_VAL;
            int ok = 1;
            for (k = 0; k < s; k++) {
                const double *ak = A + 3 * idx[k];
                b[k] = -(ak[0] * f0[0] + ak[1] * f0[1] + ak[2] * f0[2] + c[idx[k]]);
                for (l = 0; l < s; l++) {
                    const double *wl = W + 3 * idx[l];
                    G[k * s + l] = ak[0] * wl[0] + ak[1] * wl[1] + ak[2] * wl[2];
                }
            }
            if (solve_small(s, G, b)) {
                for (k = 0; k < s; k++) if (b[k] < 0.0) ok = 0;
                if (ok) {
                    for (j = 0; j < 3; j++) {
                        cand[j] = f0[j];
                        for (k = 0; k < s; k++) cand[j] += b[k] * W[3 * idx[k] + j];
                    }
                    for (i = 0; i < n; i++) {
                        double r = A[3 * i] * cand[0] + A[3 * i + 1] * cand[1] + A[3 * i + 2] * cand[2] + c[i];
                        worst = r < worst ? r : worst;
                    }
                    if (worst >= -tol * (1.0 + fabs(c[idx[0]]))) {
                        memcpy(f, cand, sizeof cand);
                        feasible = found = 1;
                        break;
                    }
                    if (-worst < best_viol) { best_viol = -worst; memcpy(best, cand, sizeof best); }
                }
            }
            /* next combination of s indices out of n */
            for (k = s - 1; k >= 0 && idx[k] == n - s + k; k--) ;
            if (k < 0) break;
            idx[k]++;
            for (l = k + 1; l < s; l++) idx[l] = idx[l - 1] + 1;
        }
    }
    if (!found) memcpy(f, best, sizeof best);
    if (qg_check_finite_output(fn, f, 3) < 0) { Py_DECREF(fo); return NULL; }
    res = PyTuple_New(2);
    if (res == NULL) { Py_DECREF(fo); return NULL; }
    PyTuple_SET_ITEM(res, 0, fo);
    PyTuple_SET_ITEM(res, 1, PyBool_FromLong(feasible));
    return res;
}

/* ---- position_clf ------------------------------------------------------------------------ */

static const qg_signature sig_pos = {"position_clf", 5, 8, 8,
                                     {"x", "v", "xd", "vd", "ad", "m", "k1", "eps1"}};

static PyObject *py_position_clf(PyObject *self, PyObject *const *args, Py_ssize_t nargsf, PyObject *kw)
{
    const char *fn = sig_pos.fname;
    PyObject *o[8], *items[3];
    const double *vec[5];
    double m, k1, eps1, V, LfV, *LgV;
    static const char *names[5] = {"x", "v", "xd", "vd", "ad"};
    int i;
    (void)self;
    if (qg_parse(&sig_pos, args, nargsf, kw, o) < 0) return NULL;
    for (i = 0; i < 5; i++)
        if (qg_vector(fn, names[i], o[i], 3, &vec[i]) < 0) return NULL;
    if (qg_scalar(fn, "m", o[5], 1, &m) < 0 || qg_scalar(fn, "k1", o[6], 0, &k1) < 0 ||
        qg_scalar(fn, "eps1", o[7], 0, &eps1) < 0)
        return NULL;
    if ((items[2] = new_array(1, 3, 0, &LgV)) == NULL) return NULL;
    {
        const double *arg[8] = {vec[0], vec[1], vec[2], vec[3], vec[4], &m, &k1, &eps1};
        double *res[3] = {&V, &LfV, LgV};
        if (qg_eval(fn, quadgen_position_clf, arg, res) < 0 || qg_check_finite_output(fn, &V, 1) < 0 ||
            qg_check_finite_output(fn, &LfV, 1) < 0 || qg_check_finite_output(fn, LgV, 3) < 0) {
            Py_DECREF(items[2]);
            return NULL;
        }
    }
    items[0] = PyFloat_FromDouble(V);
    items[1] = PyFloat_FromDouble(LfV);
    return pack(&PositionClfType, items, 3);
}

/* ---- attitude CLFs (eq. 15 and eq. 3) ---------------------------------------------------- */

static const qg_signature sig_eq15 = {"attitude_clf_eq15", 5, 8, 8,
                                      {"R", "Omega", "R_c", "Omega_c", "Omega_c_dot", "J", "K2", "eps2"}};
static const qg_signature sig_eq3 = {"attitude_clf_eq3", 5, 8, 8,
                                     {"R", "Omega", "R_c", "Omega_c", "Omega_c_dot", "J", "kR", "eps2"}};

static PyObject *attitude_clf(const qg_signature *sig, qg_kernel kernel, int eq15, PyObject *const *args,
                              Py_ssize_t nargsf, PyObject *kw)
{
    const char *fn = sig->fname;
    PyObject *o[8], *items[5];
    double R[9], Rc[9], J[9], K2[9], kR = 0.0, eps2, V, LfV, *LgV = NULL, *eR = NULL, *eW = NULL;
    const double *W, *Wc, *dWc;
    if (qg_parse(sig, args, nargsf, kw, o) < 0 || qg_rotation(fn, "R", o[0], R) < 0 ||
        qg_vector(fn, "Omega", o[1], 3, &W) < 0 || qg_rotation(fn, "R_c", o[2], Rc) < 0 ||
        qg_vector(fn, "Omega_c", o[3], 3, &Wc) < 0 || qg_vector(fn, "Omega_c_dot", o[4], 3, &dWc) < 0 ||
        qg_spd(fn, "J", o[5], J) < 0)
        return NULL;
    if (eq15 ? qg_spd(fn, "K2", o[6], K2) < 0 : qg_scalar(fn, "kR", o[6], 1, &kR) < 0) return NULL;
    if (qg_scalar(fn, "eps2", o[7], 0, &eps2) < 0) return NULL;
    items[2] = new_array(1, 3, 0, &LgV);
    items[3] = new_array(1, 3, 0, &eR);
    items[4] = new_array(1, 3, 0, &eW);
    if (items[2] != NULL && items[3] != NULL && items[4] != NULL) {
        const double *arg[8] = {R, W, Rc, Wc, dWc, J, eq15 ? K2 : &kR, &eps2};
        double *res[5] = {&V, &LfV, LgV, eR, eW};
        if (qg_eval(fn, kernel, arg, res) == 0 && qg_check_finite_output(fn, &V, 1) == 0 &&
            qg_check_finite_output(fn, &LfV, 1) == 0 && qg_check_finite_output(fn, LgV, 3) == 0 &&
            qg_check_finite_output(fn, eR, 3) == 0 && qg_check_finite_output(fn, eW, 3) == 0) {
            items[0] = PyFloat_FromDouble(V);
            items[1] = PyFloat_FromDouble(LfV);
            return pack(&AttitudeClfType, items, 5);
        }
    }
    Py_XDECREF(items[2]);
    Py_XDECREF(items[3]);
    Py_XDECREF(items[4]);
    return NULL;
}

static PyObject *py_attitude_clf_eq15(PyObject *self, PyObject *const *args, Py_ssize_t nargsf, PyObject *kw)
{
    (void)self;
    return attitude_clf(&sig_eq15, quadgen_attitude_clf_eq15, 1, args, nargsf, kw);
}

static PyObject *py_attitude_clf_eq3(PyObject *self, PyObject *const *args, Py_ssize_t nargsf, PyObject *kw)
{
    (void)self;
    return attitude_clf(&sig_eq3, quadgen_attitude_clf_eq3, 0, args, nargsf, kw);
}

/* ---- attitude_command -------------------------------------------------------------------- */

static const qg_signature sig_cmd = {"attitude_command", 2, 4, 4, {"f_star", "yaw", "m", "g"}};

static PyObject *py_attitude_command(PyObject *self, PyObject *const *args, Py_ssize_t nargsf, PyObject *kw)
{
    const char *fn = sig_cmd.fname;
    PyObject *o[4], *items[2];
    const double *f;
    double yaw, m, g, Fc, *Rc;
    (void)self;
    if (qg_parse(&sig_cmd, args, nargsf, kw, o) < 0 || qg_vector(fn, "f_star", o[0], 3, &f) < 0 ||
        qg_scalar(fn, "yaw", o[1], 0, &yaw) < 0 || qg_scalar(fn, "m", o[2], 1, &m) < 0 ||
        qg_scalar(fn, "g", o[3], 0, &g) < 0)
        return NULL;
    if ((items[1] = new_array(2, 3, 3, &Rc)) == NULL) return NULL;
    {
        const double *arg[4] = {f, &yaw, &m, &g};
        double *res[2] = {&Fc, Rc};
        if (qg_eval(fn, quadgen_attitude_command, arg, res) < 0 || qg_check_finite_output(fn, &Fc, 1) < 0 ||
            qg_check_finite_output(fn, Rc, 9) < 0) {
            Py_DECREF(items[1]);
            return NULL;
        }
    }
    items[0] = PyFloat_FromDouble(Fc);
    return pack(&AttitudeCommandType, items, 2);
}

/* ---- dynamics: rhs and one RK4 step ------------------------------------------------------ */

static const qg_signature sig_rhs = {"dynamics_rhs", 3, 6, 6, {"X", "F", "M", "m", "J", "g"}};
static const qg_signature sig_rk4 = {"rk4_step", 4, 8, 7, {"X", "F", "M", "dt", "m", "J", "g", "out"}};

static int parse_dyn(const char *fn, PyObject **o, const double **X, double *F, const double **M, double *m,
                     double *J, double *g)
{
    if (qg_vector(fn, "X", o[0], 18, X) < 0 || qg_scalar(fn, "F", o[1], 0, F) < 0 ||
        qg_vector(fn, "M", o[2], 3, M) < 0)
        return -1;
    if (qg_scalar(fn, "m", o[3], 1, m) < 0 || qg_spd(fn, "J", o[4], J) < 0 || qg_scalar(fn, "g", o[5], 0, g) < 0)
        return -1;
    return 0;
}

static PyObject *py_dynamics_rhs(PyObject *self, PyObject *const *args, Py_ssize_t nargsf, PyObject *kw)
{
    const char *fn = sig_rhs.fname;
    PyObject *o[6], *r;
    const double *X, *M;
    double F, m, J[9], g, *Xd;
    (void)self;
    if (qg_parse(&sig_rhs, args, nargsf, kw, o) < 0 || parse_dyn(fn, o, &X, &F, &M, &m, J, &g) < 0)
        return NULL;
    if ((r = new_array(1, 18, 0, &Xd)) == NULL) return NULL;
    {
        const double *arg[6] = {X, &F, M, &m, J, &g};
        double *res[1] = {Xd};
        if (qg_eval(fn, quadgen_dynamics_rhs, arg, res) < 0 || qg_check_finite_output(fn, Xd, 18) < 0) {
            Py_DECREF(r);
            return NULL;
        }
    }
    return r;
}

static PyObject *py_rk4_step(PyObject *self, PyObject *const *args, Py_ssize_t nargsf, PyObject *kw)
{
    const char *fn = sig_rk4.fname;
    PyObject *o[8], *r, *dyn[6];
    const double *X, *M;
    double F, dt, m, J[9], g, *Xn, tmp[18];
    (void)self;
    if (qg_parse(&sig_rk4, args, nargsf, kw, o) < 0) return NULL;
    dyn[0] = o[0], dyn[1] = o[1], dyn[2] = o[2], dyn[3] = o[4], dyn[4] = o[5], dyn[5] = o[6];
    if (parse_dyn(fn, dyn, &X, &F, &M, &m, J, &g) < 0 || qg_scalar(fn, "dt", o[3], 1, &dt) < 0) return NULL;
    if (o[7] != NULL && o[7] != Py_None) {
        if (qg_output(fn, "out", o[7], 18, &Xn) < 0) return NULL;
        r = o[7];
        Py_INCREF(r);
    } else if ((r = new_array(1, 18, 0, &Xn)) == NULL) {
        return NULL;
    }
    {
        const double *arg[7] = {X, &F, M, &dt, &m, J, &g};
        double *res[1] = {tmp}; /* out may alias X: evaluate into a local buffer first */
        double err;
        if (qg_eval(fn, quadgen_rk4_step, arg, res) < 0 || qg_check_finite_output(fn, tmp, 18) < 0) {
            Py_DECREF(r);
            return NULL;
        }
        /* Newton-Schulz re-orthonormalisation only converges for small rotations per step */
        err = qg_orthonormality_error(tmp + 6);
        if (err > QG_SO3_TOL) {
            qg_value_error("%s(): the step left SO(3) (|R^T R - I| = %g): dt = %g is too large for "
                           "|Omega| here, reduce dt",
                           fn, err, dt);
            Py_DECREF(r);
            return NULL;
        }
        memcpy(Xn, tmp, sizeof tmp);
    }
    return r;
}

/* ---- module ------------------------------------------------------------------------------ */

#define QG_FAST (METH_FASTCALL | METH_KEYWORDS)
#define QG_METHOD(name, doc) {#name, (PyCFunction)(void (*)(void))py_##name, QG_FAST, doc}

static PyMethodDef methods[] = {
    QG_METHOD(cbf_terms, "cbf_terms(x, v, R, Omega, xo, vo, ao, b, bdot, bddot, *, m, J, g, beta, gamma, "
                         "a1, a2, a3) -> CbfTerms (paper eqs. 6, 10, 12)"),
    QG_METHOD(cbf_terms_batch, "cbf_terms_batch(x, v, R, Omega, obstacles (N,12), sigma (N,3), *, m, J, g, "
                               "beta, gamma) -> CbfTerms of arrays"),
    QG_METHOD(position_clf, "position_clf(x, v, xd, vd, ad, *, m, k1, eps1) -> PositionClf (eq. 14)"),
    QG_METHOD(position_cbf_batch, "position_cbf_batch(x, v, obstacles (N,12), *, m, beta, alpha1, alpha2) "
                                  "-> PositionCbf of arrays (h, h_dot, A (N,3), c)"),
    QG_METHOD(project_halfspaces, "project_halfspaces(f0, Qinv, A (k,3), c (k,), tol=1e-9) -> (f, feasible): "
                                  "exact min 1/2 |f - f0|_Q^2 s.t. A f + c >= 0"),
    QG_METHOD(speed_cbf, "speed_cbf(v, *, m, v_max, alpha) -> SpeedCbf (h, A (3,), c)"),
    QG_METHOD(attitude_clf_eq15, "attitude_clf_eq15(R, Omega, R_c, Omega_c, Omega_c_dot, *, J, K2, eps2) "
                                 "-> AttitudeClf (eq. 15)"),
    QG_METHOD(attitude_clf_eq3, "attitude_clf_eq3(R, Omega, R_c, Omega_c, Omega_c_dot, *, J, kR, eps2) "
                                "-> AttitudeClf (eq. 3 form)"),
    QG_METHOD(attitude_command, "attitude_command(f_star, yaw, *, m, g) -> AttitudeCommand (§5)"),
    QG_METHOD(dynamics_rhs, "dynamics_rhs(X, F, M, *, m, J, g) -> X_dot (18,) (eq. 5)"),
    QG_METHOD(rk4_step, "rk4_step(X, F, M, dt, *, m, J, g, out=None) -> X_next (18,): one RK4 step of "
                        "eq. 5, R re-orthonormalised"),
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef moduledef = {PyModuleDef_HEAD_INIT, "quadgen._kernels",
                                       "Compiled quadgen kernels (generated by CasADi from symbolic/).", -1,
                                       methods, NULL, NULL, NULL, NULL};

PyMODINIT_FUNC PyInit__kernels(void)
{
    PyObject *mod;
    import_array();
    if (PyStructSequence_InitType2(&CbfTermsType, &cbf_desc) < 0 ||
        PyStructSequence_InitType2(&PositionClfType, &pos_desc) < 0 ||
        PyStructSequence_InitType2(&AttitudeClfType, &att_desc) < 0 ||
        PyStructSequence_InitType2(&AttitudeCommandType, &cmd_desc) < 0 ||
        PyStructSequence_InitType2(&PositionCbfType, &pcbf_desc) < 0 ||
        PyStructSequence_InitType2(&SpeedCbfType, &vcbf_desc) < 0)
        return NULL;
    mod = PyModule_Create(&moduledef);
    if (mod == NULL) return NULL;
    if (PyModule_AddObject(mod, "CbfTerms", (PyObject *)&CbfTermsType) < 0 ||
        PyModule_AddObject(mod, "PositionClf", (PyObject *)&PositionClfType) < 0 ||
        PyModule_AddObject(mod, "AttitudeClf", (PyObject *)&AttitudeClfType) < 0 ||
        PyModule_AddObject(mod, "AttitudeCommand", (PyObject *)&AttitudeCommandType) < 0 ||
        PyModule_AddObject(mod, "PositionCbf", (PyObject *)&PositionCbfType) < 0 ||
        PyModule_AddObject(mod, "SpeedCbf", (PyObject *)&SpeedCbfType) < 0) {
        Py_DECREF(mod);
        return NULL;
    }
    Py_INCREF(&CbfTermsType);
    Py_INCREF(&PositionClfType);
    Py_INCREF(&AttitudeClfType);
    Py_INCREF(&AttitudeCommandType);
    Py_INCREF(&PositionCbfType);
    Py_INCREF(&SpeedCbfType);
    return mod;
}
