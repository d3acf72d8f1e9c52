"""Pose logs: the crawler's odometry at its own rate, and its value at each frame's time.

Two sources give the same :class:`PoseLog` (SI: s, m, rad):

- ``POSES.csv`` with the header ``time_s,x_mm,y_mm,heading_deg`` (columns in any
  order), one pose a row, in the plate frame (x right, y up, heading
  counter-clockwise from +x);
- a ROS 2 bag (a rosbag2 folder, or its ``.db3`` / ``.mcap`` file) read with the
  optional pure-Python ``rosbags`` package (``pip install -e '.[ros]'``): the
  topic's ``nav_msgs/msg/Odometry`` or ``geometry_msgs/msg/PoseStamped``
  messages, position x/y in metres, yaw from the orientation quaternion, time
  from each message's header stamp (not the time the bag recorded it).

Rows are sorted by time (ROS stamps from several publishers arrive out of
order); a pose repeated at the same time is kept once, two different poses at
one time are refused. The heading is unwrapped so that the interpolation
between two poses either side of +-180 deg turns the short way. Frames are
placed by linear interpolation in x, y and the unwrapped heading
(:meth:`PoseLog.at`); a frame outside the log's time span has no pose.

Times are float64 seconds: an epoch stamp (~1.7e9 s) resolves 0.24 us, which at
crawler speeds (< 0.1 m/s) is under 0.03 um of position.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import units
from ..errors import GwmapError, ImportDataError
from .csvdir import read_table

__all__ = ["PoseLog", "read_pose_csv", "read_pose_bag", "POSE_COLUMNS", "POSE_TYPES"]

POSE_COLUMNS = ("time_s", "x_mm", "y_mm", "heading_deg")
#: ROS message types with a header stamp and a pose, and how to reach the pose
POSE_TYPES = {"nav_msgs/msg/Odometry": lambda m: m.pose.pose, "geometry_msgs/msg/PoseStamped": lambda m: m.pose}
_ROS_HINT = "pip install -e '.[ros]'"


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=np.float64)
    a.flags.writeable = False
    return a


@dataclass(frozen=True, eq=False)
class PoseLog:
    """A robot pose log, sorted by time.

    Attributes
    ----------
    time : (k,) ndarray of float64  strictly increasing [s]
    x, y : (k,) ndarray of float64  robot position in the plate frame [m]
    heading : (k,) ndarray of float64  robot heading, unwrapped [rad]
    source : str  what was read (for messages and metadata)
    """

    time: np.ndarray
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    source: str = ""

    @classmethod
    def from_samples(cls, time, x, y, heading, source: str = "", where: str = "") -> PoseLog:
        """Validate, sort and unwrap raw samples (SI) into a PoseLog.

        Parameters
        ----------
        time : (k,) array_like of float  [s]
        x, y : (k,) array_like of float  [m]
        heading : (k,) array_like of float  wrapped or not [rad]
        where : str  prefix of error messages
        """
        cols = [np.asarray(v, dtype=np.float64).ravel() for v in (time, x, y, heading)]
        names = ("time", "x", "y", "heading")
        for name, col in zip(names, cols):
            bad = np.flatnonzero(~np.isfinite(col))
            if bad.size:
                raise ImportDataError(f"{where}{name} is {col[bad[0]]} in pose {bad[0] + 1} (counting from 1); "
                                      "every pose needs a finite time, position and heading")  # fmt: skip
        order = np.argsort(cols[0], kind="stable")
        t, px, py, h = (c[order] for c in cols)
        same = np.flatnonzero(np.diff(t) == 0)
        if same.size:
            repeat = (px[same] == px[same + 1]) & (py[same] == py[same + 1]) & (h[same] == h[same + 1])
            if not repeat.all():
                i = same[~repeat][0]
                raise ImportDataError(f"{where}two different poses at time {float(t[i])!r} s; a pose log needs one pose "
                                      "per time stamp")  # fmt: skip
            keep = np.ones(t.size, bool)
            keep[same + 1] = False
            t, px, py, h = t[keep], px[keep], py[keep], h[keep]
        if t.size < 2:
            raise ImportDataError(f"{where}holds {t.size} pose(s) at distinct times; interpolation needs at least two")
        return cls(_readonly(t), _readonly(px), _readonly(py), _readonly(np.unwrap(h)), source)

    @property
    def span(self) -> tuple[float, float]:
        """First and last time of the log [s]."""
        return float(self.time[0]), float(self.time[-1])

    def outside(self, times) -> np.ndarray:
        """(n,) bool: ``times`` [s] that are not finite or lie outside :attr:`span`."""
        t = np.asarray(times, dtype=np.float64)
        with np.errstate(invalid="ignore"):
            return ~((t >= self.time[0]) & (t <= self.time[-1]))

    def at(self, times) -> np.ndarray:
        """Robot poses at ``times`` [s]: (n, 3) float64 x [m], y [m], unwrapped heading [rad].

        Linear in x, y and heading between the two neighbouring log entries; times
        outside :attr:`span` get the end poses (use :meth:`outside` to find them).
        """
        t = np.nan_to_num(np.asarray(times, dtype=np.float64), nan=self.time[0])
        return np.column_stack([np.interp(t, self.time, v) for v in (self.x, self.y, self.heading)])


def read_pose_csv(path) -> PoseLog:
    """Read ``POSES.csv`` (header ``time_s,x_mm,y_mm,heading_deg``) into a PoseLog."""
    path = Path(path)
    if path.is_dir():
        raise ImportDataError(f"--poses {path}: is a folder; give the POSES.csv file (a ROS 2 bag goes to --bag)")
    if not path.is_file():
        raise ImportDataError(f"--poses {path}: no such file; give the pose log with header {','.join(POSE_COLUMNS)}")
    cols = read_table(path, POSE_COLUMNS)
    return PoseLog.from_samples(cols["time_s"], units.mm(cols["x_mm"]), units.mm(cols["y_mm"]),
                                units.deg(cols["heading_deg"]), f"csv:{path.name}", f"{path}: ")  # fmt: skip


def _yaw(q) -> float:
    """Yaw [rad] of an orientation quaternion (any norm; a zero one is refused by the caller)."""
    x, y, z, w = float(q.x), float(q.y), float(q.z), float(q.w)
    return float(np.arctan2(2.0 * (w * z + x * y), w * w + x * x - y * y - z * z))


def _bag_path(path: Path) -> Path:
    # rosbags opens a rosbag2 folder; users often point at the storage file inside it
    if path.is_file() and path.suffix in (".db3", ".mcap") and (path.parent / "metadata.yaml").is_file():
        return path.parent
    return path


def _pick_topic(reader, topic, where):
    """The connections of ``topic`` (or of the bag's one pose topic when ``topic`` is None)."""
    poses = sorted({c.topic for c in reader.connections if c.msgtype in POSE_TYPES})
    listed = ", ".join(f"{c.topic} ({c.msgtype})" for c in reader.connections) or "no topics"
    if topic is None:
        if len(poses) != 1:
            raise ImportDataError(f"{where}give --pose-topic: the bag has {listed}")
        topic = poses[0]
    conns = [c for c in reader.connections if c.topic == topic]
    if not conns:
        raise ImportDataError(f"{where}no topic {topic!r}; the bag has {listed}")
    bad = sorted({c.msgtype for c in conns if c.msgtype not in POSE_TYPES})
    if bad:
        raise ImportDataError(f"{where}topic {topic!r} carries {', '.join(bad)}; use one with "
                              f"{' or '.join(POSE_TYPES)}")  # fmt: skip
    return topic, conns


def _bag_rows(path: Path, topic, where: str):
    """(topic, rows of (stamp [s], x [m], y [m], yaw [rad])) from the bag."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    rows = []
    # bags without embedded definitions are read with the ROS 2 Humble ones
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        topic, conns = _pick_topic(reader, topic, where)
        for conn, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            pose, stamp = POSE_TYPES[conn.msgtype](msg), msg.header.stamp
            q = pose.orientation
            if not (float(q.x) ** 2 + float(q.y) ** 2 + float(q.z) ** 2 + float(q.w) ** 2) > 0:
                raise ImportDataError(f"{where}a {topic} message has a zero (or NaN) orientation quaternion")
            # integer nanoseconds divided once: correctly rounded seconds
            t = (int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)) / 1_000_000_000
            rows.append((t, float(pose.position.x), float(pose.position.y), _yaw(q)))
    return topic, rows


def read_pose_bag(path, topic=None) -> PoseLog:
    """Read the poses of one topic of a ROS 2 bag into a PoseLog.

    Parameters
    ----------
    path : str or Path  the rosbag2 folder (or its .db3 / .mcap file)
    topic : str or None  the pose topic; None: the bag's only Odometry / PoseStamped topic
    """
    path = Path(path)
    where = f"--bag {path}: "
    try:
        import rosbags.highlevel  # noqa: F401
    except ImportError:
        raise ImportDataError(f"--bag needs the optional rosbags package: {_ROS_HINT}") from None
    if not path.exists():
        raise ImportDataError(f"{where}no such bag; give the rosbag2 folder (with metadata.yaml)")
    try:
        topic, rows = _bag_rows(_bag_path(path), topic, where)
    except GwmapError:
        raise
    except Exception as exc:  # noqa: BLE001 - rosbags, sqlite3, yaml and the CDR decoder each raise their own types on a damaged bag
        msg = " ".join(str(exc).split())[:200] or "no detail"
        raise ImportDataError(f"{where}cannot be read as a ROS 2 bag ({type(exc).__name__}: {msg}); give the "
                              "rosbag2 folder written by ros2 bag record") from None  # fmt: skip
    if not rows:
        raise ImportDataError(f"{where}topic {topic!r} has no messages")
    a = np.array(rows, dtype=np.float64)
    return PoseLog.from_samples(a[:, 0], a[:, 1], a[:, 2], a[:, 3], f"rosbag:{path.name}:{topic}", f"{where}{topic}: ")
