"""Basins of attraction of the coupled loop against the observer gain α — the numerical face of the
paper's Theorem 1 (semi-global: for any compact set of starts, a large enough α converges).

For a grid of reduced starts ``(x~0, y~0)`` in ``[-L, L]²`` (the estimate starts at the scenario's
``[estimate]``, by default ``(ρ0², 0, 0)``) and a list of α, every run is flown to the horizon
(stopping early once it has stayed on the loiter for one revolution) and marked converged or not.
The tolerance defaults to 15 % of the loiter radius: the law of [3] converges like ``1/ln t`` near
the circle (docs/theory.md §4), so a 1 % band is out of reach of any practical horizon.
"""

from __future__ import annotations

import math

import numpy as np
import xarray as xr
from pydantic import Field, field_validator

from ..engine import layout
from ..engine.kernels import FIXED_KINDS_MIN_WORK
from .._config import Frozen
from ..batch import Batch
from ..scenario import Scenario, scenario_from_dict

_KEEP = ("settle_time", "final_radius_error", "final_reduced_distance", "final_err_norm", "t_end", "dt_used")


class BasinSpec(Frozen):
    """A basin sweep: base scenario (TOML text), α list, grid of starts, horizon and tolerance."""

    scenario_toml: str = Field(default_factory=lambda: Scenario().to_toml())
    alphas: list[float] = Field(default=[0.1, 1.0, 3.0, 30.0], min_length=1)
    extent: float = Field(10.0, gt=0.0, allow_inf_nan=False)
    n: int = Field(41, ge=2, le=2001)
    horizon_norm: float = Field(300.0, gt=0.0, allow_inf_nan=False)
    tolerance: float = Field(0.15, gt=0.0, lt=1.0)
    chunk_size: int = Field(2048, ge=1)

    @field_validator("alphas")
    @classmethod
    def _positive(cls, v):
        if any(not (a > 0 and math.isfinite(a)) for a in v):
            raise ValueError("every alpha must be a finite number > 0")
        return v

    # --- the sweep protocol ---------------------------------------------------------------------
    @property
    def scenario(self) -> Scenario:
        import tomllib

        base = scenario_from_dict(tomllib.loads(self.scenario_toml))
        return base.replace(**{"run.horizon": self.horizon_norm * base.normalisation().time,
                               "run.tolerance": self.tolerance,
                               "observer.alpha": float(self.alphas[0])})

    @property
    def n_runs(self) -> int:
        return len(self.alphas) * self.n * self.n

    @property
    def n_chunks(self) -> int:
        return -(-self.n_runs // self.chunk_size)

    def grid(self) -> np.ndarray:
        return np.linspace(-self.extent, self.extent, self.n)

    def runs(self, ids: np.ndarray):
        """``(alpha, xt0, yt0)`` of the global run ids (order: alpha, then y~0, then x~0)."""
        g = self.grid()
        a, rest = np.divmod(ids, self.n * self.n)
        iy, ix = np.divmod(rest, self.n)
        return np.asarray(self.alphas)[a], g[ix], g[iy]

    def compute_chunk(self, index: int) -> xr.Dataset:
        ids = np.arange(index * self.chunk_size, min((index + 1) * self.chunk_size, self.n_runs))
        alpha, xt0, yt0 = self.runs(ids)
        batch = Batch(self.scenario, xt0, yt0, fields={"observer.alpha": alpha}, run_ids=ids)
        # a large sweep compiles the kernel for its kinds whatever the chunk's size; a small one leaves
        # it to the policy (loiter._kernels; the numbers are the same either way)
        met, status = batch.run(fixed_kinds=True if self.n_runs * batch.pre.n_steps >= FIXED_KINDS_MIN_WORK else None)
        data = {"status": ("run", status)}  # the engine's metrics are normalised (R, R/v)
        for name in _KEEP:
            data[name] = ("run", met[:, layout.MET_FIELDS.index(name)])
        return xr.Dataset(data, coords={"run": ids, "alpha": ("run", alpha), "xt0": ("run", xt0),
                                        "yt0": ("run", yt0)})

    def finalize(self, ds: xr.Dataset) -> xr.Dataset:
        n, na = self.n, len(self.alphas)
        shape = (na, n, n)
        g = self.grid()
        out = xr.Dataset(coords={"alpha": self.alphas, "yt0": g, "xt0": g})
        dims = ("alpha", "yt0", "xt0")
        status = ds["status"].values.reshape(shape)
        out["status"] = (dims, status, ds["status"].attrs)
        out["converged"] = (dims, status == layout.CONVERGED)
        for name in _KEEP:
            out[name] = (dims, ds[name].values.reshape(shape), {"units": "R/v" if "time" in name or name in ("t_end", "dt_used") else "R"})
        conv = out["converged"]
        out["basin_fraction"] = ("alpha", conv.mean(dim=("yt0", "xt0")).values)
        st = np.where(status == layout.CONVERGED, out["settle_time"].values, np.nan)
        out["median_settle_time"] = ("alpha", np.array([np.nanmedian(s) if np.isfinite(s).any() else np.nan
                                                        for s in st]), {"units": "R/v"})
        out.attrs.update({"extent": self.extent, "horizon_norm": self.horizon_norm, "tolerance": self.tolerance,
                          "scenario_toml": self.scenario_toml})
        return out
