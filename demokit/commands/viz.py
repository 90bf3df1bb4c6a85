"""``demokit viz PATH``: a Rerun recording of a dataset (``--out FILE.rrd``), or ``--serve`` to a browser."""

from __future__ import annotations

import click

from demokit.cli_util import force_option, out_file_option, summary


@click.command("viz")
@click.argument("path", type=click.Path())
@click.option("--episodes", "spec", default=None, help="Episode ids, e.g. '0-9,12' (default: all).")
@out_file_option(
    help="Recording to write (.rrd; default: audits/<dataset>.rrd in a workspace, else ./<dataset>.rrd)."
)
@click.option("--serve", is_flag=True, help="Serve to a browser viewer instead of (or besides) a file.")
@click.option(
    "--web-port",
    type=click.IntRange(1, 65535),
    default=9090,
    show_default=True,
    help="Web viewer port with --serve.",
)
@click.option(
    "--grpc-port",
    type=click.IntRange(1, 65535),
    default=9876,
    show_default=True,
    help="Data server port with --serve.",
)
@force_option
def command(
    path: str, spec: str | None, out: str | None, serve: bool, web_port: int, grpc_port: int, force: bool
) -> None:
    """Write a Rerun recording of the dataset PATH (ManiSkill .h5, LeRobot or zarr export)."""
    from demokit import viz
    from demokit.resolve.viz import recording_out

    if out or not serve:
        r = viz.write_recording(path, out=recording_out(path, out), episodes=spec, force=force)
        summary(
            f"viz: {r.episodes} episodes, {r.frames} frames, {r.entities} series, "
            f"{r.findings} findings -> {r.out} (open with: rerun {r.out})"
        )
    if serve:
        viz.serve(
            path, episodes=spec, web_port=web_port, grpc_port=grpc_port,
            on_ready=lambda r: summary(f"viz: serving {r.episodes} episodes at {r.url} (Ctrl-C to stop)"),
        )  # fmt: skip
