"""``gxprob observe``: a view of an object from a cloud file (``--viewpoint`` for a file without
normals, ``--segment`` to remove the table, a warning when the view looks like it holds the table)
or a simulated Kinect view of a simulated object. :mod:`gxprob.cli` registers it on the app."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from rich.markup import escape

from gxprob.cli_common import CreateOption, KbOption, console
from gxprob.cli_common import open_kb as _open
from gxprob.errors import ValidationError

if TYPE_CHECKING:
    from gxprob.geometry.pointcloud import PointCloud

__all__ = ["observe", "parse_viewpoint"]


def parse_viewpoint(text: str) -> tuple[float, float, float]:
    """``"X,Y,Z"`` (m) as three finite floats, or a ValidationError phrased for the CLI."""
    import math

    parts = [p.strip() for p in str(text).split(",")]
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        values = ()
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise ValidationError(
            f"--viewpoint takes the sensor's position as X,Y,Z in metres (e.g. 0,0,0 for a "
            f"camera-frame cloud), got {text!r}"
        )
    return values  # type: ignore[return-value]


def _with_viewpoint(cloud: PointCloud, viewpoint: str | None) -> PointCloud:
    from gxprob.geometry.pointcloud import PointCloud

    if viewpoint is None:
        if not cloud.has_normals and cloud.viewpoint is None:
            raise ValidationError(
                "the cloud file has neither normals nor the sensor's position; give --viewpoint "
                "X,Y,Z (where the sensor was, in the file's frame: 0,0,0 for a camera-frame cloud)"
            )
        return cloud
    normals = cloud.normals if cloud.has_normals else None
    return PointCloud(cloud.points, normals, viewpoint=parse_viewpoint(viewpoint))


def observe(
    source: Annotated[
        list[str],
        typer.Argument(
            metavar="[CLOUD] NAME",
            help="a .ply, .pcd, .xyz or .npz cloud and the object's name; only the name with "
            "--sim or --ycb",
        ),
    ],
    kb: KbOption = "gxprob.sqlite",
    create: CreateOption = False,
    segment: Annotated[
        bool, typer.Option(help="remove the table plane, keep the largest cluster")
    ] = False,
    sim: Annotated[
        str | None,
        typer.Option(
            help="observe a simulated primitive: box:XxYxZ or cylinder:DIAMETERxHEIGHT (m)"
        ),
    ] = None,
    ycb: Annotated[
        str | None, typer.Option(help="observe a simulated YCB object (mustard_bottle, ...)")
    ] = None,
    ycb_dir: Annotated[
        Path | None, typer.Option(help="folder of the YCB objects", envvar="GXPROB_YCB")
    ] = None,
    azimuth: Annotated[
        float, typer.Option(help="simulated camera azimuth about the object (deg)")
    ] = 0.0,
    seed: Annotated[int, typer.Option(help="seed of the simulated depth noise")] = 0,
    viewpoint: Annotated[
        str | None,
        typer.Option(
            help="the sensor's position X,Y,Z (m) in the cloud file's frame, for a cloud without "
            "normals (its normals are estimated facing it)"
        ),
    ] = None,
) -> None:
    """Add a view of an object: a cloud file, or a simulated Kinect view of a simulated object.

    A simulated object is remembered, so `gxprob plan NAME --execute` can run trials on it.
    """
    simulated = (sim is not None) + (ycb is not None)
    if simulated > 1:
        raise ValidationError("give --sim or --ycb, not both")
    if simulated and (segment or viewpoint is not None):
        raise ValidationError(
            "--segment and --viewpoint apply to cloud files; a simulated view is the object's"
        )
    wanted = 1 if simulated else 2
    if len(source) != wanted:
        usage = (
            "observe NAME --sim box:0.06x0.06x0.12 | --ycb NAME"
            if simulated
            else "observe CLOUD NAME"
        )
        raise ValidationError(f"expected {wanted} argument(s), got {len(source)}; usage: {usage}")
    with _open(kb, create=create, teaches=True) as base:
        if simulated:
            from gxprob import cli_sim

            spec = cli_sim.parse_shape(sim) if sim is not None else cli_sim.ycb_spec(ycb, ycb_dir)
            record = cli_sim.observe_simulated(base, spec, source[0], seed=seed, azimuth=azimuth)
        else:
            from gxprob.geometry.pointcloud import PointCloud
            from gxprob.geometry.segmentation import support_warning

            cloud = _with_viewpoint(PointCloud.from_file(Path(source[0])), viewpoint)
            warning = None if segment else support_warning(cloud)
            record = base.observe(cloud, source[1], segment=segment)
            if warning is not None:
                console.print(f"[yellow]warning:[/] {escape(warning)}; observe it again with "
                              "--segment (under a new name) to remove the table", soft_wrap=True)  # fmt: skip
        values = {k: [round(float(x), 3) for x in v] for k, v in record.attributes.items()}
        console.print(
            f"[bold]{escape(record.name)}[/] (id {record.id}, {record.n_views} views): "
            f"{escape(str(values))}"
        )
