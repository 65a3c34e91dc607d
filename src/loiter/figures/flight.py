"""The flight figure in the layout of the paper's Figures 2–4.

Top left: the drone's path in the plane (metres) with the target's path and the loiter circle.
Top right: the reduced state ``(x~, y~)`` (eq. 4) and its estimate ``(ẑ2, ẑ3)`` with the loiter
point. Bottom: the observer error ``|ẑ - z|`` and the distance to the loiter circle against time.
"""

from __future__ import annotations

import os
import pickle
import threading
import traceback
from pathlib import Path
from types import SimpleNamespace
from typing import TYPE_CHECKING

import numpy as np

from .._io import atomic_write

if TYPE_CHECKING:
    from matplotlib.figure import Figure


#: the variables of a result the figure draws (one run's rows)
_DRAWN = ("x", "y", "target_x", "target_y", "xt", "yt", "err_norm", "circle_dist")
#: the result's attributes it reads
_ATTRS = ("loiter_radius_m", "direction", "tolerance", "title")


def flight_arrays(ds, run: int = 0) -> SimpleNamespace:
    """What :func:`plot_flight` draws of run ``run`` of a :func:`loiter.simulate` result: numpy
    arrays and attributes only (no xarray needed to draw them, e.g. in another process)."""
    if isinstance(ds, SimpleNamespace):
        return ds
    n = ds.sizes["run"]
    if not -n <= run < n:
        raise IndexError(f"run {run} is out of range: the result has {n} run(s)")
    comp = [str(c) for c in ds["component"].values]
    zhat = ds["zhat"].values[run]
    return SimpleNamespace(**{k: ds[k].values[run] for k in _DRAWN}, zhat2=zhat[:, comp.index("z2")],
                           zhat3=zhat[:, comp.index("z3")], time=ds["time"].values,
                           attrs={k: ds.attrs[k] for k in _ATTRS if k in ds.attrs})


def plot_flight(ds, run: int = 0, title: str | None = None) -> Figure:
    """A :class:`matplotlib.figure.Figure` of run ``run`` of a :func:`loiter.simulate` result (or of
    its :func:`flight_arrays`)."""
    from matplotlib.figure import Figure

    d = flight_arrays(ds, run)
    attrs = d.attrs
    R = float(attrs["loiter_radius_m"])
    sigma = 1.0 if attrs.get("direction", "ccw") == "ccw" else -1.0
    # fixed margins for this one size: a constrained layout lays the figure out by drawing it, which
    # was 60 % of the figure's time (and a third of a warm `loiter simulate`)
    fig = Figure(figsize=(12, 8.5))
    gs = fig.add_gridspec(2, 2, height_ratios=[1.6, 1], left=0.085, right=0.985, bottom=0.065, top=0.925,
                          wspace=0.22, hspace=0.22)
    ax = fig.add_subplot(gs[0, 0])
    ax.plot(d.x, d.y, lw=1.0, color="C0", label="drone")
    ax.plot(d.x[0], d.y[0], "o", color="C0", ms=5)
    tx, ty = d.target_x, d.target_y
    moving = np.nanmax(np.hypot(tx - tx[0], ty - ty[0])) > 1e-9 * R
    if moving:
        ax.plot(tx, ty, "--", lw=1.0, color="C3", label="target")
    last = np.flatnonzero(np.isfinite(tx))[-1]
    ang = np.linspace(0, 2 * np.pi, 361)
    ax.plot(tx[last] + R * np.cos(ang), ty[last] + R * np.sin(ang), ":", color="k", lw=1.0,
            label=f"loiter circle (R = {R:.0f} m)")
    ax.plot(tx[last], ty[last], "x", color="C3", ms=8, mew=2)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.set_title("drone in the plane (eq. 1)")
    ax.legend(loc="best", fontsize=8)

    ax = fig.add_subplot(gs[0, 1])
    ax.plot(d.xt, d.yt, lw=1.0, color="C0", label="true (x~, y~)")
    ax.plot(d.zhat2, d.zhat3, lw=1.0, color="C1", alpha=0.8,
            label="estimate (ẑ2, ẑ3)")
    ax.plot(d.xt[0], d.yt[0], "o", color="C0", ms=5)
    ax.plot(0, -sigma, "*", color="k", ms=12, label="loiter point")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x~ [R]")
    ax.set_ylabel("y~ [R]")
    ax.set_title("reduced state and its estimate (eqs. 4, 8)")
    ax.legend(loc="best", fontsize=8)

    t = d.time
    ax = fig.add_subplot(gs[1, 0])
    err = d.err_norm
    if np.any(np.isfinite(err)):
        ax.semilogy(t, np.maximum(err, 1e-16), color="C1")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("|ẑ - z| (normalised)")
    ax.set_title("observer error")
    ax.grid(True, which="both", alpha=0.3)

    ax = fig.add_subplot(gs[1, 1])
    ax.semilogy(t, np.maximum(np.abs(d.circle_dist), 1e-6), color="C0", label="|range - R|")
    ax.axhline(float(attrs.get("tolerance", 0.01)) * R, color="k", ls=":", lw=1,
               label=f"{100 * float(attrs.get('tolerance', 0.01)):g} % of R")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("distance to the loiter circle [m]")
    ax.set_title("loiter error")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.suptitle(title or attrs.get("title", "loiter"))
    return fig


def save_flight(ds, out_dir: str | Path, stem: str = "flight", run: int = 0) -> Path:
    """Write the flight figure as PNG into ``out_dir`` and return its path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{stem}.png"
    fig = plot_flight(ds, run)
    return atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=110))


class FlightFigureProcess:
    """The flight figure drawn in a forked process, on the other core: :func:`save_flight` there,
    the same figure and file.

    Importing matplotlib and drawing are 1.4 s of a warm ``loiter simulate``'s 3.4 s of CPU
    (``benchmarks/startup.py --phases``); started first, the child imports matplotlib while this
    process imports the engine and simulates, then draws while this process writes the netCDF
    file and prints the summary. What the figure draws (:func:`flight_arrays`: numpy arrays, so the
    child needs no xarray) goes to it pickled through a pipe (from a thread: the child may still be
    importing). :meth:`wait` returns the figure's path or
    raises ``RuntimeError`` with the child's error; :meth:`cancel` ends the child without a figure.

    Start it where no other thread runs, a command's start (:meth:`start`, which gives None where
    :meth:`available` says no: then draw in-process with :func:`save_flight`).
    """

    def __init__(self, out_dir: str | Path, stem: str = "flight", run: int = 0):
        r_data, w_data = os.pipe()
        r_done, w_done = os.pipe()
        pid = os.fork()
        if pid == 0:  # the child: never returns
            status = 1
            try:
                os.close(w_data)
                os.close(r_done)
                status = _child(r_data, w_done, Path(out_dir), stem, run)
            finally:
                os._exit(status)
        os.close(r_data)
        os.close(w_done)
        self.pid, self._w_data, self._r_done, self.run = pid, w_data, r_done, run
        self._sender = None

    @staticmethod
    def available() -> bool:
        """Whether a process can be forked here: a platform that forks, and no other Python thread
        running (a forked child has only the forking thread; one holding a lock would hang it)."""
        return hasattr(os, "fork") and threading.active_count() == 1

    @classmethod
    def start(cls, out_dir: str | Path, stem: str = "flight", run: int = 0):
        """A started drawer, or None where :meth:`available` says no (draw in-process then)."""
        return cls(out_dir, stem, run) if cls.available() else None

    def draw(self, ds) -> None:
        """Send ``ds`` to the child (returns at once; the child draws when it has it)."""
        data = pickle.dumps(flight_arrays(ds, self.run), protocol=pickle.HIGHEST_PROTOCOL)

        def send():
            try:
                with os.fdopen(self._w_data, "wb") as f:
                    f.write(data)
            except OSError:  # the child is gone: wait() reports its error
                pass

        self._sender = threading.Thread(target=send, daemon=True)
        self._sender.start()

    def wait(self) -> Path:
        """The path of the figure the child wrote, once it has (``RuntimeError``: its error)."""
        if self._sender is None:
            raise RuntimeError("FlightFigureProcess.wait: draw() was not called")
        self._sender.join()
        with os.fdopen(self._r_done, "rb") as f:
            said = f.read().decode("utf-8", "replace")
        _, code = os.waitpid(self.pid, 0)
        if code == 0 and said.startswith("ok "):
            return Path(said[3:])
        raise RuntimeError(f"the flight figure was not drawn: {said.strip() or f'exit status {code}'}")

    def cancel(self) -> None:
        """End the child without a figure (no data sent: it exits at once)."""
        if self._sender is None:
            os.close(self._w_data)
        else:
            self._sender.join()
        os.close(self._r_done)
        os.waitpid(self.pid, 0)


def _child(r_data: int, w_done: int, out_dir: Path, stem: str, run: int) -> int:
    """The forked drawer: import matplotlib's figure and Agg backend, read the pickled dataset,
    :func:`save_flight`; reports ``ok PATH`` or the error on ``w_done``."""
    with os.fdopen(w_done, "wb") as done:
        try:
            import matplotlib.backends.backend_agg  # savefig's backend, imported before the data comes
            import matplotlib.figure  # noqa: F401 -- what plot_flight imports

            with os.fdopen(r_data, "rb") as f:
                data = f.read()
            if not data:  # cancelled
                return 0
            path = save_flight(pickle.loads(data), out_dir, stem, run)
            done.write(f"ok {path}".encode())
            return 0
        except BaseException as exc:  # noqa: BLE001 -- reported to the parent, which raises
            last = traceback.format_exception_only(type(exc), exc)[-1].strip()
            done.write(last.encode())
            return 1
