"""Per-call cost of the kernels from Python: compiled extension vs CasADi backend vs numpy closed form.

    .venv/bin/python benchmarks/bench_kernels.py [--quick]

Median per-call time over many timeit repeats, all in one process, on the same inputs (paper
vehicle, a state near the obstacles of the static scenario). Not a pass/fail test; the
issue-2 targets (cbf_terms_batch with 40 obstacles <= 5 us, >= 30x faster than CasADi) are
printed for reference.
"""
import argparse
import os
import statistics
import sys
import timeit

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from quadgen import closed_form as cf  # noqa: E402
from quadgen import kernels, verify  # noqa: E402


def per_call(fn, target=0.02, repeats=25):
    """Median seconds per call: `repeats` timeit runs, each sized to take about `target` s."""
    t = timeit.Timer(fn)
    n, dt = t.autorange()           # n calls take dt >= 0.2 s
    number = max(1, int(n * target / dt))
    runs = t.repeat(repeat=repeats, number=number)
    return statistics.median(r / number for r in runs)


def inputs(n_obstacles=40, seed=0):
    rng = np.random.default_rng(seed)
    x = np.array([0.1, 3.0, 1.5])
    v = np.array([0.0, 0.75, 0.05])
    R = verify._axis_angle(np.array([0.3, -0.2, 1.0]), np.array(0.2))
    W = np.array([0.1, -0.2, 0.05])
    centres = x + rng.uniform(-2, 2, (n_obstacles, 3))
    radii = rng.uniform(0.25, 1.0, n_obstacles)
    obs = np.zeros((n_obstacles, 12))
    obs[:, 0:3] = centres
    obs[:, 3:6] = rng.normal(0, 0.5, (n_obstacles, 3))
    obs[:, 9] = radii ** 2
    beta = 1.5
    sig = np.stack([0.8 * (beta - 1) * radii ** 2 * 2 / np.pi, np.full(n_obstacles, 2.0),
                    np.zeros(n_obstacles)], 1)
    params = dict(m=0.52, J=np.array([2.32e-3, 2.32e-3, 7.60e-3]), g=9.81, beta=beta, gamma=2.0)
    return x, v, R, W, obs, sig, params


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats (a smoke run)")
    args = ap.parse_args(argv)
    repeats = 7 if args.quick else 25
    target = 0.005 if args.quick else 0.02

    comp = kernels.get_backend("compiled")
    try:
        cas = kernels.get_backend("casadi")
    except ImportError:
        cas = None
    x, v, R, W, obs40, sig40, P = inputs()

    def t(fn):
        try:
            fn()
        except Exception as exc:  # a broken backend shows up in the table, not as a crash
            return exc
        return per_call(fn, target, repeats)

    rows = []  # (kernel, N, compiled, casadi, numpy)

    o, sg = obs40[0], sig40[0]
    single = (x, v, R, W, o[0:3].copy(), o[3:6].copy(), o[6:9].copy(), float(o[9]), float(o[10]), float(o[11]))
    skw = dict(P, a1=float(sg[0]), a2=float(sg[1]), a3=float(sg[2]))
    rows.append(("cbf_terms", 1, t(lambda: comp.cbf_terms(*single, **skw)),
                 t(lambda: cas.cbf_terms(*single, **skw)) if cas else None,
                 t(lambda: cf.cbf_terms(*single, **skw))))
    for n in (1, 10, 40):
        ob, sgn = np.ascontiguousarray(obs40[:n]), np.ascontiguousarray(sig40[:n])
        rows.append(("cbf_terms_batch", n, t(lambda: comp.cbf_terms_batch(x, v, R, W, ob, sgn, **P)),
                     t(lambda: cas.cbf_terms_batch(x, v, R, W, ob, sgn, **P)) if cas else None,
                     t(lambda: cf.cbf_terms_batch(x, v, R, W, ob, sgn, **P))))
    loop40 = [(o[0:3].copy(), o[3:6].copy(), o[6:9].copy(), float(o[9]), float(o[10]), float(o[11]),
               dict(P, a1=float(s[0]), a2=float(s[1]), a3=float(s[2]))) for o, s in zip(obs40, sig40)]

    def loop():
        for xo, vo, ao, b, bd, bdd, kw in loop40:
            comp.cbf_terms(x, v, R, W, xo, vo, ao, b, bd, bdd, **kw)
    rows.append(("cbf_terms x40 (Python loop)", 40, t(loop), None, None))

    xd, vd, ad = np.array([0.0, 3.0, 1.5]), np.array([0.0, 0.75, 0.0]), np.zeros(3)
    pk = dict(m=0.52, k1=4.0, eps1=0.3)
    rows.append(("position_clf", 1, t(lambda: comp.position_clf(x, v, xd, vd, ad, **pk)),
                 t(lambda: cas.position_clf(x, v, xd, vd, ad, **pk)) if cas else None,
                 t(lambda: cf.position_clf(x, v, xd, vd, ad, **pk))))
    Rc, Wc, dWc = np.eye(3), np.zeros(3), np.zeros(3)
    for name, gain in (("attitude_clf_eq15", dict(K2=np.full(3, 0.01))), ("attitude_clf_eq3", dict(kR=0.5))):
        ak = dict(J=P["J"], eps2=1e-3, **gain)
        rows.append((name, 1, t(lambda: getattr(comp, name)(R, W, Rc, Wc, dWc, **ak)),
                     t(lambda: getattr(cas, name)(R, W, Rc, Wc, dWc, **ak)) if cas else None,
                     t(lambda: getattr(cf, name)(R, W, Rc, Wc, dWc, **ak))))
    fs = np.array([0.2, 0.3, 0.1])
    rows.append(("attitude_command", 1, t(lambda: comp.attitude_command(fs, 0.1, m=0.52, g=9.81)),
                 t(lambda: cas.attitude_command(fs, 0.1, m=0.52, g=9.81)) if cas else None,
                 t(lambda: cf.attitude_command(fs, 0.1, m=0.52, g=9.81))))
    X = kernels.pack_state(x, v, R, W)
    M = np.array([0.001, -0.002, 0.0])
    dk = dict(m=0.52, J=P["J"], g=9.81)
    rows.append(("dynamics_rhs", 1, t(lambda: comp.dynamics_rhs(X, 5.1, M, **dk)),
                 t(lambda: cas.dynamics_rhs(X, 5.1, M, **dk)) if cas else None,
                 t(lambda: cf.dynamics_rhs(X, 5.1, M, **dk))))
    out = np.empty(18)
    rows.append(("rk4_step (out=)", 1, t(lambda: comp.rk4_step(X, 5.1, M, 1e-3, out=out, **dk)),
                 t(lambda: cas.rk4_step(X, 5.1, M, 1e-3, **dk)) if cas else None,
                 t(lambda: cf.rk4_step(X, 5.1, M, 1e-3, **dk))))

    def us(val):
        if val is None:
            return "-"
        if isinstance(val, Exception):
            return "error"
        return f"{val * 1e6:.2f}"

    def ratio(a, b):
        if not isinstance(a, float) or not isinstance(b, float):
            return "-"
        return f"{a / b:.0f}x" if a / b >= 10 else f"{a / b:.1f}x"

    head = ("kernel", "N", "compiled us", "casadi us", "numpy cf us", "casadi/compiled", "numpy/compiled")
    body = [(k, str(n), us(c), us(a), us(p), ratio(a, c), ratio(p, c)) for k, n, c, a, p in rows]
    w = [max(len(r[i]) for r in [head] + body) for i in range(len(head))]
    fmt = lambda r: "  ".join(s.rjust(w[i]) if i else s.ljust(w[i]) for i, s in enumerate(r))  # noqa: E731
    print(f"median per-call time from Python, {repeats} timeit repeats each (numpy {np.__version__})")
    print(fmt(head))
    print(fmt(["-" * x for x in w]))
    for r in body:
        print(fmt(r))
    errors = [(k, v) for k, n, c, a, p in rows for v in (c, a, p) if isinstance(v, Exception)]
    for k, e in errors:
        print(f"note: {k}: {type(e).__name__}: {str(e).splitlines()[0]}")
    b40 = [r for r in rows if r[0] == "cbf_terms_batch" and r[1] == 40][0]
    if isinstance(b40[2], float):
        msg = f"cbf_terms_batch N=40: {b40[2] * 1e6:.2f} us (target <= 5 us)"
        if isinstance(b40[3], float):
            msg += f", {b40[3] / b40[2]:.0f}x faster than casadi (target >= 30x)"
        print(msg)
    return 0


if __name__ == "__main__":
    sys.exit(main())
