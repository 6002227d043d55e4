"""A fake TurtleBot (``python -m tests.fakes.turtlebot``) that speaks the rmw_zenoh wire on its
own — key expressions and attachment typed out from ros2/rmw_zenoh's design.md, CDR by rosbags,
nothing from ``hw_adapter`` — behind a Zenoh router standing in for ``rmw_zenohd``: it
integrates a unicycle from the TwistStamped ``/cmd_vel`` it receives (the latest command wins
and is held: the robot has no watchdog of its own), publishes ``/odom`` at 50 Hz and a
ray-cast ``/scan`` at 10 Hz with an LDS-02's habits (a beam count that varies from scan to
scan, ``range_min`` 0, "no return" as 0.0 or NaN), and logs every command it receives.
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import struct
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import zenoh
from rosbags.typesys import Stores, get_typestore

from swarm.geometry import integrate_unicycle
from swarm.session import open_session, peer_config
from world.lidar import LidarModel, cast_scans

TWIST_STAMPED_HASH = "RIHS01_5f0fcd4f81d5d06ad9b4c4c63e3ea51b82d6ae4d0558f1d475229b1121db6f64"
LASER_SCAN_HASH = "RIHS01_64c191398013af96509d518dac71d5164f9382553fce5c1f8cca5be7924bd828"
ODOMETRY_HASH = "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0"
CMD_KEY = f"0/cmd_vel/geometry_msgs::msg::dds_::TwistStamped_/{TWIST_STAMPED_HASH}"
SCAN_KEY = f"0/scan/sensor_msgs::msg::dds_::LaserScan_/{LASER_SCAN_HASH}"
ODOM_KEY = f"0/odom/nav_msgs::msg::dds_::Odometry_/{ODOMETRY_HASH}"


def attachment(seq: int, gid: bytes) -> bytes:
    return struct.pack("<qqB16s", seq, time.time_ns(), 16, gid)


def main(argv: Sequence[str]) -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--connect", required=True)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--start", type=float, nargs=3, required=True)
    p.add_argument("--obstacle", type=float, nargs=3, required=True)  # x, y, radius (odom frame)
    p.add_argument("--rate-hz", type=float, default=50.0)
    p.add_argument("--scan-every", type=int, default=5)
    args = p.parse_args(argv)
    ts = get_typestore(Stores.ROS2_JAZZY)
    t = ts.types
    g = "geometry_msgs/msg/"
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    out = args.out.open("w", buffering=1)
    lock = threading.Lock()
    cmd = [0.0, 0.0]
    last_seq = [0]

    def log(**record: Any) -> None:
        with lock:
            out.write(json.dumps(record) + "\n")

    def on_cmd(sample: zenoh.Sample) -> None:
        now = time.monotonic()
        att = sample.attachment.to_bytes() if sample.attachment is not None else b""
        ok = len(att) == 33 and att[16] == 16
        seq = struct.unpack_from("<q", att)[0] if ok else -1
        stamp_ns = struct.unpack_from("<q", att, 8)[0] if ok else 0
        ok = ok and seq > last_seq[0] and abs(time.time_ns() - stamp_ns) < 1_000_000_000
        last_seq[0] = max(last_seq[0], seq)
        msg = ts.deserialize_cdr(sample.payload.to_bytes(), "geometry_msgs/msg/TwistStamped")
        v, w = float(msg.twist.linear.x), float(msg.twist.angular.z)
        with lock:
            cmd[:] = [v, w]
        log(kind="cmd", t=now, v=v, w=w, seq=seq, attachment_ok=ok)

    def header(stamp_ns: int, frame: str) -> Any:
        sec, nsec = divmod(stamp_ns, 1_000_000_000)
        return t["std_msgs/msg/Header"](
            stamp=t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), frame_id=frame
        )

    obstacle = np.array([args.obstacle[:2]])
    radius = np.array([args.obstacle[2]])
    pose = np.array([args.start], dtype=np.float64)
    gid_odom, gid_scan = bytes(range(16)), bytes(range(16, 32))
    with open_session(peer_config(connect=[args.connect])) as session:
        session.declare_subscriber(CMD_KEY, on_cmd)
        pub_odom = session.declare_publisher(ODOM_KEY)
        pub_scan = session.declare_publisher(SCAN_KEY)
        dt = 1.0 / args.rate_hz
        next_t = time.monotonic()
        tick = 0
        while not stop.is_set():
            with lock:
                v, w = cmd
            pose = integrate_unicycle(pose, np.array([v]), np.array([w]), dt)
            x, y, th = (float(c) for c in pose[0])
            now_ns = time.time_ns()
            odom = t["nav_msgs/msg/Odometry"](
                header=header(now_ns, "odom"),
                child_frame_id="base_footprint",
                pose=t[g + "PoseWithCovariance"](
                    pose=t[g + "Pose"](
                        position=t[g + "Point"](x=x, y=y, z=0.0),
                        orientation=t[g + "Quaternion"](
                            x=0.0, y=0.0, z=math.sin(th / 2), w=math.cos(th / 2)
                        ),
                    ),
                    covariance=np.zeros(36),
                ),
                twist=t[g + "TwistWithCovariance"](
                    twist=t[g + "Twist"](
                        linear=t[g + "Vector3"](x=v, y=0.0, z=0.0),
                        angular=t[g + "Vector3"](x=0.0, y=0.0, z=w),
                    ),
                    covariance=np.zeros(36),
                ),
            )
            pub_odom.put(
                bytes(ts.serialize_cdr(odom, "nav_msgs/msg/Odometry")),
                attachment=attachment(tick + 1, gid_odom),
            )
            if tick % args.scan_every == 0:
                beams = (228, 229, 230)[(tick // args.scan_every) % 3]  # an LDS-02 varies
                model = LidarModel(
                    beams=beams, range_min_m=0.12, range_max_m=3.5, noise_std_m=0.0, dropout_prob=0
                )
                ranges = cast_scans(
                    model,
                    poses=pose,
                    circle_centers_m=obstacle,
                    circle_radii_m=radius,
                    owner=np.array([-1]),
                )[0].astype(np.float32)
                none = ~np.isfinite(ranges)
                ranges[none & (np.arange(beams) % 2 == 0)] = 0.0
                ranges[none & (np.arange(beams) % 2 == 1)] = np.nan
                inc = float(np.float32(model.angle_increment_rad))
                scan = t["sensor_msgs/msg/LaserScan"](
                    header=header(now_ns, "base_scan"),
                    angle_min=0.0,
                    angle_max=inc * (beams - 1),
                    angle_increment=inc,
                    time_increment=0.0,
                    scan_time=0.2,
                    range_min=0.0,
                    range_max=3.5,
                    ranges=ranges,
                    intensities=np.zeros(0, dtype=np.float32),
                )
                pub_scan.put(
                    bytes(ts.serialize_cdr(scan, "sensor_msgs/msg/LaserScan")),
                    attachment=attachment(tick // args.scan_every + 1, gid_scan),
                )
                log(kind="pose", t=time.monotonic(), x=x, y=y, th=th, v=v, w=w)
            tick += 1
            next_t += dt
            time.sleep(max(0.0, next_t - time.monotonic()))
    out.close()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
