"""A ROS 2 node that plans grasps through ``gxprob serve`` (an example: not run by the tests).

It subscribes to a ``sensor_msgs/PointCloud2`` topic of the object alone (or of a scene, with
``segment:=true``), sends the newest cloud once a period to the service's ``/observe`` as CDR bytes,
asks ``/plan`` for grasps for a task, and publishes them best first as a
``geometry_msgs/PoseArray`` in the cloud's frame. Record the outcome of an executed grasp with
:func:`record_trial`. Only the standard library speaks HTTP here (no extra package on the robot).

Run, with a server on the robot (``gxprob serve --kb robot.sqlite --token-file TOKEN``)::

    python3 ros2_client.py --ros-args -p token_file:=TOKEN -p object:=mug -p task:=pour \\
        -r cloud:=/camera/depth/points

The cloud must be in the frame the knowledge base's views are in (the service's ``"world"``): a
camera-frame cloud is fine when every view of the object comes from that camera; otherwise
transform it to a fixed frame (``base_link``) first, e.g. with ``tf2_sensor_msgs``.
"""

from __future__ import annotations

import json
import urllib.error
import urllib.parse
import urllib.request
from pathlib import Path
from typing import Any

import rclpy
from geometry_msgs.msg import Pose, PoseArray
from rclpy.node import Node
from rclpy.serialization import serialize_message
from sensor_msgs.msg import PointCloud2


class GxprobClient:
    """The service's HTTP API: JSON in and out, the bearer token on every request."""

    def __init__(self, url: str, token: str, timeout: float = 30.0) -> None:
        self.url = url.rstrip("/")
        self.headers = {"Authorization": f"Bearer {token}"}
        self.timeout = timeout

    def _call(self, method: str, path: str, body: bytes | None = None, kind: str = "") -> Any:
        headers = dict(self.headers, **({"Content-Type": kind} if kind else {}))
        request = urllib.request.Request(self.url + path, body, headers, method=method)
        try:
            with urllib.request.urlopen(request, timeout=self.timeout) as answer:
                return json.loads(answer.read())
        except urllib.error.HTTPError as exc:  # the service answers {"error", "message"}
            found = json.loads(exc.read() or b"{}")
            raise RuntimeError(f"{exc.code} {found.get('error')}: {found.get('message')}") from exc

    def observe(self, cloud: PointCloud2, name: str, segment: bool = False) -> dict[str, Any]:
        query = urllib.parse.urlencode(
            {"name": name, "format": "pointcloud2", "segment": str(segment).lower()}
        )
        data = bytes(serialize_message(cloud))
        return self._call("POST", f"/observe?{query}", data, "application/octet-stream")

    def plan(self, name: str, task: str | None, k: int = 5, budget_ms: float = 500.0) -> Any:
        body = {"object": name, "task": task, "k": k, "budget_ms": budget_ms}
        return self._call("POST", "/plan", json.dumps(body).encode(), "application/json")

    def record_trial(self, name: str, task: str, grasp: dict[str, Any], success: bool) -> Any:
        """Report an executed plan's grasp: its provenance makes the trial evidence."""
        body = {
            "object": name,
            "task": task,
            "success": success,
            "pose": {"position": grasp["position"], "quaternion_xyzw": grasp["quaternion_xyzw"]},
            "provenance": grasp["provenance"],
        }
        return self._call("POST", "/record_trial", json.dumps(body).encode(), "application/json")


class GraspPlanner(Node):
    """Cloud in, grasps out: ``cloud`` (PointCloud2) -> ``grasps`` (PoseArray, best first)."""

    def __init__(self) -> None:
        super().__init__("gxprob_grasp_planner")
        url = self.declare_parameter("url", "http://127.0.0.1:8000").value
        token_file = self.declare_parameter("token_file", "gxprob.token").value
        self.object = self.declare_parameter("object", "object").value
        self.task = self.declare_parameter("task", "").value or None
        self.segment = bool(self.declare_parameter("segment", False).value)
        period = float(self.declare_parameter("period_s", 2.0).value)
        token = Path(token_file).read_text().strip().splitlines()[0]
        self.service = GxprobClient(url, token)
        self.latest: PointCloud2 | None = None
        self.plans: list[dict[str, Any]] = []
        self.create_subscription(PointCloud2, "cloud", self._keep, 1)
        self.publisher = self.create_publisher(PoseArray, "grasps", 1)
        self.create_timer(period, self._plan)

    def _keep(self, msg: PointCloud2) -> None:
        self.latest = msg

    def _plan(self) -> None:
        msg, self.latest = self.latest, None
        if msg is None:
            return
        try:
            seen = self.service.observe(msg, self.object, self.segment)
            for warning in seen["warnings"]:
                self.get_logger().warning(warning)
            plan = self.service.plan(self.object, self.task)
        except (RuntimeError, OSError) as exc:  # a refused request or no server: say, go on
            self.get_logger().error(str(exc))
            return
        self.plans = plan["grasps"]
        out = PoseArray()
        out.header = msg.header  # the poses are in the frame of the views (the cloud's)
        for g in self.plans:
            pose = Pose()
            pose.position.x, pose.position.y, pose.position.z = g["position"]
            q = g["quaternion_xyzw"]
            pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = q
            out.poses.append(pose)
        self.publisher.publish(out)
        self.get_logger().info(
            f"{len(self.plans)} grasps on {self.object} for {self.task or '(no task)'}"
        )


def main() -> None:
    rclpy.init()
    node = GraspPlanner()
    try:
        rclpy.spin(node)
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.shutdown()


if __name__ == "__main__":
    main()
