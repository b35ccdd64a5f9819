"""``quadgen verify``: the table, the exit status, the time budget, and that it fails when a
kernel is wrong."""
import os
import subprocess
import sys
import time
import types

import numpy as np
import pytest

from quadgen import cli, kernels, verify

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_registered():
    assert cli.SUBCOMMANDS["verify"][0] == "quadgen.verify"
    args = cli.build_parser().parse_args(["verify", "--states", "7", "--seed", "3", "--obstacles", "2"])
    assert (args.states, args.seed, args.obstacles) == (7, 3, 2)


def test_table_and_exit_zero(capsys):
    rc = cli.main(["verify", "--states", "40", "--no-casadi"])
    out = capsys.readouterr().out
    assert rc == 0, out
    header = out.splitlines()[1]
    for col in ("kernel", "max abs err", "max rel err", "FD slope", "pass"):
        assert col in header
    for name in kernels.NAMES:
        assert name in out
    assert "FAIL" not in out


def test_default_run_with_casadi_under_a_minute():
    """The default (1000 states, all checks incl. compiled vs casadi) as a user runs it."""
    pytest.importorskip("casadi")
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "quadgen.cli", "verify"], cwd=ROOT, capture_output=True,
                       text=True, timeout=300)
    dt = time.perf_counter() - t0
    assert p.returncode == 0, p.stdout + p.stderr
    assert "1000 random states" in p.stdout
    assert dt < 60, dt
    for name in kernels.NAMES:
        assert f"{name}" in p.stdout


def _broken(mutate_kernel, fn):
    comp = kernels.get_backend("compiled")
    ns = dict(vars(comp))
    ns[mutate_kernel] = fn(ns[mutate_kernel])
    return types.SimpleNamespace(**ns)


def _wrong_lfv(f):
    def g(*a, **k):
        p = f(*a, **k)
        return type(p)((p.V, p.LfV * (1 + 1e-4) + 1e-6, p.LgV))
    return g


def _wrong_rhs(f):
    def g(*a, **k):
        Xd = f(*a, **k)
        Xd[15:18] *= 1.001
        return Xd
    return g


@pytest.mark.parametrize("kernel,fn", [("position_clf", _wrong_lfv), ("dynamics_rhs", _wrong_rhs)])
def test_wrong_kernel_fails(monkeypatch, capsys, kernel, fn):
    broken = _broken(kernel, fn)
    real = kernels.get_backend

    def fake(name="compiled"):
        return broken if name == "compiled" else real(name)

    monkeypatch.setattr(verify._kernels, "get_backend", fake)
    rc = cli.main(["verify", "--states", "30", "--no-casadi"])
    out = capsys.readouterr().out
    assert rc == 1
    failing = [line for line in out.splitlines() if line.endswith("FAIL")]
    assert failing and all(line.startswith(kernel) for line in failing), out


def test_check_rows_pass_logic():
    ok = verify.Check("k", "c", 1e-9, 1e-9, 1e-6, 2.01, (1.8, 2.2))
    assert ok.passed
    assert not verify.Check("k", "c", 1e-9, 1e-9, 1e-6, 1.5, (1.8, 2.2)).passed
    assert not verify.Check("k", "c", 1e-9, 1e-5, 1e-6, 2.0, (1.8, 2.2)).passed
    assert not verify.Check("k", "c", np.nan, np.nan, 1e-6).passed
    assert not verify.Check("k", "c", 0, 0, 1e-6, float("nan"), (1.8, 2.2)).passed


def test_fit_slope():
    hs = 1e-2 * 2.0 ** -np.arange(12)
    err = 3.0 * hs ** 2 + 1e-13 / hs          # truncation + rounding
    assert verify.fit_slope(hs, err) == pytest.approx(2.0, abs=0.05)


def test_bad_arguments():
    assert cli.main(["verify", "--states", "0"]) == 2
