"""An independent ROS 2 side for the `--ros2` tests: plain eclipse-zenoh as the transport,
rosbags for the types (its typestores decode CDR and compute RIHS01 hashes), xxhash for the
GID. Nothing here comes from mrv-swarm: it reads the run as rmw_zenoh_cpp would.

    ros2_checker.py --listen tcp/127.0.0.1:PORT [--control A..B --twist V,W] [--distro jazzy]

Listens (the swarm connects to it as to a router), prints `ready`, records every liveliness
token and data sample, and with `--control` answers each `/mrv_I/sensors` with a Twist
(speed V, turn rate W) carrying rmw_zenoh's attachment. On a line `check RUN_DIR` on stdin it
checks what it saw against the run's files and prints one JSON report; on `quit` it exits.
"""

import argparse
import csv
import json
import math
import os
import struct
import sys
import threading
import time

import xxhash
import zenoh
from rosbags.typesys import Stores, get_typestore

ADMIN = "@ros2_lv"
KINDS = {"NN", "MP", "MS", "SS", "SC"}


def demangle(s):
    return s.replace("%", "/")


def parse_qos(q):
    """rmw_zenoh's keyexpr_to_qos: 6 ':' parts, history/deadline/lifespan with ',' inside."""
    parts = q.split(":")
    if len(parts) < 6:
        raise ValueError(f"qos {q!r}: {len(parts)} ':' parts, expected 6")
    hist = parts[2].split(",")
    dl, ls, lv = parts[3].split(","), parts[4].split(","), parts[5].split(",")
    if len(hist) < 2 or len(dl) < 2 or len(ls) < 2 or len(lv) < 3:
        raise ValueError(f"qos {q!r}: a part has too few ',' fields")
    num = lambda s, d: int(s) if s else d
    return {
        "reliability": {"": "reliable", "1": "reliable", "2": "best_effort"}[parts[0]],
        "durability": {"": "volatile", "1": "transient_local", "2": "volatile"}[parts[1]],
        "history": {"": "keep_last", "1": "keep_last", "2": "keep_all"}[hist[0]],
        "depth": num(hist[1], 42),
    }


def parse_token(key):
    """rmw_zenoh's Entity::make(keyexpr): refuses what it refuses, returns what it keeps."""
    parts = key.split("/")
    if len(parts) < 9:
        raise ValueError(f"{key}: {len(parts)} parts, expected at least 9")
    if any(p == "" for p in parts):
        raise ValueError(f"{key}: an empty part")
    if parts[0] != ADMIN:
        raise ValueError(f"{key}: admin space {parts[0]}")
    if parts[5] not in KINDS:
        raise ValueError(f"{key}: entity {parts[5]}")
    e = {
        "domain": int(parts[1]),
        "zid": parts[2],
        "nid": parts[3],
        "id": parts[4],
        "kind": parts[5],
        "enclave": demangle(parts[6]),
        "namespace": demangle(parts[7]),
        "node": demangle(parts[8]),
    }
    if e["kind"] != "NN":
        if len(parts) < 13:
            raise ValueError(f"{key}: an endpoint with {len(parts)} parts, expected 13")
        e.update(topic=demangle(parts[9]), dds_type=demangle(parts[10]), hash=parts[11], qos=parse_qos(parts[12]))
    return e


def gid_of(token):
    h = xxhash.xxh3_128_intdigest(token.encode())
    return struct.pack("<QQ", h & (2**64 - 1), h >> 64)


def ros_type(dds):
    """`geometry_msgs::msg::dds_::Twist_` → `geometry_msgs/msg/Twist`."""
    pkg, _, rest = dds.partition("::msg::dds_::")
    if not rest.endswith("_"):
        raise ValueError(f"type {dds}: not a DDS message name")
    return f"{pkg}/msg/{rest[:-1]}"


def attachment(seq, gid):
    return struct.pack("<qqB", seq, time.time_ns(), 16) + gid


class Checker:
    def __init__(self, args):
        self.store = get_typestore(Stores.ROS2_KILTED if args.distro == "kilted" else Stores.ROS2_JAZZY)
        self.lock = threading.Lock()
        self.tokens = {}  # key -> parsed
        self.bad_tokens = []
        self.samples = {}  # topic -> list of (payload, attachment bytes or None, key)
        self.problems = []
        self.twist_rate = tuple(float(v) for v in args.twist.split(",")) if args.twist else (0.0, 0.0)
        self.control = set()
        self.delay_first = args.delay_first
        self.delaying = False
        if args.control:
            a, b = args.control.split("..")
            self.control = set(range(int(a), int(b) + 1))
        conf = zenoh.Config()
        conf.insert_json5("mode", '"peer"')
        conf.insert_json5("listen/endpoints", json.dumps([args.listen]))
        conf.insert_json5("scouting/multicast/enabled", "false")
        # The Python bindings' shared-memory transport leaves a file in /dev/shm: not needed.
        conf.insert_json5("transport/shared_memory/enabled", "false")
        self.session = zenoh.open(conf)
        zid = str(self.session.zid())
        self.node_token = f"{ADMIN}/0/{zid}/0/0/NN/%/%/checker"
        self.live = [self.session.liveliness().declare_token(self.node_token)]
        self.pubs = {}
        self.seq = {}
        self.twists_sent = 0
        self.session.liveliness().declare_subscriber(f"{ADMIN}/**", self.on_token, history=True)
        self.session.declare_subscriber("*/**", self.on_sample)

    def on_token(self, s):
        key = str(s.key_expr)
        if s.kind != zenoh.SampleKind.PUT or key == self.node_token or "/checker" in key:
            return
        try:
            e = parse_token(key)
        except ValueError as err:
            with self.lock:
                self.bad_tokens.append(str(err))
            return
        with self.lock:
            self.tokens[key] = e

    def on_sample(self, s):
        key = str(s.key_expr)
        parts = key.split("/")
        if len(parts) < 4 or not parts[0].isdigit():
            return
        topic = "/" + "/".join(parts[1:-2])
        att = s.attachment.to_bytes() if s.attachment is not None else None
        payload = s.payload.to_bytes()
        with self.lock:
            self.samples.setdefault(topic, []).append((payload, att, key))
        if topic.endswith("/sensors") and topic.startswith("/mrv_"):
            i = int(topic.split("/")[1][4:])
            if i in self.control:
                if self.delay_first > 0:
                    # A controller late once: its first answer comes after the world's deadline
                    # (from a timer, so that this callback does not stall the session), and
                    # what comes in the meantime it does not answer.
                    delay, self.delay_first = self.delay_first, 0.0
                    self.delaying = True
                    threading.Timer(delay, self.late_answer, [i]).start()
                elif not self.delaying:
                    self.answer(i)

    def late_answer(self, i):
        self.answer(i)
        self.delaying = False

    def answer(self, i):
        topic = f"/mrv_{i}/cmd_vel"
        tw = self.store.types["geometry_msgs/msg/Twist"]
        v3 = self.store.types["geometry_msgs/msg/Vector3"]
        msg = tw(linear=v3(x=self.twist_rate[0], y=0.0, z=0.0), angular=v3(x=0.0, y=0.0, z=self.twist_rate[1]))
        raw = bytes(self.store.serialize_cdr(msg, "geometry_msgs/msg/Twist"))
        if i not in self.pubs:
            ty = "geometry_msgs/msg/Twist"
            h = self.store.hash_rihs01(ty)
            dds = "geometry_msgs::msg::dds_::Twist_"
            key = f"0/mrv_{i}/cmd_vel/{dds}/{h}"
            zid = str(self.session.zid())
            tok = f"{ADMIN}/0/{zid}/0/{i + 1}/MP/%/%/checker/%mrv_{i}%cmd_vel/{dds}/{h}/::,10:,:,:,,"
            self.live.append(self.session.liveliness().declare_token(tok))
            self.pubs[i] = (self.session.declare_publisher(key), gid_of(tok))
            self.seq[i] = 0
        pub, gid = self.pubs[i]
        self.seq[i] += 1
        pub.put(raw, attachment=attachment(self.seq[i], gid))
        self.twists_sent += 1

    def check(self, run_dir):
        with self.lock:
            tokens = dict(self.tokens)
            samples = {k: list(v) for k, v in self.samples.items()}
        rep = {"bad_tokens": list(self.bad_tokens), "problems": [], "twists_sent": self.twists_sent}
        prob = rep["problems"]
        nodes = [e for e in tokens.values() if e["kind"] == "NN"]
        rep["nodes"] = sorted(e["namespace"].rstrip("/") + "/" + e["node"] for e in nodes)
        pubs = {e["topic"]: (k, e) for k, e in tokens.items() if e["kind"] == "MP" and e["node"] == "mrv_swarm"}
        subs = {e["topic"]: (k, e) for k, e in tokens.items() if e["kind"] == "MS" and e["node"] == "mrv_swarm"}
        rep["tokens"] = len([e for e in tokens.values() if e["node"] == "mrv_swarm"])
        rep["publishers"] = sorted(pubs)
        rep["subscriptions"] = sorted(subs)
        rep["types"] = {}
        decoded = {}
        for topic, (tok, e) in pubs.items():
            ty = ros_type(e["dds_type"])
            rep["types"][topic] = ty
            want = self.store.hash_rihs01(ty)
            if e["hash"] != want:
                prob.append(f"{topic}: token hash {e['hash']}, rosbags says {want}")
            got = samples.get(topic, [])
            gid = gid_of(tok)
            out = []
            for payload, att, key in got:
                if att is None or len(att) != 33:
                    prob.append(f"{topic}: attachment of {None if att is None else len(att)} bytes")
                    break
                seq, ts, glen = struct.unpack_from("<qqB", att)
                if glen != 16 or att[17:] != gid:
                    prob.append(f"{topic}: attachment GID {att[17:].hex()} is not XXH3-128 of its token {tok} ({gid.hex()})")
                    break
                if not key.endswith("/" + want) or key.split("/")[-2] != e["dds_type"]:
                    prob.append(f"{topic}: key {key} does not end in its type and hash")
                    break
                out.append((seq, self.store.deserialize_cdr(payload, ty)))
            seqs = [s for s, _ in out]
            if seqs and seqs != list(range(seqs[0], seqs[0] + len(seqs))):
                prob.append(f"{topic}: sequence numbers not consecutive")
            decoded[topic] = [m for _, m in out]
        rep["messages"] = {t: len(m) for t, m in decoded.items()}
        # Poses against txy: every /mrv_I/pose at its stamp equals that row.
        rows = {}
        with open(os.path.join(run_dir, "txy")) as f:
            for r in csv.DictReader(f):
                rows[(round(float(r["t"]) * 1e9), int(r["id"]))] = (float(r["x"]), float(r["y"]), float(r["theta"]))
        checked = 0
        for topic, msgs in decoded.items():
            if not (topic.startswith("/mrv_") and topic.endswith("/pose")):
                continue
            i = int(topic.split("/")[1][4:])
            for m in msgs:
                t = m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
                want = rows.get((t, i))
                if want is None:
                    prob.append(f"{topic}: stamp {t} ns is no row of txy")
                    break
                q = m.pose.orientation
                yaw = 2 * math.atan2(q.z, q.w)
                dyaw = math.remainder(yaw - want[2], 2 * math.pi)
                if abs(m.pose.position.x - want[0]) > 1e-9 or abs(m.pose.position.y - want[1]) > 1e-9 or abs(dyaw) > 1e-9:
                    prob.append(f"{topic} at {t} ns: {m.pose.position.x},{m.pose.position.y},{yaw} against {want}")
                    break
                checked += 1
        rep["poses_checked"] = checked
        clock = decoded.get("/clock", [])
        stamps = [c.clock.sec * 10**9 + c.clock.nanosec for c in clock]
        if stamps != sorted(stamps):
            prob.append("/clock went backwards")
        rep["clock_last_ns"] = stamps[-1] if stamps else None
        tf = decoded.get("/tf", [])
        rep["tf_frames"] = len(tf[-1].transforms) if tf else 0
        mk = decoded.get("/swarm/markers", [])
        rep["markers"] = len(mk[-1].markers) if mk else 0
        modes = {m.data for t, ms in decoded.items() if t.endswith("/mode") for m in ms}
        rep["modes"] = sorted(modes)
        est = [m for t, ms in decoded.items() if t.endswith("/estimate") for m in ms]
        rep["estimates_psd"] = all(m.pose.covariance[0] >= 0 and m.pose.covariance[35] >= 0 for m in est)
        sensors = {t: len(samples.get(t, [])) for t in pubs if t.endswith("/sensors")}
        rep["sensors"] = sensors
        return rep


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--listen", required=True)
    ap.add_argument("--control")
    ap.add_argument("--twist")
    ap.add_argument("--delay-first", type=float, default=0.0, help="seconds before the first Twist")
    ap.add_argument("--distro", default="jazzy", choices=["jazzy", "kilted"])
    args = ap.parse_args()
    c = Checker(args)
    print("ready", flush=True)
    for line in sys.stdin:
        cmd, _, arg = line.strip().partition(" ")
        if cmd == "check":
            time.sleep(0.3)
            print(json.dumps(c.check(arg)), flush=True)
        elif cmd == "quit":
            break
    c.session.close()


if __name__ == "__main__":
    main()
