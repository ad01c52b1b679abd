#!/usr/bin/env python3
"""Check a ROS 2 MCAP file with the reference Python readers (PyPI `mcap`, `mcap-ros2-support`).

In: one or more .mcap paths. Out: per-topic message counts and schema names on stdout; exit
status 0 when every message of every file decodes with its embedded ros2msg schema, 1 when any
does not (or a file cannot be read), 2 on bad usage. Used to cross-check ksi-record's writer
against an independent CDR/schema implementation.

    pip install mcap mcap-ros2-support
    python3 tools/check_mcap.py session.mcap
"""

import sys
from collections import Counter


def check(path: str) -> bool:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    counts: Counter = Counter()
    schemas: dict = {}
    ok = True
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        if summary is None:
            print(f"{path}: no summary section (file not finished?)")
            ok = False
        try:
            for schema, channel, message, decoded in reader.iter_decoded_messages():
                counts[channel.topic] += 1
                schemas[channel.topic] = (schema.name if schema else "-", channel.message_encoding)
                if decoded is None:
                    print(f"{path}: {channel.topic} at log time {message.log_time}: decoded to None")
                    ok = False
        except Exception as e:  # any reader or decoder failure fails the check
            print(f"{path}: error after {sum(counts.values())} messages: {type(e).__name__}: {e}")
            ok = False
    if summary is not None and summary.statistics is not None:
        by_id = summary.statistics.channel_message_counts
        for cid, ch in summary.channels.items():
            if by_id.get(cid, 0) != counts.get(ch.topic, 0):
                print(f"{path}: {ch.topic}: statistics say {by_id.get(cid, 0)} messages, decoded {counts.get(ch.topic, 0)}")
                ok = False
    print(f"{path}:")
    for topic in sorted(counts):
        name, enc = schemas[topic]
        print(f"  {topic:45s} {counts[topic]:6d}  {name} ({enc})")
    print(f"  {'OK' if ok else 'FAILED'}: {sum(counts.values())} messages")
    return ok


def main(argv: list) -> int:
    if len(argv) < 2:
        print(__doc__.strip(), file=sys.stderr)
        return 2
    try:
        import mcap.reader  # noqa: F401
        import mcap_ros2.decoder  # noqa: F401
    except ImportError as e:
        print(f"missing Python package: {e}; pip install mcap mcap-ros2-support", file=sys.stderr)
        return 2
    results = []
    for p in argv[1:]:
        try:
            results.append(check(p))
        except OSError as e:
            print(f"{p}: {e}")
            results.append(False)
    return 0 if all(results) else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv))
