"""Make a killed recorder's MCAP bag readable: ``python -m vtrack_ros.analysis.recover BAG``.

After a SIGKILL (or a power loss) the recorder's bag holds a valid MCAP data section up to the
last flush (header, schemas, channels, chunks with message indexes) but no summary, footer or
``metadata.yaml``. :func:`recover` keeps every complete record, reads the messages back with
a linear scan and writes them into a new, finalised bag (``BAG_recovered`` by default) with
the same topics, types, definitions and offered QoS. The original is left untouched.
"""

from __future__ import annotations

import argparse
import os
import shutil
import struct
import sys
import tempfile
from pathlib import Path

from rosbags.interfaces import ConnectionExtRosbag2
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
from rosbags.rosbag2.errors import ReaderError
from rosbags.rosbag2.storage_mcap import McapReader
from rosbags.typesys import Stores, get_typestore

MAGIC = b"\x89MCAP0\r\n"
DATA_END, FOOTER = 0x0F, 0x02


def data_length(path: Path) -> int:
    """Bytes of ``path`` up to the end of its last complete record before any DataEnd."""
    size = path.stat().st_size
    with path.open("rb") as f:
        if f.read(8) != MAGIC:
            raise ReaderError(f"{path} is not an MCAP file")
        end = 8
        while end + 9 <= size:
            op, length = struct.unpack("<BQ", f.read(9))
            if op == DATA_END or end + 9 + length > size:
                break
            end += 9 + length
            f.seek(end)
    return end


def _closed_copy(mcap: Path, tmp: Path) -> None:
    """Copy of the complete records of ``mcap``, closed by DataEnd and a summary-less footer."""
    shutil.copyfile(mcap, tmp)
    os.truncate(tmp, data_length(mcap))
    with tmp.open("ab") as f:
        f.write(struct.pack("<BQI", DATA_END, 4, 0))
        f.write(struct.pack("<BQQQI", FOOTER, 20, 0, 0, 0) + MAGIC)


def recover(bag: Path, out: Path | None = None) -> tuple[Path, dict[str, int]]:
    """Write the readable part of ``bag`` (a directory or its ``.mcap``) to ``out``.

    Returns the new bag's path and its message counts per topic.
    """
    files = [bag] if bag.is_file() else sorted(bag.glob("*.mcap"))
    if not files:
        raise ReaderError(f"no .mcap file in {bag}")
    out = out or bag.with_name(bag.name.removesuffix(".mcap") + "_recovered")
    typestore = get_typestore(Stores.ROS2_JAZZY)
    counts: dict[str, int] = {}
    with (
        tempfile.TemporaryDirectory() as tmpdir,
        Writer(out, version=9, storage_plugin=StoragePlugin.MCAP) as writer,
    ):
        conns: dict[tuple[str, str], object] = {}
        for mcap in files:
            tmp = Path(tmpdir) / mcap.name
            _closed_copy(mcap, tmp)
            reader = McapReader(tmp)
            reader.open()
            try:
                for conn, timestamp, data in reader.messages_scan(reader.connections):
                    key = (conn.topic, conn.msgtype)
                    if key not in conns:
                        ext = conn.ext
                        qos = (
                            ext.offered_qos_profiles
                            if isinstance(ext, ConnectionExtRosbag2)
                            else []
                        )
                        conns[key] = writer.add_connection(
                            conn.topic,
                            conn.msgtype,
                            msgdef=conn.msgdef.data,
                            rihs01=typestore.hash_rihs01(conn.msgtype),
                            offered_qos_profiles=qos,
                        )
                    writer.write(conns[key], timestamp, data)
                    counts[conn.topic] = counts.get(conn.topic, 0) + 1
            finally:
                reader.close()
    return out, counts


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m vtrack_ros.analysis.recover", description=__doc__.splitlines()[0]
    )
    parser.add_argument("bag", type=Path, help="bag directory (or its .mcap file)")
    parser.add_argument(
        "-o", "--output", type=Path, help="new bag directory (default BAG_recovered)"
    )
    args = parser.parse_args(argv)
    try:
        out, counts = recover(args.bag, args.output)
    except (ReaderError, WriterError, OSError) as exc:
        print(f"recover: {exc}", file=sys.stderr)
        return 2
    print(f"{out}: " + ", ".join(f"{t} {n}" for t, n in sorted(counts.items())))
    return 0


if __name__ == "__main__":
    sys.exit(main())
