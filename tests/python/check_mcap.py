"""Test helper: reads RUN_DIR/run.mcap with the Python ``mcap`` package and checks it against
RUN_DIR/txy. Prints JSON: message counts and schema names per topic, poses checked, mismatches."""

import csv
import json
import sys
from collections import Counter

from mcap.reader import make_reader


def main(run_dir: str) -> None:
    truth = {}
    with open(f"{run_dir}/txy", newline="") as f:
        for row in csv.DictReader(f):
            truth[(float(row["t"]), int(row["id"]))] = (float(row["x"]), float(row["y"]), float(row["theta"]))
    counts, schemas = Counter(), {}
    checked = mismatches = 0
    with open(f"{run_dir}/run.mcap", "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            counts[channel.topic] += 1
            schemas[channel.topic] = schema.name if schema else ""
            if channel.topic.startswith("/mrv/"):
                s = json.loads(message.data)
                mrv = int(channel.topic.rsplit("/", 1)[1])
                checked += 1
                if truth.get((s["t"], mrv)) != (s["x"], s["y"], s["theta"]):
                    mismatches += 1
    print(json.dumps({"counts": counts, "schemas": schemas, "poses_checked": checked, "pose_mismatches": mismatches}))


if __name__ == "__main__":
    main(sys.argv[1])
