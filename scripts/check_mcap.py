#!/usr/bin/env python3
"""Reads a run directory's run.mcap with an outside reader, Python's `mcap` package (issue 18),
and checks it against the run's postcard logs without the project's code: every channel is
there with its schema, every message is JSON, log times do not go back, the summary's counts
are the messages read, and each logged topic has as many messages as its log has records
(log/*.bin and wall/*.bin are u32 little-endian length-prefixed records).

Usage: scripts/check_mcap.py RUN_DIR   (exit 0: all checks passed; 1: one failed)
"""
import json
import struct
import sys
from collections import Counter
from pathlib import Path

from mcap.reader import make_reader

CHANNELS = {
    "/sensors": "truck.SensorFrame",
    "/gps": "foxglove.LocationFix",
    "/actuation": "truck.Actuation",
    "/plan_request": "truck.PlanRequest",
    "/path": "truck.Path",
    "/controller_state": "truck.ControllerState",
    "/truth": "truck.Truth",
    "/can": "truck.CanFrame",
    "/controller_timing": "truck.ControllerTiming",
    "/planner_timing": "truck.PlannerTiming",
    "/plant_timing": "truck.PlantTiming",
    "/tf": "foxglove.FrameTransform",
    "/scene/static": "foxglove.SceneUpdate",
    "/scene/map": "foxglove.SceneUpdate",
    "/scene/tracks": "foxglove.SceneUpdate",
    "/scene/world": "foxglove.SceneUpdate",
    "/scene/path": "foxglove.SceneUpdate",
    "/mpc/prediction": "foxglove.SceneUpdate",
}

# Channel -> the postcard log with one record per message.
LOGS = {
    "/sensors": "log/sensors.bin",
    "/actuation": "log/actuation.bin",
    "/plan_request": "log/plan_request.bin",
    "/path": "log/path.bin",
    "/controller_state": "log/controller_state.bin",
    "/truth": "log/truth.bin",
    "/controller_timing": "wall/controller_timing.bin",
    "/planner_timing": "wall/planner_timing.bin",
    "/plant_timing": "wall/plant_timing.bin",
}


def records(path: Path) -> int:
    data = path.read_bytes()
    i = n = 0
    while i < len(data):
        if i + 4 > len(data):
            raise ValueError(f"{path}: truncated length prefix")
        (length,) = struct.unpack_from("<I", data, i)
        i += 4 + length
        n += 1
    if i != len(data):
        raise ValueError(f"{path}: truncated record")
    return n


def main() -> int:
    if len(sys.argv) != 2:
        print(__doc__, file=sys.stderr)
        return 1
    run = Path(sys.argv[1])
    failures = []
    counts = Counter()
    last_log = 0
    with open(run / "run.mcap", "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        if summary is None or summary.statistics is None:
            print("check_mcap: run.mcap has no summary or statistics", file=sys.stderr)
            return 1
        found = {
            c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()
        }
        if found != CHANNELS:
            failures.append(f"channels: {sorted(found.items())} != {sorted(CHANNELS.items())}")
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            if channel.message_encoding != "json" or schema.encoding != "jsonschema":
                failures.append(f"{channel.topic}: {channel.message_encoding}/{schema.encoding}")
                break
            json.loads(message.data)
            if message.log_time < last_log:
                failures.append(f"{channel.topic}: log time goes back at {message.log_time}")
                break
            last_log = message.log_time
            counts[channel.topic] += 1
        stats = summary.statistics
        for cid, c in summary.channels.items():
            if stats.channel_message_counts.get(cid, 0) != counts[c.topic]:
                failures.append(
                    f"{c.topic}: statistics {stats.channel_message_counts.get(cid, 0)}, read {counts[c.topic]}"
                )
        if stats.message_count != sum(counts.values()):
            failures.append(f"message_count {stats.message_count}, read {sum(counts.values())}")
    for topic, log in LOGS.items():
        n = records(run / log)
        if n != counts[topic]:
            failures.append(f"{topic}: {counts[topic]} messages, {log} has {n} records")
    can_lines = sum(1 for l in (run / "can.log").read_text().splitlines() if l.strip())
    if can_lines != counts["/can"]:
        failures.append(f"/can: {counts['/can']} messages, can.log has {can_lines} frames")
    for f in failures:
        print(f"check_mcap: {f}", file=sys.stderr)
    if failures:
        return 1
    print(
        f"check_mcap: {run / 'run.mcap'}: {len(found)} channels, {sum(counts.values())} messages, "
        f"counts match the logs (python mcap {__import__('mcap').__version__})"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
