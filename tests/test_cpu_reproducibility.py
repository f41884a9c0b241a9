"""Records across x86-64 CPU types (issue 20 item 12).

A 1000-dUAV benchmark ran 5746 ticks on an AMD EPYC and 6012 on a Xeon, same commit and
seed. numpy picks SIMD code paths by CPU at run time (``NPY_DISABLE_CPU_FEATURES`` switches
them off) and OpenBLAS picks its kernels by CPU type (``OPENBLAS_CORETYPE`` forces one), so
both are varied here in a subprocess and the records compared with this machine's default.
What is known to differ is documented in docs/model.md, "Records across CPU types".
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

#: A run in the k-d tree regime (more than ``kinematics.DENSE_LIMIT`` = 128 UAVs).
RUN = ["run", "--json", "--seed", "5", "--set", "swarm.n_duavs=150", "--set",
       "sim.max_time=300"]


def record(**env: str) -> dict:
    p = subprocess.run([sys.executable, "-m", "duavnet.cli", *RUN], capture_output=True,
                       text=True, timeout=1200, env={**os.environ, **env})
    assert p.returncode == 0, p.stderr
    rec = json.loads(p.stdout)
    rec.pop("wall_time_s")
    return rec


DOTS = """
import hashlib, numpy as np
rng = np.random.default_rng(1)
a, b = rng.normal(size=(20000, 3)) * 100, rng.normal(size=(20000, 3)) * 100
d = np.array([x.dot(y) for x, y in zip(a, b)])
print(hashlib.sha256(d.tobytes()).hexdigest())
"""


def dots(**env: str) -> str:
    """Hash of 20 000 dot products of 3-vectors, as the hot path computes them (BLAS ddot)."""
    p = subprocess.run([sys.executable, "-c", DOTS], capture_output=True, text=True,
                       timeout=300, env={**os.environ, **env})
    assert p.returncode == 0, p.stderr
    return p.stdout.strip()


def _has_x86_v3() -> bool:
    try:
        from numpy._core._multiarray_umath import __cpu_features__ as f
    except ImportError:  # pragma: no cover
        return False
    return bool(f.get("AVX2") and f.get("FMA3"))


@pytest.mark.slow
@pytest.mark.skipif(not _has_x86_v3(), reason="needs an x86-64 CPU with AVX2 and FMA")
def test_records_do_not_depend_on_numpy_simd_paths():
    """numpy's AVX2/FMA (X86_V3) paths off: the same record. (The AVX-512 paths, such as
    the SVML transcendental functions, cannot be switched on where the CPU lacks them.)"""
    assert record(NPY_DISABLE_CPU_FEATURES="X86_V3") == record()


@pytest.mark.slow
@pytest.mark.skipif(not _has_x86_v3(), reason="needs an x86-64 CPU with AVX2 and FMA")
@pytest.mark.parametrize("core", ["Prescott", "Sandybridge", "Haswell"])
def test_records_do_not_depend_on_the_openblas_kernel(core):
    """Prescott's ddot rounds differently (below); with the hot path's 3-vector dot products
    computed by duavnet.vec3 instead of BLAS the record is the same under every kernel (before,
    Prescott changed 2 fields of this record and 58 of a 200-dUAV 600-tick one)."""
    assert record(OPENBLAS_CORETYPE=core) == record()


@pytest.mark.slow
@pytest.mark.skipif(not _has_x86_v3(), reason="needs an x86-64 CPU with AVX2 and FMA")
def test_the_dot_product_of_3_vectors_depends_on_the_openblas_kernel():
    """The known cause, measured: OpenBLAS's Prescott ddot kernel rounds 15 % of these dot
    products differently from the Sandybridge, Haswell and Zen kernels, which all give the
    plain sum ``(a0 b0 + a1 b1) + a2 b2``: the reason the hot path computes its 3-vector dot
    products with duavnet.vec3 instead of numpy's dot (BLAS)."""
    rng = np.random.default_rng(1)
    a, b = rng.normal(size=(20000, 3)) * 100, rng.normal(size=(20000, 3)) * 100
    plain = np.array([(x[0] * y[0] + x[1] * y[1]) + x[2] * y[2]
                      for x, y in zip(a.tolist(), b.tolist(), strict=True)])
    want = hashlib.sha256(plain.tobytes()).hexdigest()
    for core in ("Sandybridge", "Haswell", "Zen"):
        assert dots(OPENBLAS_CORETYPE=core) == want, core
    assert dots(OPENBLAS_CORETYPE="Prescott") != want


def test_vec3_is_the_plain_sum_the_common_kernels_return():
    """duavnet.vec3 computes ``(a0 b0 + a1 b1) + a2 b2`` in IEEE double arithmetic: exactly
    the Python float sum, for arrays, lists and tuples, and the row-wise version likewise."""
    from duavnet.vec3 import dot3, norm3, row_norms3

    rng = np.random.default_rng(2)
    a, b = rng.normal(size=(2000, 3)) * 100, rng.normal(size=(2000, 3)) * 100
    for x, y in zip(a, b, strict=True):
        p, q = x.tolist(), y.tolist()
        want = (p[0] * q[0] + p[1] * q[1]) + p[2] * q[2]
        assert dot3(x, y) == dot3(p, tuple(q)) == want
        assert norm3(x) == math.sqrt((p[0] * p[0] + p[1] * p[1]) + p[2] * p[2])
    assert row_norms3(a).tolist() == [norm3(x) for x in a]
