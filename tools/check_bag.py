#!/usr/bin/env python3
"""Check a ROS 1 bag with the PyPI `rosbags` reader, an implementation independent of ksi-record.

In: one or more .bag paths. Out: per-topic message counts, types and MD5 sums on stdout; exit
status 0 when every file opens through its index (bag header, chunk infos, index records), every
connection's MD5 sum equals the one rosbags computes from the connection's own message
definition (and, for types rosbags ships for ROS 1 Noetic, the one of its own definition), every
message deserialises with that definition and the index's message counts match the messages
read; 1 when anything fails, 2 on bad usage.

    pip install rosbags
    python3 tools/check_bag.py march.bag
"""

import sys
from collections import Counter


def check(path: str) -> bool:
    from rosbags.rosbag1 import Reader
    from rosbags.typesys import Stores, get_typestore, get_types_from_msg

    noetic = get_typestore(Stores.ROS1_NOETIC)
    ok = True
    counts: Counter = Counter()
    try:
        with Reader(path) as reader:
            store = get_typestore(Stores.EMPTY)
            for c in reader.connections:
                text = c.msgdef.data if hasattr(c.msgdef, "data") else c.msgdef
                store.register(get_types_from_msg_tree(text, c.msgtype, get_types_from_msg))
            for c in reader.connections:
                own = store.generate_msgdef(c.msgtype)[1]
                if own != c.digest:
                    print(f"{path}: {c.topic}: md5 {c.digest} but its definition hashes to {own}")
                    ok = False
                if c.msgtype in noetic.types and noetic.generate_msgdef(c.msgtype)[1] != c.digest:
                    print(f"{path}: {c.topic}: md5 {c.digest} differs from ROS 1 Noetic's {c.msgtype}")
                    ok = False
            for c, _t, raw in reader.messages():
                msg = store.deserialize_ros1(raw, c.msgtype)
                counts[c.topic] += 1
                if c.msgtype == "geometry_msgs/msg/PoseStamped":
                    p = msg.pose.position
                    print(f"  {c.topic}: lon {p.x:.6f} lat {p.y:.6f} alt {p.z:.2f}")
            for c in reader.connections:
                if c.msgcount != counts[c.topic]:
                    print(f"{path}: {c.topic}: index says {c.msgcount} messages, read {counts[c.topic]}")
                    ok = False
            for c in reader.connections:
                print(f"  {c.topic}: {counts[c.topic]} x {c.msgtype} ({c.digest})")
            print(f"{path}: {sum(counts.values())} messages, {len(reader.connections)} connections, "
                  f"duration {(reader.end_time - reader.start_time) / 1e9:.2f} s")
    except Exception as e:  # any reader or decoder failure fails the check
        print(f"{path}: error after {sum(counts.values())} messages: {type(e).__name__}: {e}")
        ok = False
    return ok


def get_types_from_msg_tree(text: str, msgtype: str, parse) -> dict:
    """All types of a ROS 1 connection definition: the top one and each `MSG:` section."""
    sections = text.split("=" * 80 + "\n")
    types = dict(parse(sections[0], msgtype))
    for s in sections[1:]:
        head, _, body = s.partition("\n")
        name = head.removeprefix("MSG: ").strip()
        pkg, _, short = name.partition("/")
        types.update(parse(body, f"{pkg}/msg/{short}"))
    return types


def main() -> int:
    if len(sys.argv) < 2:
        print(__doc__)
        return 2
    ok = all([check(p) for p in sys.argv[1:]])
    print("OK" if ok else "FAILED")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
