"""The ROS 2 recognition node: colour + depth + camera_info in, state-action results out.

``sanet ros2 run MODEL`` starts it. It subscribes to the colour, depth and camera_info
topics with the sensor-data QoS profile at keep-last 1, pairs colour and depth by header
stamp (the nearest within ``slop`` seconds), keeps every ``frame_stride``-th pair (the
rate the model was trained at) and hands it to a worker thread running the
:class:`~sanet.runtime.stream.StreamRuntime`. The hand-over holds one pair: a pair that
arrives while recognition is busy replaces the waiting one (counted in ``dropped``), so
a camera faster than recognition never builds a backlog and the results stay fresh.

Per processed frame it publishes the ``sanet.result/1`` JSON (one std_msgs/String, see
:mod:`sanet.runtime.schema`; ``age_ms`` is stamp-to-publish latency, ``dropped`` the
pairs skipped so far), a visualization_msgs/MarkerArray (:mod:`.markers`) and, for a
sanet+ model, one nav_msgs/Odometry per expert on ``odometry_topic`` (:mod:`.odometry`:
the track's filtered pose and velocity with their covariances, ``child_frame_id``
``{expert_frame_prefix}{track_id}``).

It never stops on bad input: a wrong encoding, a frame of the wrong size or with no
valid depth is logged (at most every ``warn_period`` seconds per kind) and skipped; a
topic silent for ``silence`` seconds is reported once and again when it comes back;
after a gap longer than ``max_gap`` the tracks restart, so t-2, t-1, t never span it.
Parameters are ROS parameters (``--ros-args -p frame_stride:=10``) with the CLI's values
as defaults. The camera's calibration is K from camera_info plus ``T_world_camera`` from
the ``calibration`` JSON file (a camera.json, or an object with that key). A calibrated
model (sanet+, the default of ``sanet train``) needs both: the node refuses to start
without ``calibration``, and skips frames (saying so) until the first camera_info.
"""

from __future__ import annotations

import faulthandler
import json
import sys
import threading
import time
from collections import deque
from dataclasses import asdict, dataclass
from pathlib import Path

from sanet.data.format import CameraInfo, read_png
from sanet.runtime.ros2.convert import EncodingError, image_to_depth, image_to_rgb, intrinsics
from sanet.runtime.schema import frame_message
from sanet.runtime.sources import read_calibration
from sanet.runtime.stream import FrameError, RuntimeConfig, StreamRuntime


@dataclass(frozen=True)
class NodeConfig:
    """The node's parameters (each one a ROS parameter of the same name)."""

    model: str
    detector: str = "mog2"
    backend: str = "onnx"
    threads: int = 1
    max_experts: int = 0  # the number of observed robots (0: any)
    frame_stride: int = 1  # process every n-th colour/depth pair
    color_topic: str = "/camera/color/image_raw"
    depth_topic: str = "/camera/depth/image_raw"
    camera_info_topic: str = "/camera/color/camera_info"
    results_topic: str = "/sanet/results"
    markers_topic: str = "/sanet/markers"
    odometry_topic: str = "/sanet/experts/odom"
    expert_frame_prefix: str = "sanet/expert_"
    slop: float = 0.02  # s: colour and depth stamps closer than this are one frame
    silence: float = 2.0  # s: a topic quiet this long is reported
    max_gap: float = 2.0  # s: restart tracks after a longer gap between frames
    warn_period: float = 5.0  # s: repeats of one warning are throttled to this
    calibration: str = ""  # JSON with T_world_camera
    background: str = ""  # folder with rgb.png + depth.png of the empty scene
    world_frame: str = "world"

    def __post_init__(self) -> None:
        if self.frame_stride < 1:
            raise ValueError(f"frame_stride must be >= 1, got {self.frame_stride}")
        if min(self.slop, self.silence, self.warn_period) <= 0 or self.max_gap < 0:
            raise ValueError("slop, silence and warn_period must be > 0, max_gap >= 0")


def check_calibration(cfg: NodeConfig) -> None:
    """Refuse, in one line, a calibrated model started without ``calibration``."""
    from sanet.runtime.checkpoint import read_model_info

    if read_model_info(cfg.model).sample.calibrated and not cfg.calibration:
        raise ValueError(
            f"{cfg.model} is a calibrated (sanet+) model: pass --calibration FILE, a JSON with "
            "the camera's T_world_camera (an episode's camera.json); K comes from camera_info"
        )


def _stamp(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def make_node(cfg: NodeConfig, node_name: str = "sanet"):
    """Build the node (rclpy must be initialised). Defined here so ROS imports stay lazy."""
    from nav_msgs.msg import Odometry
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
    from sensor_msgs.msg import CameraInfo as CameraInfoMsg
    from sensor_msgs.msg import Image
    from std_msgs.msg import String
    from visualization_msgs.msg import MarkerArray

    from sanet.runtime.ros2.markers import marker_array
    from sanet.runtime.ros2.odometry import odometry_messages

    class RecognitionNode(Node):
        def __init__(self) -> None:
            super().__init__(node_name)
            for k, v in asdict(cfg).items():
                self.declare_parameter(k, v)
            p = NodeConfig(**{k: self.get_parameter(k).value for k in asdict(cfg)})
            check_calibration(p)
            self.cfg, log = p, self.get_logger()
            self.runtime = StreamRuntime(
                RuntimeConfig(p.model, p.detector, p.backend, p.threads, p.max_experts, p.max_gap),
                log=log.info,
            )
            self.runtime.start(p.color_topic, None, self._background())
            self._calibration = read_calibration(p.calibration) if p.calibration else None
            sensor = QoSProfile(**{**_qos_fields(qos_profile_sensor_data), "depth": 1})
            self.create_subscription(Image, p.color_topic, lambda m: self._image(m, 0), sensor)
            self.create_subscription(Image, p.depth_topic, lambda m: self._image(m, 1), sensor)
            self.create_subscription(CameraInfoMsg, p.camera_info_topic, self._info, sensor)
            reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
            self.results = self.create_publisher(String, p.results_topic, reliable)
            self.markers = self.create_publisher(MarkerArray, p.markers_topic, reliable)
            self.odometry = self.create_publisher(Odometry, p.odometry_topic, reliable)
            self._String, self._marker_array = String, marker_array
            self._buf = (deque(maxlen=4), deque(maxlen=4))  # recent (stamp, msg) per topic
            self._lock, self._wake = threading.Lock(), threading.Condition()
            self._pending, self.pairs, self.dropped, self.processed = None, 0, 0, 0
            self._camera_msg = None
            self._camera: CameraInfo | None = None
            t0 = time.monotonic()
            topics = (p.color_topic, p.depth_topic, p.camera_info_topic)
            self._last = dict.fromkeys(topics, None)
            self._silent = dict.fromkeys(topics, False)
            self._started, self._last_pair, self._warned = t0, t0, {}
            self._running = True
            self._worker = threading.Thread(
                target=self._work, name="sanet-recognition", daemon=True
            )
            self._worker.start()
            self.create_timer(min(0.5, p.silence / 2), self._watch)
            log.info(
                f"sanet node up: {p.color_topic} + {p.depth_topic} -> {p.results_topic}, "
                f"{p.backend}, stride {p.frame_stride}"
            )

        # -- input ---------------------------------------------------------------------
        def _background(self):
            if not self.cfg.background:
                return None
            d = Path(self.cfg.background)
            return read_png(d / "rgb.png", "rgb"), read_png(d / "depth.png", "depth")

        def _seen(self, topic: str) -> None:
            now = time.monotonic()
            if self._silent[topic]:
                last = self._last[topic]
                what = "first message" if last is None else "back"
                gone = now - (last or self._started)
                self.get_logger().info(f"{topic}: {what} after {gone:.1f} s")
                self._silent[topic] = False
            self._last[topic] = now

        def _info(self, msg) -> None:
            self._seen(self.cfg.camera_info_topic)
            self._camera_msg = msg

        def _image(self, msg, which: int) -> None:
            self._seen((self.cfg.color_topic, self.cfg.depth_topic)[which])
            with self._lock:
                self._buf[which].append((_stamp(msg), msg))
                colors, depths = self._buf
                best = None
                for ci, (tc, _) in enumerate(colors):
                    for di, (td, _) in enumerate(depths):
                        if abs(tc - td) <= self.cfg.slop and (best is None or tc >= best[2]):
                            best = (ci, di, tc)
                if best is None:
                    return
                ci, di, _ = best
                pair = (colors[ci][1], depths[di][1])
                for _ in range(ci + 1):
                    colors.popleft()
                for _ in range(di + 1):
                    depths.popleft()
                index, self.pairs = self.pairs, self.pairs + 1
                self._last_pair = time.monotonic()
            if index % self.cfg.frame_stride:
                return
            with self._wake:
                if self._pending is not None:
                    self.dropped += 1  # recognition is busy: the newest pair wins
                self._pending = (index, *pair)
                self._wake.notify()

        # -- recognition ------------------------------------------------------------------
        def _work(self) -> None:
            while True:
                with self._wake:
                    while self._pending is None and self._running:
                        self._wake.wait(0.5)
                    if not self._running:
                        return
                    job, self._pending = self._pending, None
                try:
                    self._process(*job)
                except (EncodingError, FrameError) as e:
                    self._warn(type(e).__name__ + str(e)[:40], f"skipped a frame: {e}")
                except Exception as e:  # keep the node alive; say what happened
                    self._warn(type(e).__name__, f"recognition failed on a frame: {e!r}")

        def _camera_info(self) -> CameraInfo | None:
            if self._camera_msg is None:
                return self._camera
            msg, self._camera_msg = self._camera_msg, None
            k = intrinsics(msg, self.cfg.camera_info_topic)
            if self._calibration is not None:
                cam = CameraInfo(**{**self._calibration.to_dict(), **k})
            else:
                cam = CameraInfo(
                    **k, T_world_camera=_eye(), observer_cell=[], vantage="uncalibrated"
                )
            self._camera = cam
            return cam

        def _process(self, index: int, color, depth) -> None:
            rgb = image_to_rgb(color, self.cfg.color_topic)
            dep = image_to_depth(depth, self.cfg.depth_topic)
            cam = self._camera_info()
            if cam is not None and (cam.height, cam.width) != rgb.shape[:2]:
                self._warn(
                    "info-size",
                    f"{self.cfg.camera_info_topic} is {cam.width}x{cam.height}, "
                    f"images are {rgb.shape[1]}x{rgb.shape[0]}: ignoring camera_info",
                )
                cam = None
            if cam is not self.runtime.camera:
                self.runtime.set_camera(cam)
            if cam is None and self.runtime.info.sample.calibrated:
                self._warn(
                    "no-info",
                    f"skipping frames until the first {self.cfg.camera_info_topic} message: "
                    "the model needs the camera's intrinsics",
                )
                return
            result = self.runtime.process(rgb, dep, _stamp(color), index)
            self.processed += 1
            age = (self.get_clock().now().nanoseconds * 1e-9 - _stamp(color)) * 1e3
            msg = frame_message(
                self.runtime.task,
                result,
                age_ms=round(age, 3),
                dropped=self.dropped,
                pairs=self.pairs,
            )
            self.results.publish(self._String(data=json.dumps(msg)))
            self.markers.publish(
                self._marker_array(self.runtime.task, msg, color.header, self.cfg.world_frame)
            )
            for odom in odometry_messages(
                self.runtime.task,
                msg,
                color.header,
                self.cfg.world_frame,
                self.cfg.expert_frame_prefix,
            ):
                self.odometry.publish(odom)

        # -- health -----------------------------------------------------------------------
        def _warn(self, key: str, text: str) -> None:
            now = time.monotonic()
            if now - self._warned.get(key, -1e9) >= self.cfg.warn_period:
                self._warned[key] = now
                self.get_logger().warning(text)

        def _watch(self) -> None:
            now, p = time.monotonic(), self.cfg
            for topic, last in self._last.items():
                quiet = now - (last or self._started)
                if quiet > p.silence and not self._silent[topic]:
                    self._silent[topic] = True
                    if last is None:
                        what = "no message yet" + (
                            ": running without calibration" if topic == p.camera_info_topic else ""
                        )
                    else:
                        what = f"silent for {quiet:.1f} s"
                    self.get_logger().warning(f"{topic}: {what} (check the topic and its driver)")
            alive = all(
                not self._silent[t] and self._last[t] for t in (p.color_topic, p.depth_topic)
            )
            if alive and now - self._last_pair > p.silence:
                stamps = [f"{b[-1][0]:.3f}" if b else "-" for b in self._buf]
                self._warn(
                    "pairing",
                    f"colour and depth arrive but their stamps are never within "
                    f"{p.slop} s (latest colour {stamps[0]}, depth {stamps[1]})",
                )

        def stop(self) -> None:
            with self._wake:
                self._running = False
                self._wake.notify()
            self._worker.join(timeout=5)

    return RecognitionNode()


def _eye() -> list[list[float]]:
    return [[float(i == j) for j in range(4)] for i in range(4)]


def _qos_fields(q) -> dict:
    return {
        "history": q.history,
        "depth": q.depth,
        "reliability": q.reliability,
        "durability": q.durability,
    }


SHUTDOWN_S = 10.0  # s: a teardown longer than this prints every thread's stack and exits 1


def run_node(cfg: NodeConfig, ros_args: list[str] | None = None) -> int:
    """Initialise rclpy, spin the node until Ctrl-C / SIGTERM, shut down cleanly.

    A process's main loop (rclpy's init and shutdown are the process's). Its teardown is
    bounded: should stopping, destroying the node, shutting rclpy down and the interpreter's
    exit take over ``SHUTDOWN_S`` together (the DDS layer has had rare teardown deadlocks,
    ros2/rclpy#456), every thread's stack goes to stderr and the process exits with status 1
    instead of hanging the launcher that stopped it.
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException

    rclpy.init(args=["sanet", *(ros_args or [])])
    try:
        node = make_node(cfg)
    except BaseException:  # a refused configuration: one line from the CLI, a clean exit
        rclpy.shutdown()
        raise
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        faulthandler.dump_traceback_later(SHUTDOWN_S, exit=True)
        node.stop()
        print(
            f"sanet node stopped: {node.pairs} pairs, {node.processed} processed, "
            f"{node.dropped} dropped",
            file=sys.stderr,
        )
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return 0
