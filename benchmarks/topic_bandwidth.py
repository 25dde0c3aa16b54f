"""Bytes per second of every topic of a recording: what a link between hosts must carry.

Usage::

    python benchmarks/topic_bandwidth.py FILE.mcap [FILE.mcap ...]

For each topic: messages, message bytes (the CDR payload DDS carries, without its headers), the
rate in messages and in bytes per second of the topic's own span (its first to last log time),
and the share of the recording's bytes. Read with the ``mcap`` package's reader, without
decoding. Sizing a fleet over several hosts: the per-gearbox lines times the gearboxes whose
topics cross a link (see README, "Fleets and DDS").
"""

from __future__ import annotations

import argparse
import sys
from collections import defaultdict

from mcap.reader import make_reader


def bandwidth(path: str) -> list[tuple[str, int, int, float]]:
    """``(topic, messages, payload bytes, span in s)`` per topic, by topic name."""
    counts: dict[str, int] = defaultdict(int)
    sizes: dict[str, int] = defaultdict(int)
    first: dict[str, int] = {}
    last: dict[str, int] = {}
    with open(path, "rb") as stream:
        for _, channel, message in make_reader(stream).iter_messages():
            topic = channel.topic
            counts[topic] += 1
            sizes[topic] += len(message.data)
            first.setdefault(topic, message.log_time)
            last[topic] = message.log_time
    return [(topic, counts[topic], sizes[topic], (last[topic] - first[topic]) / 1e9)
            for topic in sorted(counts)]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("files", nargs="+", metavar="FILE.mcap")
    args = parser.parse_args(argv)
    for path in args.files:
        rows = bandwidth(path)
        total = sum(size for _, _, size, _ in rows) or 1
        print(f"{path}")
        print(f"  {'topic':<44} {'messages':>9} {'MB':>8} {'msg/s':>8} {'kB/s':>9} {'share':>6}")
        for topic, count, size, span_s in rows:
            rate = count / span_s if span_s > 0 else float("nan")
            throughput = size / span_s / 1e3 if span_s > 0 else float("nan")
            print(f"  {topic:<44} {count:9d} {size / 1e6:8.2f} {rate:8.1f} {throughput:9.1f} "
                  f"{100 * size / total:5.1f}%")
    return 0


if __name__ == "__main__":
    sys.exit(main())
