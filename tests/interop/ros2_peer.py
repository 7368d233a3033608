"""A ROS 2 peer that this project did not write: Eclipse Cyclone DDS (the `cyclonedds` Python
package from PyPI, the DDS of ROS 2's Tier-1 middleware rmw_cyclonedds_cpp) with the ROS 2
message types written out in IDL as rosidl generates them (`<pkg>::msg::dds_::<Type>_`, topics
`rt/<name>`).

  listen   --topic rt/pioneer/odom --type Odometry --count N --timeout S   JSON line per message
           [--until state=succeeded]   (a DiagnosticStatus: stop at the first with that value)
  send-path --topic rt/pioneer/plan --frame odom --points "x,y;x,y;..." [--yaw Y] [--repeat N]
  send-twist --topic rt/pioneer/cmd_vel --u U --w W --rate HZ --seconds S   prints the
           CLOCK_MONOTONIC time [ns] of the last one sent

Used by tests/tests/ros2_gateway.rs. Prints JSON lines on stdout; exits 1 when fewer than
--count messages came within --timeout.
"""

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass

from cyclonedds.core import Qos, Policy
from cyclonedds.domain import DomainParticipant
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import int32, uint32, uint8, float64, sequence, array


def ros(pkg, name):
    return f"{pkg}::msg::dds_::{name}_"


@dataclass
class Time(IdlStruct, typename=ros("builtin_interfaces", "Time")):
    sec: int32
    nanosec: uint32


@dataclass
class Header(IdlStruct, typename=ros("std_msgs", "Header")):
    stamp: Time
    frame_id: str


@dataclass
class Point(IdlStruct, typename=ros("geometry_msgs", "Point")):
    x: float64
    y: float64
    z: float64


@dataclass
class Vector3(IdlStruct, typename=ros("geometry_msgs", "Vector3")):
    x: float64
    y: float64
    z: float64


@dataclass
class Quaternion(IdlStruct, typename=ros("geometry_msgs", "Quaternion")):
    x: float64
    y: float64
    z: float64
    w: float64


@dataclass
class Pose(IdlStruct, typename=ros("geometry_msgs", "Pose")):
    position: Point
    orientation: Quaternion


@dataclass
class PoseWithCovariance(IdlStruct, typename=ros("geometry_msgs", "PoseWithCovariance")):
    pose: Pose
    covariance: array[float64, 36]


@dataclass
class Twist(IdlStruct, typename=ros("geometry_msgs", "Twist")):
    linear: Vector3
    angular: Vector3


@dataclass
class TwistWithCovariance(IdlStruct, typename=ros("geometry_msgs", "TwistWithCovariance")):
    twist: Twist
    covariance: array[float64, 36]


@dataclass
class Odometry(IdlStruct, typename=ros("nav_msgs", "Odometry")):
    header: Header
    child_frame_id: str
    pose: PoseWithCovariance
    twist: TwistWithCovariance


@dataclass
class TwistStamped(IdlStruct, typename=ros("geometry_msgs", "TwistStamped")):
    header: Header
    twist: Twist


@dataclass
class Transform(IdlStruct, typename=ros("geometry_msgs", "Transform")):
    translation: Vector3
    rotation: Quaternion


@dataclass
class TransformStamped(IdlStruct, typename=ros("geometry_msgs", "TransformStamped")):
    header: Header
    child_frame_id: str
    transform: Transform


@dataclass
class TFMessage(IdlStruct, typename=ros("tf2_msgs", "TFMessage")):
    transforms: sequence[TransformStamped]


@dataclass
class KeyValue(IdlStruct, typename=ros("diagnostic_msgs", "KeyValue")):
    key: str
    value: str


@dataclass
class DiagnosticStatus(IdlStruct, typename=ros("diagnostic_msgs", "DiagnosticStatus")):
    level: uint8
    name: str
    message: str
    hardware_id: str
    values: sequence[KeyValue]


@dataclass
class DiagnosticArray(IdlStruct, typename=ros("diagnostic_msgs", "DiagnosticArray")):
    header: Header
    status: sequence[DiagnosticStatus]


@dataclass
class PoseStamped(IdlStruct, typename=ros("geometry_msgs", "PoseStamped")):
    header: Header
    pose: Pose


@dataclass
class Path(IdlStruct, typename=ros("nav_msgs", "Path")):
    header: Header
    poses: sequence[PoseStamped]


@dataclass
class PointField(IdlStruct, typename=ros("sensor_msgs", "PointField")):
    name: str
    offset: uint32
    datatype: uint8
    count: uint32


@dataclass
class PointCloud2(IdlStruct, typename=ros("sensor_msgs", "PointCloud2")):
    header: Header
    height: uint32
    width: uint32
    fields: sequence[PointField]
    is_bigendian: bool
    point_step: uint32
    row_step: uint32
    data: sequence[uint8]
    is_dense: bool


@dataclass
class TwistMsg(IdlStruct, typename=ros("geometry_msgs", "Twist")):
    linear: Vector3
    angular: Vector3


TYPES = {
    "Odometry": Odometry,
    "TwistStamped": TwistStamped,
    "TFMessage": TFMessage,
    "DiagnosticArray": DiagnosticArray,
    "DiagnosticStatus": DiagnosticStatus,
    "PointCloud2": PointCloud2,
}


def yaw(q):
    return math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))


def as_json(kind, m):
    stamp = lambda h: h.stamp.sec + h.stamp.nanosec * 1e-9
    if kind == "Odometry":
        p, t = m.pose.pose, m.twist.twist
        return {
            "stamp": stamp(m.header), "frame_id": m.header.frame_id, "child_frame_id": m.child_frame_id,
            "x": p.position.x, "y": p.position.y, "z": p.position.z, "yaw": yaw(p.orientation),
            "u": t.linear.x, "v": t.linear.y, "w": t.angular.z,
            "pose_cov_diag": [m.pose.covariance[i * 7] for i in range(6)],
            "twist_cov_diag": [m.twist.covariance[i * 7] for i in range(6)],
        }
    if kind == "TwistStamped":
        return {"stamp": stamp(m.header), "frame_id": m.header.frame_id, "u": m.twist.linear.x, "w": m.twist.angular.z}
    if kind == "TFMessage":
        return {"transforms": [{"parent": t.header.frame_id, "child": t.child_frame_id, "x": t.transform.translation.x,
                                "y": t.transform.translation.y, "yaw": yaw(t.transform.rotation)} for t in m.transforms]}
    if kind == "DiagnosticArray":
        return {"stamp": stamp(m.header), "status": [status_json(s) for s in m.status]}
    if kind == "DiagnosticStatus":
        return status_json(m)
    if kind == "PointCloud2":
        import struct
        names = [f.name for f in m.fields]
        raw = bytes(m.data)
        pts = [struct.unpack_from("<4f", raw, k * m.point_step) for k in range(m.width)]
        return {"stamp": stamp(m.header), "frame_id": m.header.frame_id, "fields": names, "width": m.width,
                "point_step": m.point_step, "points": [list(p) for p in pts]}
    raise ValueError(kind)


def status_json(s):
    return {"level": s.level, "name": s.name, "message": s.message, "values": {kv.key: kv.value for kv in s.values}}


def qos_for(kind, topic):
    if kind in ("Odometry", "TwistStamped", "PointCloud2"):
        return Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(100))
    if topic.endswith("tf_static"):
        return Qos(Policy.Reliability.Reliable(0), Policy.Durability.TransientLocal, Policy.History.KeepLast(1))
    if kind == "DiagnosticStatus":
        return Qos(Policy.Reliability.Reliable(0), Policy.Durability.TransientLocal, Policy.History.KeepLast(1))
    return Qos(Policy.Reliability.Reliable(0), Policy.History.KeepLast(100))


def listen(args):
    dp = DomainParticipant(args.domain)
    kind = args.type
    topic = Topic(dp, args.topic, TYPES[kind])
    reader = DataReader(dp, topic, qos=qos_for(kind, args.topic))
    got = 0
    until = time.monotonic() + args.timeout
    want = args.until.split("=", 1) if args.until else None
    print(json.dumps({"ready": True}), flush=True)
    while got < args.count and time.monotonic() < until:
        for m in reader.take(N=100):
            j = as_json(kind, m)
            print(json.dumps(j), flush=True)
            if want is None:
                got += 1
            elif j.get("values", {}).get(want[0]) == want[1]:
                got = args.count
            if got >= args.count:
                break
        time.sleep(0.005)
    return 0 if got >= args.count else 1


def send_path(args):
    dp = DomainParticipant(args.domain)
    topic = Topic(dp, args.topic, Path)
    writer = DataWriter(dp, topic, qos=Qos(Policy.Reliability.Reliable(1_000_000_000), Policy.History.KeepLast(10)))
    pts = [tuple(float(v) for v in p.split(",")) for p in args.points.split(";") if p]
    now = time.time()
    hdr = lambda: Header(Time(int(now), int((now % 1) * 1e9)), args.frame)
    q = Quaternion(0.0, 0.0, math.sin(args.yaw / 2), math.cos(args.yaw / 2))
    poses = [PoseStamped(hdr(), Pose(Point(x, y, 0.0), q)) for (x, y) in pts]
    msg = Path(hdr(), poses)
    # wait for the gateway's reader to match, then send (a few times if asked: a flood test)
    until = time.monotonic() + args.timeout
    while writer.get_matched_subscriptions() == [] and time.monotonic() < until:
        time.sleep(0.05)
    if writer.get_matched_subscriptions() == []:
        print(json.dumps({"matched": False}), flush=True)
        return 1
    for _ in range(args.repeat):
        writer.write(msg)
    # reliable: wait until the gateway acknowledged it (a lost packet is sent again)
    writer.wait_for_acks(5_000_000_000)
    time.sleep(0.2)
    print(json.dumps({"matched": True, "sent": args.repeat, "poses": len(poses)}), flush=True)
    return 0


def send_twist(args):
    dp = DomainParticipant(args.domain)
    topic = Topic(dp, args.topic, TwistMsg)
    writer = DataWriter(dp, topic, qos=Qos(Policy.Reliability.Reliable(1_000_000_000), Policy.History.KeepLast(10)))
    until = time.monotonic() + args.timeout
    while writer.get_matched_subscriptions() == [] and time.monotonic() < until:
        time.sleep(0.05)
    if writer.get_matched_subscriptions() == []:
        print(json.dumps({"matched": False}), flush=True)
        return 1
    msg = TwistMsg(Vector3(args.u, 0.0, 0.0), Vector3(0.0, 0.0, args.w))
    n = int(args.rate * args.seconds)
    first = time.monotonic_ns()
    for k in range(n):
        writer.write(msg)
        last = time.monotonic_ns()
        time.sleep(max(0.0, first / 1e9 + (k + 1) / args.rate - time.monotonic()))
    print(json.dumps({"matched": True, "sent": n, "first_mono_ns": first, "last_mono_ns": last}), flush=True)
    return 0


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("mode", choices=["listen", "send-path", "send-twist"])
    ap.add_argument("--domain", type=int, default=0)
    ap.add_argument("--topic", required=True)
    ap.add_argument("--type", default="Odometry", choices=sorted(TYPES))
    ap.add_argument("--count", type=int, default=1)
    ap.add_argument("--timeout", type=float, default=20.0)
    ap.add_argument("--frame", default="odom")
    ap.add_argument("--points", default="")
    ap.add_argument("--yaw", type=float, default=0.0)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--u", type=float, default=0.0)
    ap.add_argument("--w", type=float, default=0.0)
    ap.add_argument("--rate", type=float, default=20.0)
    ap.add_argument("--seconds", type=float, default=1.0)
    ap.add_argument("--until", default="", help="listen: stop at a status whose values have KEY=VALUE")
    args = ap.parse_args()
    modes = {"listen": listen, "send-path": send_path, "send-twist": send_twist}
    sys.exit(modes[args.mode](args))


if __name__ == "__main__":
    main()
