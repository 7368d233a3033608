"""A ROS 2 peer that this project did not write: Eclipse Cyclone DDS (the `cyclonedds` Python
package from PyPI, the DDS of ROS 2's Tier-1 middleware rmw_cyclonedds_cpp) with the ROS 2
message types written out in IDL as rosidl generates them (`<pkg>::msg::dds_::<Type>_`, topics
`rt/<name>`).

  listen   --topic rt/pioneer/odom --type Odometry --count N --timeout S   JSON line per message
           [--until state=succeeded]   (a DiagnosticStatus: stop at the first with that value)
  send-path --topic rt/pioneer/plan --frame odom --points "x,y;x,y;..." [--yaw Y] [--repeat N]
  send-twist --topic rt/pioneer/cmd_vel --u U --w W --rate HZ --seconds S   prints the
           CLOCK_MONOTONIC time [ns] of the last one sent
  follow-path --ns pioneer --frame odom --points "x,y;..." [--yaw Y] [--cancel-after S]
           Nav2's side of the follow_path action (nav2_msgs/action/FollowPath, rmw_cyclonedds's
           request header: the client's 64-bit id and a sequence number before each request's
           fields): the goal response, every feedback (with its CLOCK_MONOTONIC time), the
           status array's entries for the goal, the cancel response and the result, one JSON
           line each
  cancel-unknown --ns pioneer   a cancel for a goal id no one sent: the cancel response
  send-garbage --ns pioneer     a send_goal request whose bytes are not a goal
  probe-action --ns pioneer --timeout S   whether a follow_path server matches the goal writer
  send-tf --parent map --child odom --x X --y Y --yaw Q --rate HZ --seconds S [--change-at T | --change-when FILE] [--dx --dy --dyaw]
           a localisation's transform on rt/tf, corrected at T
  flood --ns pioneer --goals N --rate HZ --dx DX   a flood of goals: the responses, the last one's result
  replan --ns pioneer --goals N --rate HZ --dx DX --dy DY   Nav2's replanning: N goals, each a
           path from the robot's axle to the same goal; the feedback of all, the last result

Used by tests/tests/ros2_gateway.rs. Prints JSON lines on stdout; exits 1 when fewer than
--count messages came within --timeout.
"""

import argparse
import json
import math
import os
import sys
import time
from dataclasses import dataclass

from cyclonedds.core import Qos, Policy
from cyclonedds.domain import DomainParticipant
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import int8, int32, int64, uint8, uint16, uint32, uint64, float32, float64, sequence, array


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


def act(pkg, name):
    return f"{pkg}::action::dds_::{name}_"


@dataclass
class UUID(IdlStruct, typename=ros("unique_identifier_msgs", "UUID")):
    uuid: array[uint8, 16]


@dataclass
class GoalInfo(IdlStruct, typename=ros("action_msgs", "GoalInfo")):
    goal_id: UUID
    stamp: Time


@dataclass
class GoalStatus(IdlStruct, typename=ros("action_msgs", "GoalStatus")):
    goal_info: GoalInfo
    status: int8


@dataclass
class GoalStatusArray(IdlStruct, typename=ros("action_msgs", "GoalStatusArray")):
    status_list: sequence[GoalStatus]


@dataclass
class Empty(IdlStruct, typename=ros("std_msgs", "Empty")):
    structure_needs_at_least_one_member: uint8


@dataclass
class FollowPathGoal(IdlStruct, typename=act("nav2_msgs", "FollowPath_Goal")):
    path: Path
    controller_id: str
    goal_checker_id: str
    progress_checker_id: str


@dataclass
class FollowPathResult(IdlStruct, typename=act("nav2_msgs", "FollowPath_Result")):
    result: Empty
    error_code: uint16
    error_msg: str


@dataclass
class FollowPathFeedback(IdlStruct, typename=act("nav2_msgs", "FollowPath_Feedback")):
    distance_to_goal: float32
    speed: float32


# rmw_cyclonedds_cpp writes each request and reply as (client id, sequence number, fields)
@dataclass
class SendGoalRequest(IdlStruct, typename=act("nav2_msgs", "FollowPath_SendGoal_Request")):
    client: uint64
    seq: int64
    goal_id: UUID
    goal: FollowPathGoal


@dataclass
class GoalBadText(IdlStruct, typename=act("nav2_msgs", "FollowPath_Goal")):
    path: Path
    controller_id: sequence[uint8]
    goal_checker_id: str
    progress_checker_id: str


# a goal whose controller_id is not UTF-8 (a CDR string and a byte sequence are alike on the
# wire: a length, then the bytes)
@dataclass
class SendGoalGarbage(IdlStruct, typename=act("nav2_msgs", "FollowPath_SendGoal_Request")):
    client: uint64
    seq: int64
    goal_id: UUID
    goal: GoalBadText


@dataclass
class SendGoalResponse(IdlStruct, typename=act("nav2_msgs", "FollowPath_SendGoal_Response")):
    client: uint64
    seq: int64
    accepted: bool
    stamp: Time


@dataclass
class GetResultRequest(IdlStruct, typename=act("nav2_msgs", "FollowPath_GetResult_Request")):
    client: uint64
    seq: int64
    goal_id: UUID


@dataclass
class GetResultResponse(IdlStruct, typename=act("nav2_msgs", "FollowPath_GetResult_Response")):
    client: uint64
    seq: int64
    status: int8
    result: FollowPathResult


@dataclass
class CancelGoalRequest(IdlStruct, typename="action_msgs::srv::dds_::CancelGoal_Request_"):
    client: uint64
    seq: int64
    goal_info: GoalInfo


@dataclass
class CancelGoalResponse(IdlStruct, typename="action_msgs::srv::dds_::CancelGoal_Response_"):
    client: uint64
    seq: int64
    return_code: int8
    goals_canceling: sequence[GoalInfo]


@dataclass
class FeedbackMessage(IdlStruct, typename=act("nav2_msgs", "FollowPath_FeedbackMessage")):
    goal_id: UUID
    feedback: FollowPathFeedback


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


SERVICE_QOS = Qos(Policy.Reliability.Reliable(1_000_000_000), Policy.History.KeepLast(10))
REPLY_QOS = Qos(Policy.Reliability.Reliable(1_000_000_000), Policy.History.KeepLast(100))


class ActionClient:
    """The client side of ns/follow_path as rclcpp's action client uses it on rmw_cyclonedds."""

    def __init__(self, domain, ns, timeout):
        import random
        self.dp = DomainParticipant(domain)
        base = f"{ns}/follow_path/_action/"
        self.client = random.getrandbits(63)
        self.seq = 0
        def pair(name, req, resp):
            w = DataWriter(self.dp, Topic(self.dp, f"rq/{base}{name}Request", req), qos=SERVICE_QOS)
            r = DataReader(self.dp, Topic(self.dp, f"rr/{base}{name}Reply", resp), qos=REPLY_QOS)
            return w, r
        self.goal_w, self.goal_r = pair("send_goal", SendGoalRequest, SendGoalResponse)
        self.result_w, self.result_r = pair("get_result", GetResultRequest, GetResultResponse)
        self.cancel_w, self.cancel_r = pair("cancel_goal", CancelGoalRequest, CancelGoalResponse)
        self.feedback = DataReader(self.dp, Topic(self.dp, f"rt/{base}feedback", FeedbackMessage),
                                   qos=Qos(Policy.Reliability.Reliable(0), Policy.History.KeepLast(100)))
        self.status = DataReader(self.dp, Topic(self.dp, f"rt/{base}status", GoalStatusArray),
                                 qos=Qos(Policy.Reliability.Reliable(0), Policy.Durability.TransientLocal,
                                         Policy.History.KeepLast(1)))
        self.matched = self.wait_matched(timeout)

    def wait_matched(self, timeout):
        until = time.monotonic() + timeout
        ends = [(self.goal_w, "s"), (self.result_w, "s"), (self.cancel_w, "s"),
                (self.goal_r, "p"), (self.result_r, "p"), (self.cancel_r, "p")]
        while time.monotonic() < until:
            if all((e.get_matched_subscriptions() if k == "s" else e.get_matched_publications()) for e, k in ends):
                # the reply writers' readers must match the other way too: give discovery a moment
                time.sleep(0.3)
                return True
            time.sleep(0.05)
        return False

    def next_seq(self):
        self.seq += 1
        return self.seq

    def reply(self, reader, seq, timeout):
        until = time.monotonic() + timeout
        while True:
            for m in reader.take(N=100):
                if m.client == self.client and m.seq == seq:
                    return m
            if time.monotonic() >= until:
                return None
            time.sleep(0.005)


def uuid_json(u):
    return bytes(u.uuid).hex()


def follow_path(args):
    import os
    c = ActionClient(args.domain, args.ns, args.timeout)
    if not c.matched:
        print(json.dumps({"matched": False}), flush=True)
        return 1
    pts = [tuple(float(v) for v in p.split(",")) for p in args.points.split(";") if p]
    now = time.time()
    hdr = lambda: Header(Time(int(now), int((now % 1) * 1e9)), args.frame)
    q = Quaternion(0.0, 0.0, math.sin(args.yaw / 2), math.cos(args.yaw / 2))
    path = Path(hdr(), [PoseStamped(hdr(), Pose(Point(x, y, 0.0), q)) for (x, y) in pts])
    goal_id = UUID(list(os.urandom(16)))
    seq = c.next_seq()
    c.goal_w.write(SendGoalRequest(c.client, seq, goal_id, FollowPathGoal(path, "FollowPath", "goal_checker", "progress_checker")))
    r = c.reply(c.goal_r, seq, 10.0)
    if r is None:
        print(json.dumps({"goal_response": None}), flush=True)
        return 1
    print(json.dumps({"goal_response": {"accepted": bool(r.accepted), "stamp": r.stamp.sec + r.stamp.nanosec * 1e-9,
                                        "goal_id": uuid_json(goal_id)}}), flush=True)
    if not r.accepted:
        return 0
    rseq = c.next_seq()
    c.result_w.write(GetResultRequest(c.client, rseq, goal_id))
    start = time.monotonic()
    until = start + args.timeout
    cancelled = False
    last_status = None
    while time.monotonic() < until:
        for fb in c.feedback.take(N=100):
            if bytes(fb.goal_id.uuid) == bytes(goal_id.uuid):
                print(json.dumps({"feedback": {"t": time.monotonic(), "distance_to_goal": fb.feedback.distance_to_goal,
                                               "speed": fb.feedback.speed}}), flush=True)
        for st in c.status.take(N=10):
            for s in st.status_list:
                if bytes(s.goal_info.goal_id.uuid) == bytes(goal_id.uuid) and s.status != last_status:
                    last_status = s.status
                    print(json.dumps({"status": s.status, "t": time.monotonic()}), flush=True)
        if args.cancel_after > 0 and not cancelled and time.monotonic() - start >= args.cancel_after:
            cancelled = True
            cseq = c.next_seq()
            c.cancel_w.write(CancelGoalRequest(c.client, cseq, GoalInfo(goal_id, Time(0, 0))))
            cr = c.reply(c.cancel_r, cseq, 10.0)
            print(json.dumps({"cancel_response": None if cr is None else
                              {"return_code": cr.return_code, "goals": [uuid_json(g.goal_id) for g in cr.goals_canceling],
                               "t": time.monotonic()}}), flush=True)
        res = c.reply(c.result_r, rseq, 0.0)
        if res is not None:
            print(json.dumps({"result": {"status": res.status, "error_code": res.result.error_code,
                                         "error_msg": res.result.error_msg, "t": time.monotonic()}}), flush=True)
            return 0
        time.sleep(0.01)
    print(json.dumps({"result": None}), flush=True)
    return 1


def replan(args):
    """Nav2's replanning: every 1/--rate s a new goal, a dense path (5 cm) from the robot's axle
    (the newest odometry) along its heading, bending to the same goal (--dx, --dy ahead and to
    the left of where the robot was at the first goal); then the last goal's result."""
    import os
    c = ActionClient(args.domain, args.ns, args.timeout)
    if not c.matched:
        print(json.dumps({"matched": False}), flush=True)
        return 1
    odom = DataReader(c.dp, Topic(c.dp, f"rt/{args.ns}/odom", Odometry),
                      qos=Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(5)))
    def pose():
        until = time.monotonic() + 5
        last = None
        while last is None and time.monotonic() < until:
            for m in odom.take(N=10):
                last = m
            time.sleep(0.01)
        p = last.pose.pose
        return p.position.x, p.position.y, yaw(p.orientation)
    x0, y0, p0 = pose()
    gx = x0 + args.dx * math.cos(p0) - args.dy * math.sin(p0)
    gy = y0 + args.dx * math.sin(p0) + args.dy * math.cos(p0)
    print(json.dumps({"goal": [gx, gy]}), flush=True)
    goal_id, rseq = None, None
    t_first = time.monotonic()
    for k in range(args.goals):
        x, y, p = pose()
        # a quadratic Bezier from the axle along the heading to the goal, a pose every 5 cm
        lead = min(1.0, 0.5 * math.hypot(gx - x, gy - y))
        c1 = (x + lead * math.cos(p), y + lead * math.sin(p))
        n = max(2, int(math.hypot(gx - x, gy - y) / 0.05))
        pts = []
        for i in range(n + 1):
            s_ = i / n
            bx = (1 - s_) ** 2 * x + 2 * (1 - s_) * s_ * c1[0] + s_ * s_ * gx
            by = (1 - s_) ** 2 * y + 2 * (1 - s_) * s_ * c1[1] + s_ * s_ * gy
            pts.append((bx, by))
        now = time.time()
        hdr = Header(Time(int(now), int((now % 1) * 1e9)), "odom")
        q = Quaternion(0.0, 0.0, 0.0, 1.0)
        path = Path(hdr, [PoseStamped(hdr, Pose(Point(px, py, 0.0), q)) for (px, py) in pts])
        goal_id = UUID(list(os.urandom(16)))
        seq = c.next_seq()
        c.goal_w.write(SendGoalRequest(c.client, seq, goal_id, FollowPathGoal(path, "FollowPath", "", "")))
        r = c.reply(c.goal_r, seq, 5.0)
        print(json.dumps({"goal_response": None if r is None else {"k": k, "accepted": bool(r.accepted),
                                                                   "t": time.monotonic()}}), flush=True)
        rseq = c.next_seq()
        c.result_w.write(GetResultRequest(c.client, rseq, goal_id))
        until = t_first + (k + 1) / args.rate
        while time.monotonic() < until:
            for fb in c.feedback.take(N=100):
                print(json.dumps({"feedback": {"t": time.monotonic(), "speed": fb.feedback.speed,
                                               "distance_to_goal": fb.feedback.distance_to_goal}}), flush=True)
            time.sleep(0.01)
    print(json.dumps({"last_goal_sent": time.monotonic()}), flush=True)
    until = time.monotonic() + args.timeout
    while time.monotonic() < until:
        for fb in c.feedback.take(N=100):
            if bytes(fb.goal_id.uuid) == bytes(goal_id.uuid):
                print(json.dumps({"feedback": {"t": time.monotonic(), "speed": fb.feedback.speed,
                                               "distance_to_goal": fb.feedback.distance_to_goal}}), flush=True)
        res = c.reply(c.result_r, rseq, 0.0)
        if res is not None:
            print(json.dumps({"result": {"status": res.status, "error_code": res.result.error_code,
                                         "error_msg": res.result.error_msg, "t": time.monotonic()}}), flush=True)
            return 0
        time.sleep(0.01)
    print(json.dumps({"result": None}), flush=True)
    return 1


def send_tf(args):
    """A localisation's map -> odom on rt/tf at --rate Hz for --seconds: (--x, --y, --yaw), and
    from --change-at s on (or once the file --change-when exists) that plus (--dx, --dy, --dyaw)
    (a correction of the odometry's drift)."""
    dp = DomainParticipant(args.domain)
    w = DataWriter(dp, Topic(dp, "rt/tf", TFMessage), qos=Qos(Policy.Reliability.Reliable(1_000_000_000),
                                                               Policy.History.KeepLast(100)))
    until = time.monotonic() + args.timeout
    while not w.get_matched_subscriptions() and time.monotonic() < until:
        time.sleep(0.05)
    if not w.get_matched_subscriptions():
        print(json.dumps({"matched": False}), flush=True)
        return 1
    time.sleep(0.5)
    print(json.dumps({"matched": True, "t": time.monotonic()}), flush=True)
    start = time.monotonic()
    changed = False
    k = 0
    while time.monotonic() - start < args.seconds:
        el = time.monotonic() - start
        x, y, yw = args.x, args.y, args.yaw
        if (args.change_at > 0 and el >= args.change_at) or (args.change_when and os.path.exists(args.change_when)):
            x, y, yw = x + args.dx, y + args.dy, yw + args.dyaw
            if not changed:
                changed = True
                print(json.dumps({"changed": True, "t": time.monotonic()}), flush=True)
        now = time.time()
        hdr = Header(Time(int(now), int((now % 1) * 1e9)), args.parent)
        t = TransformStamped(hdr, args.child, Transform(Vector3(x, y, 0.0),
                                                         Quaternion(0.0, 0.0, math.sin(yw / 2), math.cos(yw / 2))))
        w.write(TFMessage([t]))
        k += 1
        time.sleep(max(0.0, start + k / args.rate - time.monotonic()))
    print(json.dumps({"sent": k}), flush=True)
    return 0


def flood(args):
    """--goals goals at --rate Hz, each a new goal id, a straight --dx m ahead of the robot's
    axle at the start: every response, then the result of the last one accepted."""
    import os
    c = ActionClient(args.domain, args.ns, args.timeout)
    if not c.matched:
        print(json.dumps({"matched": False}), flush=True)
        return 1
    odom = DataReader(c.dp, Topic(c.dp, f"rt/{args.ns}/odom", Odometry),
                      qos=Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(5)))
    last = None
    until = time.monotonic() + 5
    while last is None and time.monotonic() < until:
        for m in odom.take(N=10):
            last = m
        time.sleep(0.01)
    p = last.pose.pose
    x, y, yw = p.position.x, p.position.y, yaw(p.orientation)
    now = time.time()
    hdr = Header(Time(int(now), int((now % 1) * 1e9)), "odom")
    q = Quaternion(0.0, 0.0, math.sin(yw / 2), math.cos(yw / 2))
    n = int(args.dx / 0.05)
    path = Path(hdr, [PoseStamped(hdr, Pose(Point(x + i * 0.05 * math.cos(yw), y + i * 0.05 * math.sin(yw), 0.0), q))
                      for i in range(n + 1)])
    sent = []
    start = time.monotonic()
    for k in range(args.goals):
        gid = UUID(list(os.urandom(16)))
        seq = c.next_seq()
        c.goal_w.write(SendGoalRequest(c.client, seq, gid, FollowPathGoal(path, "", "", "")))
        sent.append((seq, gid))
        time.sleep(max(0.0, start + (k + 1) / args.rate - time.monotonic()))
    got = {}
    until = time.monotonic() + 10
    while len(got) < len(sent) and time.monotonic() < until:
        for m in c.goal_r.take(N=100):
            if m.client == c.client:
                got[m.seq] = bool(m.accepted)
        time.sleep(0.01)
    accepted = [gid for seq, gid in sent if got.get(seq)]
    print(json.dumps({"sent": len(sent), "answered": len(got), "accepted": len(accepted)}), flush=True)
    if not accepted:
        return 1
    rseq = c.next_seq()
    c.result_w.write(GetResultRequest(c.client, rseq, accepted[-1]))
    res = c.reply(c.result_r, rseq, args.timeout)
    print(json.dumps({"result": None if res is None else {"status": res.status, "error_code": res.result.error_code,
                                                          "error_msg": res.result.error_msg}}), flush=True)
    return 0


def cancel_unknown(args):
    import os
    c = ActionClient(args.domain, args.ns, args.timeout)
    if not c.matched:
        print(json.dumps({"matched": False}), flush=True)
        return 1
    seq = c.next_seq()
    c.cancel_w.write(CancelGoalRequest(c.client, seq, GoalInfo(UUID(list(os.urandom(16))), Time(0, 0))))
    cr = c.reply(c.cancel_r, seq, 10.0)
    print(json.dumps({"cancel_response": None if cr is None else {"return_code": cr.return_code,
                                                                 "goals": len(cr.goals_canceling)}}), flush=True)
    return 0 if cr is not None else 1


def send_garbage(args):
    dp = DomainParticipant(args.domain)
    w = DataWriter(dp, Topic(dp, f"rq/{args.ns}/follow_path/_action/send_goalRequest", SendGoalGarbage), qos=SERVICE_QOS)
    until = time.monotonic() + args.timeout
    while not w.get_matched_subscriptions() and time.monotonic() < until:
        time.sleep(0.05)
    if not w.get_matched_subscriptions():
        print(json.dumps({"matched": False}), flush=True)
        return 1
    # matched here does not mean the gateway has discovered this writer yet (RustDDS drops
    # data from writers it does not know): give discovery a second
    time.sleep(1.0)
    for k in range(args.repeat):
        hdr = Header(Time(0, 0), "odom")
        bad = GoalBadText(Path(hdr, []), [0xFF, 0xFE, 0x00], "", "")
        w.write(SendGoalGarbage(1, k + 1, UUID([7] * 16), bad))
    w.wait_for_acks(5_000_000_000)
    print(json.dumps({"matched": True, "sent": args.repeat}), flush=True)
    return 0


def probe_action(args):
    dp = DomainParticipant(args.domain)
    w = DataWriter(dp, Topic(dp, f"rq/{args.ns}/follow_path/_action/send_goalRequest", SendGoalRequest), qos=SERVICE_QOS)
    until = time.monotonic() + args.timeout
    while not w.get_matched_subscriptions() and time.monotonic() < until:
        time.sleep(0.05)
    print(json.dumps({"matched": len(w.get_matched_subscriptions()) > 0}), flush=True)
    return 0


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("mode", choices=["listen", "send-path", "send-twist", "follow-path", "cancel-unknown",
                                     "send-garbage", "probe-action", "replan", "send-tf", "flood"])
    ap.add_argument("--domain", type=int, default=0)
    ap.add_argument("--topic", default="")
    ap.add_argument("--ns", default="")
    ap.add_argument("--cancel-after", type=float, default=0.0)
    ap.add_argument("--goals", type=int, default=15)
    ap.add_argument("--parent", default="map")
    ap.add_argument("--child", default="odom")
    ap.add_argument("--x", type=float, default=0.0)
    ap.add_argument("--y", type=float, default=0.0)
    ap.add_argument("--dyaw", type=float, default=0.0)
    ap.add_argument("--change-at", type=float, default=0.0)
    ap.add_argument("--change-when", default="", help="send-tf: change once this file exists")
    ap.add_argument("--dx", type=float, default=4.0)
    ap.add_argument("--dy", type=float, default=1.5)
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
    modes = {"listen": listen, "send-path": send_path, "send-twist": send_twist, "follow-path": follow_path,
             "replan": replan, "send-tf": send_tf, "flood": flood, "cancel-unknown": cancel_unknown, "send-garbage": send_garbage, "probe-action": probe_action}
    sys.exit(modes[args.mode](args))


if __name__ == "__main__":
    main()
