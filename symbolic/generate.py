"""Emit the kernels of :mod:`symbolic.registry` as C: ``python -m symbolic.generate [OUTDIR]``
(``--check [DIR]`` compares a fresh generation with DIR, default ``generated/``).

Writes, deterministically, ``quadgen_kernels.c``, ``quadgen_kernels.h`` and ``manifest.json``
(per kernel: name, C symbol, inputs and outputs with sizes; the CasADi version; a SHA-256 of
the symbolic/ sources) into OUTDIR (default: the repository's ``generated/``).
"""
import hashlib
import json
import os
import shutil
import sys
import tempfile
from pathlib import Path

import casadi as ca

from .registry import PREFIX, kernels

HERE = Path(__file__).resolve().parent
DEFAULT_OUT = HERE.parent / "generated"
BASENAME = "quadgen_kernels"
CASADI_PIN = "3.8.2"

HEADER_NOTE = """/*
 * quadgen generated kernels -- DO NOT EDIT: regenerate with `make generate`.
 * Conventions: every argument is a dense column of doubles; 3x3 matrices (R, R_c, J, K2)
 * are stored ROW-MAJOR (R.reshape(9) in numpy), state X = [x(3), v(3), R(9), Omega(3)].
 */
"""
# CasADi's entry points keep the (iw, w, mem) arguments of its calling convention even when a
# kernel needs no work memory; that is the only diagnostic -Wall -Wextra raises on its output.
C_PROLOGUE = """#if defined(__GNUC__)
#pragma GCC diagnostic ignored "-Wunused-parameter"
#endif
"""


def source_hash():
    """SHA-256 over the symbolic/ Python sources (sorted by name, contents only)."""
    h = hashlib.sha256()
    for p in sorted(HERE.glob("*.py")):
        h.update(p.name.encode())
        h.update(p.read_bytes())
    return h.hexdigest()


def manifest(funcs):
    """The manifest.json content for the given kernels."""
    entries = []
    for name, f in funcs:
        entries.append({
            "name": name,
            "symbol": f.name(),
            "inputs": [{"name": f.name_in(i), "size": f.nnz_in(i)} for i in range(f.n_in())],
            "outputs": [{"name": f.name_out(i), "size": f.nnz_out(i)} for i in range(f.n_out())],
            "work": {"sz_arg": f.sz_arg(), "sz_res": f.sz_res(), "sz_iw": f.sz_iw(), "sz_w": f.sz_w()},
        })
    return {
        "casadi_version": ca.__version__,
        "symbolic_sha256": source_hash(),
        "prefix": PREFIX,
        "row_major_matrices": True,
        "kernels": entries,
    }


def generate(outdir=DEFAULT_OUT):
    """Write the C source, header and manifest into outdir; return the written paths."""
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    funcs = kernels()
    with tempfile.TemporaryDirectory() as tmp:
        cwd = os.getcwd()
        os.chdir(tmp)
        try:
            cg = ca.CodeGenerator(BASENAME + ".c", {"with_header": True, "casadi_real": "double",
                                                     "casadi_int": "long long int"})
            for _, f in funcs:
                cg.add(f)
            cg.generate()
        finally:
            os.chdir(cwd)
        for ext in (".c", ".h"):
            text = (Path(tmp) / (BASENAME + ext)).read_text()
            prologue = C_PROLOGUE if ext == ".c" else ""
            (outdir / (BASENAME + ext)).write_text(HEADER_NOTE + prologue + text)
    (outdir / "manifest.json").write_text(json.dumps(manifest(funcs), indent=2, sort_keys=True) + "\n")
    return [outdir / (BASENAME + ".c"), outdir / (BASENAME + ".h"), outdir / "manifest.json"]


def check(committed=DEFAULT_OUT):
    """Regenerate into a temporary folder and compare with the committed files.

    Returns 0 when identical, 1 on any difference, and 0 with a SKIP message when the
    installed CasADi differs from the one the manifest was generated with (its output may
    differ textually without any change to the math).
    """
    committed = Path(committed)
    recorded = json.loads((committed / "manifest.json").read_text())["casadi_version"]
    if recorded != ca.__version__:
        print(f"check-generated: SKIP: installed CasADi {ca.__version__} != manifest's {recorded}; "
              f"install casadi=={recorded} to check")
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        fresh = generate(tmp)
        bad = []
        for p in fresh:
            old = committed / p.name
            if not old.exists() or old.read_bytes() != p.read_bytes():
                bad.append(p.name)
        extra = sorted({p.name for p in committed.iterdir()} - {p.name for p in fresh})
    if bad or extra:
        print("check-generated: FAIL: generated/ is stale: " + ", ".join(bad + [f"unexpected {e}" for e in extra]))
        print("  run `make generate` and commit the result with the change that caused it")
        return 1
    print(f"check-generated: OK ({len(fresh)} files identical, CasADi {ca.__version__})")
    return 0


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == "--check":
        sys.exit(check(Path(argv[1]) if len(argv) > 1 else DEFAULT_OUT))
    out = Path(argv[0]) if argv else DEFAULT_OUT
    if ca.__version__ != CASADI_PIN:
        print(f"warning: generating with CasADi {ca.__version__}, pinned {CASADI_PIN}", file=sys.stderr)
    for p in generate(out):
        print(f"wrote {p}")


if __name__ == "__main__":
    main()
