"""The rosbag2 MCAP storage format: the constants writer and reader agree on."""

from __future__ import annotations

import struct

PROFILE = "ros2"
SCHEMA_ENCODING = "ros2msg"
MESSAGE_ENCODING = "cdr"
#: Uncompressed bytes after which a chunk is closed and written (the mcap writer's default).
DEFAULT_CHUNK_SIZE = 1024 * 1024
#: Chunk compression of every recording (the live recorder's and ``gear-sim simulate --out``):
#: none. The sample blocks, nine tenths of the bytes, are noisy float64 that lz4 shrinks by a
#: few per cent and zstd by under a fifth, at a cost comparable to simulating them
#: (``benchmarks/bench_offline_writing.py``). ``BagWriter(compression="lz4" | "zstd")`` for less disk.
CHUNK_COMPRESSION = ""
#: What ``--compression`` of the recorder and of ``gear-sim simulate --out`` offers, and the
#: writer's name of each ("none" is ``""``).
COMPRESSION_CHOICES = {"none": "", "lz4": "lz4", "zstd": "zstd"}

MCAP_MAGIC = b"\x89MCAP0\r\n"
RECORD_HEADER = struct.Struct("<BQ")  # opcode, content length
#: Opcode, length, channel id, sequence, log time, publish time: a message record minus its data.
MESSAGE_RECORD_OVERHEAD = 1 + 8 + 2 + 4 + 8 + 8
MAX_TIME_NS = 2**64 - 1  # MCAP times are uint64
