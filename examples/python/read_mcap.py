"""Reads a run's ``run.mcap`` with the ``mcap`` package (``pip install mcap``) and prints the
arrivals over time from the ``/run`` topic: ``t <seconds> arrived <count>`` per recorded frame.

    python examples/python/read_mcap.py out/fig10-1/cooperation/run.mcap
"""

import json
import sys

from mcap.reader import make_reader


def main(path: str) -> None:
    with open(path, "rb") as f:
        reader = make_reader(f)
        for _schema, _channel, message in reader.iter_messages(topics=["/run"]):
            run = json.loads(message.data)
            print(f"t {run['t']} arrived {run['arrived']}")


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: read_mcap.py RUN.mcap")
    main(sys.argv[1])
