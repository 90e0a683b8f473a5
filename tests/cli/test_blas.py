"""scipy's BLAS and LAPACK extensions loaded without ``scipy.linalg`` (:mod:`apomdp.cli.blas`)."""

from __future__ import annotations

import json
import subprocess
import sys

from apomdp.formats.pomdp_file import write_pomdp
from tests.models import tiger

PROBE = """
import json, sys
import numpy as np
from apomdp.cli.blas import preload_linalg
loaded = preload_linalg()
alone = "scipy.linalg" not in sys.modules
import numba

@numba.njit
def product(a, b):
    return np.dot(a, b)  # numba calls dgemm through scipy.linalg.cython_blas

rng = np.random.default_rng(0)
a, b = rng.normal(size=(30, 40)), rng.normal(size=(40, 20))
dot_ok = bool(np.allclose(product(a, b), a @ b))
still_alone = "scipy.linalg" not in sys.modules
from scipy.linalg._flapack import dgesv
x = dgesv(np.array([[2.0, 1.0], [1.0, 3.0]]), np.array([3.0, 5.0]))[2]
import scipy.linalg  # the package still imports, and uses the same extensions
from scipy.linalg import cython_blas
same = scipy.linalg.lapack.dgesv is dgesv and cython_blas is sys.modules[loaded[0]]
print(json.dumps({"loaded": loaded, "alone": alone, "dot": dot_ok, "still": still_alone,
                  "x": x.tolist(), "same": same, "again": preload_linalg()}))
"""


def test_the_extensions_load_alone_and_serve_numba_and_scipy():
    out = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout)
    assert got["loaded"] == ["scipy.linalg.cython_blas", "scipy.linalg._flapack"]
    assert got["alone"] and got["dot"] and got["still"] and got["same"]
    assert got["x"] == [0.8, 1.4]  # 2x + y = 3, x + 3y = 5
    assert got["again"] == []  # once scipy.linalg is imported, nothing more to do


def test_a_process_that_imported_scipy_linalg_is_left_alone():
    probe = (
        "import scipy.linalg, sys; from apomdp.cli.blas import preload_linalg; "
        "print(preload_linalg(), sys.modules['scipy.linalg.cython_blas'] is not None)"
    )
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True)
    assert out.stdout.split() == ["[]", "True"], out.stderr


def test_solve_does_not_import_scipy_linalg(tmp_path):
    probe = (
        "import sys, io, contextlib; from apomdp.cli.main import main; "
        "buf = io.StringIO()\n"
        "with contextlib.redirect_stdout(buf): code = main(['solve', sys.argv[1], '--json'])\n"
        "print(code, 'scipy.linalg' in sys.modules, buf.getvalue().strip().splitlines()[-1])"
    )
    path = tmp_path / "tiger.pomdp"
    path.write_text(write_pomdp(tiger()))
    out = subprocess.run([sys.executable, "-c", probe, str(path)], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    code, imported, reply = out.stdout.split(" ", 2)
    assert (code, imported) == ("0", "False")
    assert 19.37 < json.loads(reply)["lower"] < 19.372  # Tiger's optimum is 19.3714
