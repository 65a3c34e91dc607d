"""The engine's state size is set by the run's observer: tuple helpers generated per width, the
observer registry, and an observer with 35 states of its own flown by the generic and the
fixed-kinds kernels."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from loiter import engine, observers
from loiter.engine import tuples
from loiter.observers import ObserverKind, luenberger, register


@pytest.mark.parametrize("width", [6, 15, 41, 96])
def test_state_width_of_an_observer(width):
    assert engine.state_width(width - engine.IE) == max(width, engine.IE + 9)


def test_state_width_refuses_a_negative_size():
    with pytest.raises(ValueError, match="n_states"):
        engine.state_width(-1)


def test_the_built_in_observers_share_the_width_of_fifteen():
    # the fixed-target observers; the moving-target ones (36, 78 and 136 states) have widths of their own
    from loiter.observers import moving_target

    wide = {moving_target.MT_CV_BODY: 36, moving_target.MT_CA_BODY: 78, moving_target.MT_CJ_BODY: 136}
    for o in observers.registered():
        assert engine.state_width(o.n_states) == (15 if o.kind not in wide else 6 + wide[o.kind]), o.name
    assert max(o.n_states for o in observers.registered() if o.kind not in wide) == 9
    assert observers.max_states() == 136


_HELPERS = """
import math, sys
import numba, numpy as np
from loiter.engine import tuples

W = int(sys.argv[1])

@numba.njit
def go(arr, n, zeros):
    y = tuples.load(arr, 0, 1, n, zeros)
    k = tuples.load(arr, 1, 1, n, zeros)
    a = tuples.axpy(y, 0.25, k, n)
    r = tuples.rk4_sum(y, 0.1, k, a, y, k, n)
    out = np.zeros(len(zeros))
    tuples.store(out, 0, 1, r, n)
    return out, tuples.finite(r, n), tuples.finite(tuples.axpy(y, math.inf, k, n), n)

rng = np.random.default_rng(W)
arr = rng.normal(size=W + 1)
for n in (6, W - 1, W):
    out, ok, bad = go(arr, n, (0.0,) * W)
    print(n, ok, bad, *out.tolist())
"""


@pytest.mark.parametrize("width", [15, 41])
def test_generated_tuple_helpers_equal_the_interpreted_ones_bitwise(width):
    """The compiled bodies (generated for the width) and the plain Python functions (what runs with
    the JIT disabled) give the same bits, with the padding after ``n`` untouched or zero."""
    def run(env):
        return subprocess.run([sys.executable, "-c", _HELPERS, str(width)], capture_output=True, text=True,
                              check=True, timeout=600, env={**os.environ, **env}).stdout.split("\n")

    compiled, interpreted = run({}), run({"NUMBA_DISABLE_JIT": "1"})
    assert compiled == interpreted
    rows = [line.split() for line in compiled if line]
    assert len(rows) == 3
    for row in rows:
        n, ok, bad = int(row[0]), row[1], row[2]
        vals = np.array([float(v) for v in row[3:]])
        assert vals.shape == (width,)
        assert ok == "True" and bad == "False"  # an infinite step is caught on the entries in use
        assert np.all(vals[n:] == 0.0) and np.all(vals[:n] != 0.0)


def test_the_registry_refuses_a_taken_kind_or_name():
    with pytest.raises(ValueError, match="kind 1 is taken by 'luenberger'"):
        register(ObserverKind(1, "another", 3, luenberger.rates))
    with pytest.raises(ValueError, match="name 'luenberger'"):
        register(ObserverKind(12345, "luenberger", 3, luenberger.rates))


_WIDE = """
import numpy as np
import numba
import loiter
from loiter import engine
from loiter.engine.tuples import tuple_display
from loiter.observers import ObserverKind, luenberger, register
from loiter.simulate import Prepared

N = 35  # 3 states of the paper's observer, then 32 that integrate its estimate (no feedback)
src = ("def rates(p, e, s, u, t):\\n    d = luenberger.rates(p, e, s, u, t)\\n    return d + "
       + tuple_display(f"{j + 1}e-3 * e[0]" for j in range(N - 3)) + "\\n")
ns = {"luenberger": luenberger}
exec(src, ns)
rates = numba.njit(ns["rates"])
WIDE = 7777
register(ObserverKind(WIDE, "wide_test_observer", N, rates, local_stiffness=luenberger.local_stiffness))

sc = loiter.Scenario().replace(**{"run.horizon": "200 s", "run.stride": 50})
pre = Prepared(sc)
assert pre.width == 15
n = 20
rng = np.random.default_rng(3)
xy = rng.uniform(-4, 4, (n, 2)) * pre.norm.length
sc = sc.replace(**{"initial.position": xy.tolist(), "initial.heading": 0.3})
pre = Prepared(sc)
a15 = pre.args(pre.y0, np.arange(n))
y41 = np.zeros((n, engine.state_width(N)))
y41[:, :9] = pre.y0[:, :9]
y41[:, 9:] = 1.0
a41 = a15._replace(y0=y41, ek=WIDE)
assert y41.shape[1] == 41

def fly(kernel, a):
    n_rec = a.n_steps // a.stride + 1
    rec = np.full((n, n_rec, engine.N_REC), np.nan)
    met = np.full((n, engine.N_MET), np.nan)
    st = np.zeros(n, np.int8)
    kernel(a, rec, met, st)
    return rec, met, st

ref = fly(engine.kernel(a15.tk, a15.ek, a15.lk, 0, fixed_kinds=False), a15)
generic = fly(engine.kernel(a41.tk, WIDE, a41.lk, 0, fixed_kinds=False, width=41), a41)
fixed = fly(engine.kernel(a41.tk, WIDE, a41.lk, 0, fixed_kinds=True, width=41), a41)
for name, got in (("generic", generic), ("fixed", fixed)):
    for x, y in zip(ref, got):
        assert np.array_equal(x, y, equal_nan=True), name
assert set(ref[2]) <= {engine.CONVERGED, engine.NOT_CONVERGED}, ref[2]
assert np.isfinite(ref[0][:, -1, :engine.REC_FIELDS.index('target_vx_est')]).all() and np.ptp(ref[0][:, -1, 0]) > 0  # the runs flew, apart
try:
    fly(engine.kernel(a15.tk, a15.ek, a15.lk, 0, fixed_kinds=False), a41)
except ValueError as exc:
    assert "state width" in str(exc), exc
else:
    raise AssertionError("the 15-wide kernel took a 41-wide state")
# the array form of the right-hand side integrates the extra states at their rates
dy = np.empty(41)
engine.derivative(0.0, y41[0].copy(), dy, 0.0, True, 0.0, 0.0, pre.veh[0], a41.tk, pre.tp[0], pre.wind[0], WIDE,
                  pre.ep[0], a41.lk, pre.lp[0], (0.0,) * 41)
assert np.allclose(dy[9:], [(j + 1) * 1e-3 * y41[0, 6] for j in range(N - 3)], rtol=1e-15, atol=0)
print("ok")
"""


@pytest.mark.slow  # compiles the engine for a second state width
def test_an_observer_with_35_states_flies_bitwise_like_the_one_it_embeds(tmp_path):
    """A 35-state observer (the paper's three states, then 32 that only integrate its estimate) is
    registered, and the generic and the fixed-kinds kernels compiled for its width (41) fly the
    batch exactly as the 15-wide kernel flies the paper's observer: same recording, metrics and
    status, bit for bit. In a fresh process and cache: the observer is registered before the
    first compilation, as the registry requires."""
    out = subprocess.run([sys.executable, "-c", _WIDE], capture_output=True, text=True, timeout=1800,
                         env={**os.environ, "LOITER_CACHE_DIR": str(tmp_path)})
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.split()[-1] == "ok"
