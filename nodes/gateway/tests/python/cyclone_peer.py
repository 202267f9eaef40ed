#!/usr/bin/env python3
"""A ROS 2 robot played by Eclipse Cyclone DDS (PyPI cyclonedds): publishes ROS messages
under ROS 2's DDS naming (topic rt/<name>, type <pkg>::msg::dds_::<Type>_) for the
gateway's interop tests (tests/cyclone_interop.rs).

    cyclone_peer.py publish-scan --domain 7 --topic rt/scan --value '<LaserScan as JSON>'

Waits until a reader has matched (DDS drops what is written before), writes the sample
(reliable), waits for the reader's acknowledgement, prints "acked" and then stays until
its stdin closes, so the reader's side decides when the run is over. Exits 2 when nothing
matches before the deadline.
"""

import argparse
import json
import sys
import time
from dataclasses import dataclass

import cyclonedds.idl.types as t
from cyclonedds.core import Policy, Qos
from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.pub import DataWriter
from cyclonedds.topic import Topic
from cyclonedds.util import duration


@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: t.int32
    nanosec: t.uint32


@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time
    frame_id: str


@dataclass
class LaserScan(IdlStruct, typename="sensor_msgs::msg::dds_::LaserScan_"):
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


def laser_scan(v):
    h = v["header"]
    return LaserScan(
        header=Header(stamp=Time(**h["stamp"]), frame_id=h["frame_id"]),
        **{k: v[k] for k in ("angle_min", "angle_max", "angle_increment", "time_increment",
                             "scan_time", "range_min", "range_max", "ranges", "intensities")},
    )


def wait_matched(writer, deadline_s):
    end = time.monotonic() + deadline_s
    while time.monotonic() < end:
        if writer.get_publication_matched_status().current_count > 0:
            return True
        time.sleep(0.01)
    return False


def main():
    p = argparse.ArgumentParser()
    p.add_argument("command", choices=["publish-scan"])
    p.add_argument("--domain", type=int, default=0)
    p.add_argument("--topic", default="rt/scan")
    p.add_argument("--value", required=True, help="the message as JSON")
    p.add_argument("--deadline", type=float, default=30.0, help="seconds to wait for a match")
    a = p.parse_args()

    participant = DomainParticipant(a.domain)
    qos = Qos(Policy.Reliability.Reliable(duration(seconds=1)), Policy.History.KeepLast(10),
              Policy.Durability.Volatile)
    topic = Topic(participant, a.topic, LaserScan, qos=qos)
    writer = DataWriter(participant, topic, qos=qos)
    if not wait_matched(writer, a.deadline):
        print(f"no reader matched {a.topic} within {a.deadline} s", file=sys.stderr)
        return 2
    print("matched", flush=True)
    writer.write(laser_scan(json.loads(a.value)))
    writer.wait_for_acks(duration(seconds=a.deadline))
    print("acked", flush=True)
    sys.stdin.read()
    return 0


if __name__ == "__main__":
    sys.exit(main())
