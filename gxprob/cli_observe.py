"""``gxprob observe``: a view of an object from a cloud file (``--viewpoint`` for a file without
normals, ``--segment`` to remove the table, a warning when the view looks like it holds the table),
a PointCloud2 of a ROS bag (``--rosbag BAG --topic T``, ``--frame`` through ``/tf_static``), a
depth image with its intrinsics file (``--depth D.png --intrinsics I.json``), or a simulated Kinect
view of a simulated object. :mod:`gxprob.cli` registers it on the app."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer
from rich.markup import escape

from gxprob.cli_common import CreateOption, KbOption, console
from gxprob.cli_common import open_kb as _open
from gxprob.cli_json import JsonOption, print_json
from gxprob.errors import ValidationError

if TYPE_CHECKING:
    from gxprob.geometry.pointcloud import PointCloud

__all__ = ["observe", "parse_viewpoint"]

RosbagOption = Annotated[
    Path | None,
    typer.Option(help="a ROS 1 .bag or ROS 2 bag (folder, .mcap, .db3) holding a PointCloud2"),
]
TopicOption = Annotated[str | None, typer.Option(help="the PointCloud2 topic of --rosbag")]
IndexOption = Annotated[
    int | None, typer.Option(help="which message of --topic (0: the first, -1: the last)")
]
TimeOption = Annotated[
    float | None, typer.Option(help="the message of --topic nearest this time (s from the start)")
]
FrameOption = Annotated[
    str | None, typer.Option(help="move the --rosbag cloud into this frame (by /tf_static)")
]
DepthOption = Annotated[
    Path | None,
    typer.Option(help="a 16-bit PNG depth image (mm) to back-project, with --intrinsics"),
]
IntrinsicsOption = Annotated[
    Path | None,
    typer.Option(help="the --depth camera's RealSense / Azure Kinect / open3d / ROS intrinsics"),
]
DepthScaleOption = Annotated[
    float | None,
    typer.Option(help="metres = raw / depth-scale for --depth (default: the file's, else 1000)"),
]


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


def _sensor_cloud(
    rosbag: Path | None, topic: str | None, index: int | None, time: float | None,
    frame: str | None, depth: Path | None, intrinsics: Path | None, depth_scale: float | None,
    announce: bool,
) -> PointCloud | None:  # fmt: skip
    """The cloud of --rosbag or --depth (None for neither), its viewpoint said on the console
    unless --viewpoint replaces it."""
    from gxprob.geometry.pointcloud import PointCloud

    if (rosbag is None) != (topic is None) or (depth is None) != (intrinsics is None):
        raise ValidationError("--rosbag takes --topic, and --depth takes --intrinsics")
    if rosbag is None and (index, time, frame) != (None, None, None):
        raise ValidationError("--index, --time and --frame apply to --rosbag")
    if depth is None and depth_scale is not None:
        raise ValidationError("--depth-scale applies to --depth")
    if rosbag is not None:
        cloud = PointCloud.from_rosbag(rosbag, topic, index=index, time=time, target_frame=frame)
        where = f"the origin of the cloud's frame{f', in {frame}' if frame else ''}"
    elif depth is not None:
        cloud = PointCloud.from_depth_file(depth, intrinsics, depth_scale=depth_scale)
        where = "the camera's origin, in the camera frame"
    else:
        return None
    if announce:
        vp = ", ".join(f"{v:.3f}" for v in cloud.viewpoint)
        console.print(f"{len(cloud)} points; normals face the sensor at ({vp}) m, {escape(where)}",
                      soft_wrap=True)  # fmt: skip
    return cloud


def _check_sources(
    source: list[str], simulated: int, sensed: int, segment: bool, viewpoint: str | None
) -> None:
    """One source of the view, and the arguments it takes."""
    if simulated > 1:
        raise ValidationError("give --sim or --ycb, not both")
    if simulated + sensed > 1:
        raise ValidationError("give one of --sim, --ycb, --rosbag and --depth")
    if simulated and (segment or viewpoint is not None):
        raise ValidationError(
            "--segment and --viewpoint apply to sensor data; a simulated view is the object's"
        )
    wanted = 1 if simulated or sensed else 2
    if len(source) != wanted:
        usage = (
            "observe NAME --sim box:0.06x0.06x0.12 | --ycb NAME | --rosbag BAG --topic T | "
            "--depth D.png --intrinsics I.json"
            if wanted == 1
            else "observe CLOUD NAME"
        )
        raise ValidationError(f"expected {wanted} argument(s), got {len(source)}; usage: {usage}")


def observe(
    source: Annotated[
        list[str],
        typer.Argument(
            metavar="[CLOUD] NAME",
            help="a .ply, .pcd, .xyz or .npz cloud and the object's name; only the name with "
            "--sim, --ycb, --rosbag or --depth",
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
            help="observe a simulated primitive: box:XxYxZ (extents) or cylinder:r=RADIUS,h=HEIGHT (m)"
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
            help="the sensor's position X,Y,Z (m) in the cloud's frame (--frame's for --rosbag), "
            "for a cloud without normals (its normals are estimated facing it)"
        ),
    ] = None,
    rosbag: RosbagOption = None,
    topic: TopicOption = None,
    index: IndexOption = None,
    time: TimeOption = None,
    frame: FrameOption = None,
    depth: DepthOption = None,
    intrinsics: IntrinsicsOption = None,
    depth_scale: DepthScaleOption = None,
    as_json: JsonOption = False,
) -> None:
    """Add a view of an object: a cloud file, a ROS bag's PointCloud2, a depth image, or a
    simulated Kinect view of a simulated object.

    A simulated object is remembered, so `gxprob plan NAME --execute` can run trials on it.
    """
    simulated = (sim is not None) + (ycb is not None)
    _check_sources(
        source, simulated, (rosbag is not None) + (depth is not None), segment, viewpoint
    )
    sensor = _sensor_cloud(rosbag, topic, index, time, frame, depth, intrinsics, depth_scale,
                           announce=viewpoint is None and not as_json)  # fmt: skip
    warnings: list[str] = []
    with _open(kb, create=create, teaches=True) as base:
        if simulated:
            from gxprob import cli_sim

            spec = cli_sim.parse_shape(sim) if sim is not None else cli_sim.ycb_spec(ycb, ycb_dir)
            record = cli_sim.observe_simulated(base, spec, source[0], seed=seed, azimuth=azimuth)
        else:
            record = _observe_cloud(base, source, sensor, viewpoint, segment, warnings)
        for warning in [] if as_json else warnings:
            console.print(f"[yellow]warning:[/] {escape(warning)}", soft_wrap=True)
        if as_json:
            print_json({"id": record.id, "name": record.name, "views": record.n_views,
                        "length": record.length, "attributes": record.attributes,
                        "warnings": warnings})  # fmt: skip
            return
        values = {k: [round(float(x), 3) for x in v] for k, v in record.attributes.items()}
        console.print(
            f"[bold]{escape(record.name)}[/] (id {record.id}, {record.n_views} views): "
            f"{escape(str(values))}"
        )


def _observe_cloud(
    base: Any, source: list[str], sensor: PointCloud | None, viewpoint: str | None,
    segment: bool, warnings: list[str],
) -> Any:  # fmt: skip
    """Observe the cloud of a file (or ``sensor``'s); a view that looks like it holds its table
    adds a warning to ``warnings`` naming the fix."""
    from gxprob.geometry.pointcloud import PointCloud
    from gxprob.geometry.segmentation import support_warning

    raw = PointCloud.from_file(Path(source[0])) if sensor is None else sensor
    cloud = _with_viewpoint(raw, viewpoint)
    warning = None if segment else support_warning(cloud)
    record = base.observe(cloud, source[-1], segment=segment)
    if warning is not None:
        warnings.append(
            f"{warning}; observe it again with --segment (under a new name) to remove the table"
        )
    return record
