#!/usr/bin/env python3
"""A ROS 2 robot played by Eclipse Cyclone DDS (PyPI cyclonedds) for the gateway's interop
tests (tests/cyclone_interop.rs). It speaks ROS 2's DDS naming: topic rt/<name>, type
<pkg>::msg::dds_::<Type>_, plain CDR.

    cyclone_peer.py publish --domain 7 --sample scan='<LaserScan JSON>' --sample odom='...'
        Publishes each sample (in order, per topic) once a reader has matched its topic
        (DDS drops what is written before) and prints "matched" then; waits for the
        readers' acknowledgements, prints "acked", then stays until its stdin closes.
        A bare `--sample wait` is a pause: the peer waits for the acknowledgements of what
        it wrote so far, prints "waiting" and goes on when a line arrives on its stdin (so
        the other side can also see the match, or act, before the next samples).
        `--sample topic=@FILE` reads the sample's JSON from FILE (for samples too large
        for a command line).
    cyclone_peer.py subscribe --domain 7 --topic cmd_vel --count 1
        Prints "ready" once its reader has matched a writer, then reads COUNT samples and
        prints each as one JSON line.
    cyclone_peer.py robot --domain 7 --rate 5 --image-size 512x128 --topic pose --count 1
        Plays a robot standing still in a round room: publishes a 360-beam scan, its
        odometry (frame odom, child base_footprint) and a textured rgb8 camera image, all
        stamped now, RATE times a second until its stdin closes. Prints "matched" once a
        reader has matched each of the three, and each of the first COUNT samples read on
        TOPIC as one JSON line.

JSON has no NaN: serde_json writes a NaN float as null, and the peer reads every null
back as NaN (no field of these messages is optional).

Topics: scan (sensor_msgs/LaserScan on rt/scan), odom (nav_msgs/Odometry on rt/odom),
image (sensor_msgs/Image on rt/camera/image_raw), cmd_vel (geometry_msgs/Twist on
rt/cmd_vel), cmd_vel_stamped (geometry_msgs/TwistStamped on rt/cmd_vel), pose (geometry_msgs/PoseWithCovarianceStamped on rt/aifnav/pose), markers
(visualization_msgs/MarkerArray on rt/aifnav/map_markers, transient-local), goal_pose
(geometry_msgs/PoseStamped on rt/aifnav/goal_pose), goal_image (sensor_msgs/Image on
rt/aifnav/goal_image), rig_front, rig_left, rig_right (sensor_msgs/Image on
rt/rig/<name>/image_raw: a camera rig). Exits 2 when nothing matches or arrives before the deadline.
"""

import argparse
import dataclasses
import json
import math
import select
import sys
import time
import typing
from dataclasses import dataclass

import cyclonedds.idl.types as t
from cyclonedds.core import Policy, Qos
from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration


def ros(pkg, name):
    return f"{pkg}::msg::dds_::{name}_"


@dataclass
class Time(IdlStruct, typename=ros("builtin_interfaces", "Time")):
    sec: t.int32
    nanosec: t.uint32


@dataclass
class Duration(IdlStruct, typename=ros("builtin_interfaces", "Duration")):
    sec: t.int32
    nanosec: t.uint32


@dataclass
class Header(IdlStruct, typename=ros("std_msgs", "Header")):
    stamp: Time
    frame_id: str


@dataclass
class ColorRGBA(IdlStruct, typename=ros("std_msgs", "ColorRGBA")):
    r: t.float32
    g: t.float32
    b: t.float32
    a: t.float32


@dataclass
class Point(IdlStruct, typename=ros("geometry_msgs", "Point")):
    x: t.float64
    y: t.float64
    z: t.float64


@dataclass
class Vector3(IdlStruct, typename=ros("geometry_msgs", "Vector3")):
    x: t.float64
    y: t.float64
    z: t.float64


@dataclass
class Quaternion(IdlStruct, typename=ros("geometry_msgs", "Quaternion")):
    x: t.float64
    y: t.float64
    z: t.float64
    w: t.float64


@dataclass
class Pose(IdlStruct, typename=ros("geometry_msgs", "Pose")):
    position: Point
    orientation: Quaternion


@dataclass
class PoseStamped(IdlStruct, typename=ros("geometry_msgs", "PoseStamped")):
    header: Header
    pose: Pose


@dataclass
class PoseWithCovariance(IdlStruct, typename=ros("geometry_msgs", "PoseWithCovariance")):
    pose: Pose
    covariance: t.array[t.float64, 36]


@dataclass
class PoseWithCovarianceStamped(
    IdlStruct, typename=ros("geometry_msgs", "PoseWithCovarianceStamped")
):
    header: Header
    pose: PoseWithCovariance


@dataclass
class Twist(IdlStruct, typename=ros("geometry_msgs", "Twist")):
    linear: Vector3
    angular: Vector3


@dataclass
class TwistStamped(IdlStruct, typename=ros("geometry_msgs", "TwistStamped")):
    header: Header
    twist: Twist


@dataclass
class TwistWithCovariance(IdlStruct, typename=ros("geometry_msgs", "TwistWithCovariance")):
    twist: Twist
    covariance: t.array[t.float64, 36]


@dataclass
class LaserScan(IdlStruct, typename=ros("sensor_msgs", "LaserScan")):
    header: Header
    angle_min: t.float32
    angle_max: t.float32
    angle_increment: t.float32
    time_increment: t.float32
    scan_time: t.float32
    range_min: t.float32
    range_max: t.float32
    ranges: t.sequence[t.float32]
    intensities: t.sequence[t.float32]


@dataclass
class Image(IdlStruct, typename=ros("sensor_msgs", "Image")):
    header: Header
    height: t.uint32
    width: t.uint32
    encoding: str
    is_bigendian: t.uint8
    step: t.uint32
    data: t.sequence[t.uint8]


@dataclass
class CompressedImage(IdlStruct, typename=ros("sensor_msgs", "CompressedImage")):
    header: Header
    format: str
    data: t.sequence[t.uint8]


@dataclass
class Odometry(IdlStruct, typename=ros("nav_msgs", "Odometry")):
    header: Header
    child_frame_id: str
    pose: PoseWithCovariance
    twist: TwistWithCovariance


@dataclass
class UVCoordinate(IdlStruct, typename=ros("visualization_msgs", "UVCoordinate")):
    u: t.float32
    v: t.float32


@dataclass
class MeshFile(IdlStruct, typename=ros("visualization_msgs", "MeshFile")):
    filename: str
    data: t.sequence[t.uint8]


@dataclass
class Marker(IdlStruct, typename=ros("visualization_msgs", "Marker")):
    header: Header
    ns: str
    id: t.int32
    type: t.int32
    action: t.int32
    pose: Pose
    scale: Vector3
    color: ColorRGBA
    lifetime: Duration
    frame_locked: bool
    points: t.sequence[Point]
    colors: t.sequence[ColorRGBA]
    texture_resource: str
    texture: CompressedImage
    uv_coordinates: t.sequence[UVCoordinate]
    text: str
    mesh_resource: str
    mesh_file: MeshFile
    mesh_use_embedded_materials: bool


@dataclass
class MarkerArray(IdlStruct, typename=ros("visualization_msgs", "MarkerArray")):
    markers: t.sequence[Marker]


# name -> (DDS topic, type, transient-local)
TOPICS = {
    "scan": ("rt/scan", LaserScan, False),
    "odom": ("rt/odom", Odometry, False),
    "image": ("rt/camera/image_raw", Image, False),
    "cmd_vel": ("rt/cmd_vel", Twist, False),
    # The same topic with `[topics] cmd_vel_stamped` (as Jazzy's Nav2 takes it).
    "cmd_vel_stamped": ("rt/cmd_vel", TwistStamped, False),
    "pose": ("rt/aifnav/pose", PoseWithCovarianceStamped, False),
    "markers": ("rt/aifnav/map_markers", MarkerArray, True),
    "goal_pose": ("rt/aifnav/goal_pose", PoseStamped, False),
    "goal_image": ("rt/aifnav/goal_image", Image, False),
    # A rig of three cameras (the rig test's profile names these topics).
    "rig_front": ("rt/rig/front/image_raw", Image, False),
    "rig_left": ("rt/rig/left/image_raw", Image, False),
    "rig_right": ("rt/rig/right/image_raw", Image, False),
}


def struct_of(hint):
    """The IdlStruct class a field holds (directly or as sequence elements), or None."""
    if isinstance(hint, type) and issubclass(hint, IdlStruct):
        return hint
    for arg in typing.get_args(hint):
        found = struct_of(arg)
        if found is not None:
            return found
        sub = getattr(arg, "subtype", None)
        if sub is not None:
            found = struct_of(sub)
            if found is not None:
                return found
    return None


def nan_for_null(v):
    """JSON null (serde_json's NaN) back to NaN, in lists too."""
    if v is None:
        return float("nan")
    if isinstance(v, list):
        return [nan_for_null(x) for x in v]
    return v


def build(cls, value):
    """An instance of `cls` from its JSON form (the gateway's serde field names)."""
    hints = typing.get_type_hints(cls, include_extras=True)
    kwargs = {}
    for f in dataclasses.fields(cls):
        v = nan_for_null(value[f.name])
        inner = struct_of(hints[f.name])
        if inner is not None:
            v = [build(inner, x) for x in v] if isinstance(v, list) else build(inner, v)
        kwargs[f.name] = v
    return cls(**kwargs)


def qos(transient):
    return Qos(
        Policy.Reliability.Reliable(duration(seconds=1)),
        Policy.History.KeepLast(10),
        Policy.Durability.TransientLocal if transient else Policy.Durability.Volatile,
    )


WAIT = "wait"


def publish(participant, samples, deadline):
    writers = {}
    for name, _ in samples:
        if name != WAIT and name not in writers:
            dds_topic, cls, transient = TOPICS[name]
            topic = Topic(participant, dds_topic, cls, qos=qos(transient))
            writers[name] = (DataWriter(participant, topic, qos=qos(transient)), cls)
    end = time.monotonic() + deadline
    for name, (w, _) in writers.items():
        while w.get_publication_matched_status().current_count == 0:
            if time.monotonic() > end:
                print(f"no reader matched {TOPICS[name][0]} within {deadline} s", file=sys.stderr)
                return 2
            time.sleep(0.01)
    print("matched", flush=True)
    for name, value in samples:
        if name == WAIT:
            for w, _ in writers.values():
                w.wait_for_acks(duration(seconds=deadline))
            print("waiting", flush=True)
            if not sys.stdin.readline():
                return 0
            continue
        w, cls = writers[name]
        w.write(build(cls, value))
    for w, _ in writers.values():
        w.wait_for_acks(duration(seconds=deadline))
    print("acked", flush=True)
    sys.stdin.read()
    return 0


def subscribe(participant, name, count, deadline):
    dds_topic, cls, transient = TOPICS[name]
    topic = Topic(participant, dds_topic, cls, qos=qos(transient))
    reader = DataReader(participant, topic, qos=qos(transient))
    end = time.monotonic() + deadline
    # Ready once the reader knows a writer: a volatile reader takes only what is written
    # after it matched (the other side waits for its own match too).
    while reader.get_subscription_matched_status().current_count == 0:
        if time.monotonic() > end:
            print(f"no writer matched {dds_topic} within {deadline} s", file=sys.stderr)
            return 2
        time.sleep(0.01)
    print("ready", flush=True)
    got = 0
    while got < count:
        for sample in reader.take(N=count - got):
            print(json.dumps(dataclasses.asdict(sample)), flush=True)
            got += 1
        if got < count:
            if time.monotonic() > end:
                print(f"only {got} of {count} samples on {dds_topic} within {deadline} s",
                      file=sys.stderr)
                return 2
            time.sleep(0.01)
    return 0


def robot(participant, rate, size, name, count, deadline):
    width, height = (int(v) for v in size.split("x"))
    writers = {}
    for topic in ("scan", "odom", "image"):
        dds_topic, cls, transient = TOPICS[topic]
        writers[topic] = DataWriter(
            participant, Topic(participant, dds_topic, cls, qos=qos(transient)), qos=qos(transient)
        )
    dds_topic, cls, transient = TOPICS[name]
    reader = DataReader(participant, Topic(participant, dds_topic, cls, qos=qos(transient)),
                        qos=qos(transient))
    n = 360
    inc = 2.0 * math.pi / n
    ranges = [2.0 + 0.6 * math.sin(3.0 * i * inc) + 0.3 * math.cos(7.0 * i * inc) for i in range(n)]
    pixels = [((x * 7 + y * 13) ^ (x * y // 5)) % 256 for y in range(height) for x in range(width)
              for _ in range(3)]
    end = time.monotonic() + deadline
    matched = False
    got = 0
    while True:
        now = time.time()
        stamp = Time(sec=int(now), nanosec=int((now % 1.0) * 1e9))
        writers["scan"].write(LaserScan(
            header=Header(stamp=stamp, frame_id="base_scan"), angle_min=0.0,
            angle_max=inc * (n - 1), angle_increment=inc, time_increment=0.0, scan_time=0.2,
            range_min=0.12, range_max=12.0, ranges=ranges, intensities=[]))
        writers["odom"].write(Odometry(
            header=Header(stamp=stamp, frame_id="odom"), child_frame_id="base_footprint",
            pose=PoseWithCovariance(
                pose=Pose(position=Point(x=0.0, y=0.0, z=0.0),
                          orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)),
                covariance=[0.0] * 36),
            twist=TwistWithCovariance(
                twist=Twist(linear=Vector3(x=0.0, y=0.0, z=0.0),
                            angular=Vector3(x=0.0, y=0.0, z=0.0)),
                covariance=[0.0] * 36)))
        writers["image"].write(Image(
            header=Header(stamp=stamp, frame_id="camera"), height=height, width=width,
            encoding="rgb8", is_bigendian=0, step=3 * width, data=pixels))
        if not matched and all(
            w.get_publication_matched_status().current_count > 0 for w in writers.values()
        ):
            matched = True
            print("matched", flush=True)
        for sample in reader.take(N=16):
            if got < count:
                print(json.dumps(dataclasses.asdict(sample)), flush=True)
                got += 1
        if not matched and time.monotonic() > end:
            print(f"no reader matched the robot's topics within {deadline} s", file=sys.stderr)
            return 2
        ready, _, _ = select.select([sys.stdin], [], [], 1.0 / rate)
        if ready and not sys.stdin.readline():
            return 0


def main():
    p = argparse.ArgumentParser()
    p.add_argument("command", choices=["publish", "subscribe", "robot"])
    p.add_argument("--domain", type=int, default=0)
    p.add_argument("--sample", action="append", default=[], help="TOPIC=JSON (publish)")
    p.add_argument("--topic", help="topic to read (subscribe)")
    p.add_argument("--count", type=int, default=1)
    p.add_argument("--deadline", type=float, default=30.0, help="seconds")
    p.add_argument("--rate", type=float, default=5.0, help="samples a second (robot)")
    p.add_argument("--image-size", default="512x128", help="WIDTHxHEIGHT (robot)")
    a = p.parse_args()
    participant = DomainParticipant(a.domain)
    if a.command == "publish":
        samples = []
        for s in a.sample:
            name, _, value = s.partition("=")
            if value.startswith("@"):
                # Too large for a command line (a big image): the JSON is in that file.
                with open(value[1:], encoding="utf-8") as f:
                    value = f.read()
            samples.append((name, None if name == WAIT else json.loads(value)))
        return publish(participant, samples, a.deadline)
    if a.command == "robot":
        return robot(participant, a.rate, a.image_size, a.topic, a.count, a.deadline)
    return subscribe(participant, a.topic, a.count, a.deadline)


if __name__ == "__main__":
    sys.exit(main())
