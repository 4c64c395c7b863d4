"""``formation animate``: the swarm moving with its leader, as a GIF or an MP4."""

from __future__ import annotations

import time
from pathlib import Path

import click

from formation.cli.common import FiniteFloat, NumberList, echo_json, load, scenario_argument, set_option


@click.command()
@scenario_argument
@click.option("--design", "designs", type=NumberList(), multiple=True,
              help="Raw design vector (default: the scenario's initial point); give it twice to "
                   "overlay a second design.")
@set_option
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True,
              metavar="FILE.gif|FILE.mp4", help="The animation; .gif needs nothing more, .mp4 needs ffmpeg.")
@click.option("--fps", type=click.IntRange(min=1, max=60), default=12, show_default=True,
              help="Frames per second of the file.")
@click.option("--frames", type=click.IntRange(min=2, max=2000), default=120, show_default=True,
              help="Largest number of frames, spread evenly over the run.")
@click.option("--trail", type=FiniteFloat(min=0.0), default=20.0, show_default=True,
              help="Length of each agent's trail, s.")
@click.option("--json", "as_json", is_flag=True, help="Print what was written as one JSON object.")
def animate(scenario, designs, overrides, out, fps, frames, trail, as_json):
    """Animate SCENARIO: agents, trails, safety radii, obstacles, gain mode and settling error.

    \b
    Examples:
      formation animate paper --design 24.0777,0.0021,66.2946,16.8299,22.0434,50.8013 --out fmincon.gif
      formation animate paper --design 20,30,50,20,30,50 \\
        --design 24.0777,0.0021,66.2946,16.8299,22.0434,50.8013 --frames 80 --out initial-vs-fmincon.gif
    """
    from formation.api import simulate
    from formation.cli.progress import Progress, stage
    from formation.cli.common import design_labels
    from formation.errors import DesignError
    from formation.figures.animation import animate as write_animation
    from formation.figures.animation import check_output

    check_output(out)                       # a missing ffmpeg fails before simulating
    if len(designs) > 2:
        raise DesignError(f"--design: expected at most two designs to overlay, got {len(designs)}")
    loaded = load(scenario, overrides)
    chosen = [list(d) for d in designs] or [loaded.design.initial.tolist()]
    with stage(f"animate: simulating {len(chosen)} design{'s' * (len(chosen) > 1)}"):
        result = simulate(loaded, chosen, record=True)
    labels = design_labels(loaded, chosen)
    drawn = min(frames, max(len(t.time) for t in result.traces))
    start = time.perf_counter()
    with Progress(drawn, "animate: frames") as progress:
        write_animation(loaded, result.traces, labels, out, fps=fps, frames=frames, trail=trail,
                        progress=progress.step)
    report = {"scenario": loaded.name, "out": str(out), "labels": labels, "frames": drawn, "fps": fps,
              "settling_time": [result.row(i)["settling_time"] for i in range(len(chosen))],
              "render_time": time.perf_counter() - start}
    if as_json:
        echo_json(report)
    else:
        click.echo(f"written {out}: {report['frames']} frames at {fps} fps "
                   f"({', '.join(labels)}), rendered in {report['render_time']:.1f} s")
