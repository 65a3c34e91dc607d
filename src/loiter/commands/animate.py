"""``loiter animate``: a GIF of a flight written by ``loiter simulate`` (see :mod:`loiter.figures.animate`)."""

from __future__ import annotations

from pathlib import Path

import click

from ._common import TIME, OutDir, verbosity_options, wrote


@click.command(name="animate")
@click.argument("result", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--out", "out", type=click.Path(path_type=Path), default=None, metavar="FILE.gif",
              help="GIF to write (default: flight.gif beside RESULT).")
@click.option("--force", is_flag=True, help="Replace --out if it exists.")
@click.option("--fps", type=click.IntRange(1, 60), default=15, show_default=True, help="Frames per second.")
@click.option("--frames", type=click.IntRange(2, 5000), default=None,
              help="Number of frames spread evenly over the flight (default 120).")
@click.option("--stride", type=click.IntRange(1), default=None,
              help="Instead of --frames: one frame every STRIDE recorded samples.")
@click.option("--run", "run", type=click.IntRange(0), default=0, show_default=True,
              help="Index of the run to animate (a result may hold a batch of starts).")
@click.option("--trail", "trail", type=TIME, default=None,
              help="Length of the drawn trail ('60 s', '2 min', '12 R/v'; a bare number is seconds; "
                   "default: two loiter revolutions).")
@click.option("--dpi", type=click.IntRange(30, 300), default=80, show_default=True,
              help="Resolution of the 10 x 4.6 inch frames.")
@verbosity_options
def command(result, out, force, fps, frames, stride, run, trail, dpi):
    """Write a GIF of the flight in RESULT (a result.nc of `loiter simulate`).

    Left: the drone with a trail and its heading, the (moving) target, the loiter circle about it
    and the drone position implied by the observer's estimate. Right: the reduced plane (x~, y~)
    with the estimate (ẑ2, ẑ3) and the loiter point. Encoded by Pillow (no ffmpeg needed).
    """
    from ..errors import ConfigError

    if frames is not None and stride is not None:
        raise ConfigError("--frames / --stride: give either --frames or --stride, not both")
    out = out or result.with_name("flight.gif")
    guard = OutDir(out, force=force, file=True, suffixes=(".gif",))
    from ..figures.animate import open_flight

    ds = open_flight(result)  # refuses what is not a loiter result before anything is drawn
    trail_s = None if trail is None else trail.seconds(float(ds.attrs["time_scale_s"]))
    with guard:
        from ..figures.animate import animate_flight

        path = animate_flight(ds, out, run=run, fps=fps, frames=frames, stride=stride, trail_s=trail_s, dpi=dpi)
    wrote(path)
