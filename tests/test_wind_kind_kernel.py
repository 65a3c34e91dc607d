"""The wind field's kind is a constant of the batch (:class:`loiter.engine.RunArgs` ``wk``), like the
target, observer and law kinds: the kernel compiled for fixed kinds is keyed on it, so its dispatch on
the wind field folds away, and it gives the generic kernel's numbers bit for bit for every wind kind.

A second wind kind, a linear shear ``w = (shear y, 0)`` defined here, is registered in a child
process: a registration keys the compiled-kernel cache of the process that makes it (on this file's
source), and the suite's own processes keep theirs.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Literal

import numba
import numpy as np
import pytest

from loiter import Scenario, engine, wind
from loiter.batch import Batch
from loiter.simulate import Prepared
from loiter.wind import Wind

HERE = Path(__file__).resolve().parent

SHEAR = 71


class ShearField(Wind):
    """A linear shear on top of the steady ``velocity``: ``w = velocity + (shear y, 0)`` [1/s]."""

    kind: Literal["test_shear"] = "test_shear"
    shear: float = 0.05

    def pack(self, norm):
        p = super().pack(norm)
        p[wind.I_KIND] = SHEAR
        p[wind.FIRST_WIND_PARAM] = self.shear * norm.time
        return p


@numba.njit
def shear_velocity(p, x, y, t):
    return p[0] + p[5] * y, p[1]


CHILD = textwrap.dedent("""
    import json, sys
    import numpy as np
    sys.path.insert(0, {here!r})
    import test_wind_kind_kernel as W
    from loiter import wind
    wind.register(wind.ComponentKind(W.SHEAR, "test_shear", W.ShearField, W.shear_velocity))
    from loiter import _kernels, engine
    out = {{}}
    kernels = {{}}
    for name, section in (("steady", {{}}), ("shear", {{"kind": "test_shear"}})):
        b = W.paper_batch(section)
        pre = b.pre
        k = engine.kernel_for(pre.tk, pre.ek, pre.lk, pre.width, pre.wk)
        n = b.n
        y0 = b.initial_states(np.arange(n))
        args = (pre.args(y0, b.run_ids, b.rows, stride=pre.n_steps + 1, early_stop=False),
                np.full((n, 1, engine.N_REC), np.nan), np.full((n, engine.N_MET), np.nan), np.zeros(n, np.int8))
        generic = b.run(early_stop=False, fixed_kinds=False)
        assert b.last_kernel == "generic"
        fixed = b.run(early_stop=False, fixed_kinds=True)
        assert b.last_kernel == "fixed_kinds"
        kernels[name] = (k, args)
        out[name] = dict(wk=pre.wk, ready=_kernels.is_ready(k, args),
                         chosen=_kernels.choose(pre.tk, pre.ek, pre.lk, 1.0, args, width=pre.width, wk=pre.wk) is k,
                         bitwise=bool(np.array_equal(generic[0], fixed[0], equal_nan=True)
                                      and np.array_equal(generic[1], fixed[1])),
                         met=generic[0].tolist(), status=generic[1].tolist())
    (k0, a0), (k1, a1) = kernels["steady"], kernels["shear"]
    out["distinct"] = k0 is not k1
    refused = []
    for k, a in ((k0, a1), (k1, a0)):  # each kernel refuses the other wind kind's runs
        try:
            k(*a)
            refused.append("")
        except ValueError as exc:
            refused.append(str(exc))
    out["refused"] = refused
    print(json.dumps(out))
""")


def paper_batch(wind_section: dict, n: int = 20) -> Batch:
    """The paper's loop (alpha = 30, the smooth law of [3]) in the wind field ``wind_section``."""
    fields = {"observer.alpha": 30.0, "run.dt": 0.01, "run.horizon": 20.0, "run.stride": 2000}
    if wind_section:
        fields["wind"] = wind_section
    sc = Scenario().replace(vehicle={"speed": 1.0, "turn_radius": 1.0},
                            guidance={"law": "smooth", "eps": 0.5, "a": -1.0}, **fields)
    rng = np.random.default_rng(5)
    return Batch(sc, rng.uniform(-5, 5, n), rng.uniform(-5, 5, n))


@pytest.fixture(scope="module")
def flown():
    child = subprocess.run([sys.executable, "-c", CHILD.format(here=str(HERE))], capture_output=True, text=True,
                           timeout=1800, env={**os.environ, "LOITER_BACKGROUND_COMPILE": "0"})
    assert child.returncode == 0, child.stderr[-3000:]
    return json.loads(child.stdout.strip().splitlines()[-1])


def test_two_wind_kinds_get_two_fixed_kinds_kernels(flown):
    """The kernel for the shear is not the still-air one, and once compiled the policy
    (``_kernels.choose``, keyed on the wind kind) picks each for its own runs."""
    assert flown["steady"]["wk"] == wind.STEADY and flown["shear"]["wk"] == SHEAR
    assert flown["distinct"]
    for name in ("steady", "shear"):
        assert flown[name]["ready"] and flown[name]["chosen"], name


def test_each_fixed_kinds_kernel_gives_the_generic_kernels_numbers_bitwise(flown):
    for name in ("steady", "shear"):
        assert flown[name]["bitwise"], name
    # the wind field is flown: the shear moves the metrics of every run
    steady, shear = np.array(flown["steady"]["met"]), np.array(flown["shear"]["met"])
    col = engine.MET_FIELDS.index("final_radius_error")
    assert np.all(np.abs(steady[:, col] - shear[:, col]) > 1e-6)


def test_a_fixed_kinds_kernel_refuses_runs_of_another_wind_kind(flown):
    assert all("component kinds" in msg for msg in flown["refused"]), flown["refused"]


def test_runargs_refuses_a_wind_row_of_another_kind():
    pre = Prepared(paper_batch({}).pre.scenario)
    y0, ids = pre.y0, np.arange(pre.y0.shape[0], dtype=np.int64)
    assert pre.args(y0, ids).wk == wind.STEADY
    other = pre.wind.copy()
    other[0, wind.I_KIND] = SHEAR
    with pytest.raises(ValueError, match="wind kind wk = 0"):
        pre.args(y0, ids, {"wind": other})
    assert pre.args(y0, ids, {"wind": other}, wk=SHEAR).wk == SHEAR


_KEY_CHILD = textwrap.dedent("""
    import sys
    import numba
    sys.path.insert(0, {here!r})
    import test_wind_kind_kernel as W
    from loiter import wind
    wind.register(wind.ComponentKind(W.SHEAR, "test_shear", W.ShearField, W.shear_velocity))
    if {second}:
        wind.register(wind.ComponentKind(W.SHEAR + 1, "test_shear_2", W.SecondShear, W.shear_velocity))
    print(numba.config.CACHE_DIR)
""")


class SecondShear(ShearField):
    """The same field under a second kind (for the cache-key test only)."""

    kind: Literal["test_shear_2"] = "test_shear_2"


def test_the_compiled_code_cache_is_keyed_on_which_components_are_registered():
    """Two processes that register different components from the same source file compile
    different dispatches, so they must not share a disk cache (one would load the other's dispatch
    and fly NaN for the kinds it lacks); the same registrations share one."""
    def cache_dir(second: bool) -> str:
        out = subprocess.run([sys.executable, "-c", _KEY_CHILD.format(here=str(HERE), second=second)],
                             capture_output=True, text=True, check=True, timeout=120)
        return out.stdout.strip().splitlines()[-1]

    one, both, again = cache_dir(False), cache_dir(True), cache_dir(False)
    assert "components-" in one and "components-" in both
    assert one != both
    assert one == again
