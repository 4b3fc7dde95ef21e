#!/usr/bin/python3
"""Raw-TCPROS fuzzer for a running ROS 1 graph.

For every topic that one of the named nodes subscribes to (asked of the master, so a node's new
input is fuzzed without editing this file), it registers a publisher of its own, answers the
subscribers' requestTopic, completes the TCPROS handshake and then writes malformed messages
straight onto each connection, one family at a time:

  values     well-formed messages of the topic's type, one to three fields set to hostile
             values (zero or huge sizes, NaN and infinities, wrong encodings, unknown frames,
             stamps far off, arrays of the wrong length)
  wire       a valid message with a 4-byte window overwritten (a length prefix that lies, say)
             or bytes flipped; the frame length stays consistent
  truncated  a valid message cut short, the frame length telling the truth
  frames     frames that lie: an empty frame, a frame over the subscriber's size limit followed
             by a good message, and a frame claiming 2 GiB that ends the connection

Other subscribers of the same topics (stereo_image_proc, rosbag) are not fed: their
connections are closed at once.

Prints one JSON line per topic: {"topic", "type", "subscribers", "sent", "connections"}.
Standard library and Debian's genpy message classes only.
"""
import argparse
import importlib
import io
import json
import math
import os
import random
import socket
import struct
import sys
import threading
import time
import xmlrpc.client
from xmlrpc.server import SimpleXMLRPCServer

import genpy

NASTY_FLOATS = [0.0, -0.0, 1.0, -1.0, math.nan, math.inf, -math.inf, 1e300, -1e300, 1e-300, 1e9, -1e9]
NASTY_STRINGS = ["", "rgb8", "bgr8", "mono8", "yuv422", "32FC1", "16UC1", "bayer_rggb8", "odom", "base_link",
                 "map", "camera", "stereo_left", "/", "//odom", "no_such_frame", "x" * 4096, "\u00e9\u00f8\u2603"]
INT_RANGES = {"int8": (-128, 127), "uint8": (0, 255), "byte": (-128, 127), "char": (0, 255),
              "int16": (-2**15, 2**15 - 1), "uint16": (0, 2**16 - 1), "int32": (-2**31, 2**31 - 1),
              "uint32": (0, 2**32 - 1), "int64": (-2**63, 2**63 - 1), "uint64": (0, 2**64 - 1)}


def msg_class(type_name):
    pkg, name = type_name.split("/")
    return getattr(importlib.import_module(pkg + ".msg"), name)


def serialize(msg):
    buf = io.BytesIO()
    msg.serialize(buf)
    return buf.getvalue()


def frame(body):
    return struct.pack("<I", len(body)) + body


def template(cls, rng):
    """A plausible message of `cls`: sizes that agree, so mutations reach past the first check."""
    m = cls()
    t = cls._type
    if hasattr(m, "header"):
        m.header.frame_id = rng.choice(["odom", "base_link", "stereo_left", "map"])
        m.header.stamp.secs = rng.randint(1, 100)
    if t == "sensor_msgs/Image":
        m.width, m.height = rng.choice([(64, 48), (160, 120), (640, 480)])
        m.encoding = rng.choice(["rgb8", "bgr8", "mono8"])
        ch = 1 if m.encoding == "mono8" else 3
        m.step = m.width * ch
        m.data = bytes(rng.getrandbits(8) for _ in range(min(m.step * m.height, 4096))) * (m.step * m.height // 4096 + 1)
        m.data = m.data[: m.step * m.height]
    elif t == "sensor_msgs/CameraInfo":
        m.width, m.height = 640, 480
        m.distortion_model = "plumb_bob"
        m.D = [0.0] * 5
        m.K = [525.0, 0, 320, 0, 525, 240, 0, 0, 1]
        m.R = [1.0, 0, 0, 0, 1, 0, 0, 0, 1]
        m.P = [525.0, 0, 320, 0, 0, 525, 240, 0, 0, 0, 1, 0]
    elif t == "sensor_msgs/PointCloud2":
        from sensor_msgs.msg import PointField
        n = rng.choice([0, 1, 100, 5000])
        m.height, m.width = 1, n
        m.fields = [PointField(name=c, offset=4 * i, datatype=7, count=1) for i, c in enumerate("xyz")]
        m.fields.append(PointField(name="label", offset=12, datatype=7, count=1))
        m.point_step, m.row_step = 16, 16 * n
        m.data = b"".join(struct.pack("<ffff", rng.uniform(-5, 5), rng.uniform(-2, 2), rng.uniform(0.5, 15), rng.choice([0, 1, 2])) for _ in range(n))
        m.is_dense = True
    elif t == "pcl_msgs/ModelCoefficients":
        m.values = [0.0, -1.0, 0.0, 1.2]
    elif t == "nav_msgs/OccupancyGrid":
        m.info.resolution = 0.1
        m.info.width = m.info.height = rng.choice([1, 10, 150])
        m.info.origin.orientation.w = 1.0
        m.data = [rng.choice([-1, 0, 50, 100]) for _ in range(m.info.width * m.info.height)]
    elif t == "nav_msgs/Path":
        from geometry_msgs.msg import PoseStamped
        m.poses = [PoseStamped() for _ in range(rng.choice([0, 1, 5, 50]))]
        for i, p in enumerate(m.poses):
            p.header.frame_id = m.header.frame_id
            p.pose.position.x = 0.2 * i
            p.pose.orientation.w = 1.0
    elif t == "tf2_msgs/TFMessage":
        from geometry_msgs.msg import TransformStamped
        for _ in range(rng.choice([0, 1, 3])):
            ts = TransformStamped()
            ts.header.frame_id = rng.choice(["fuzz_a", "fuzz_b", "odom", "base_link"])
            ts.child_frame_id = rng.choice(["fuzz_b", "fuzz_c", "fuzz_a"])
            ts.header.stamp.secs = rng.randint(0, 2**31 - 1)
            ts.transform.rotation.w = 1.0
            m.transforms.append(ts)
    elif t in ("geometry_msgs/PoseStamped", "nav_msgs/Odometry"):
        pose = m.pose if t == "geometry_msgs/PoseStamped" else m.pose.pose
        pose.position.x, pose.position.y = rng.uniform(-20, 20), rng.uniform(-20, 20)
        pose.orientation.w = 1.0
        if t == "nav_msgs/Odometry":
            m.child_frame_id = "base_link"
    elif t == "sensor_msgs/NavSatFix":
        m.latitude, m.longitude = rng.uniform(-90, 90), rng.uniform(-180, 180)
    elif t == "std_msgs/String":
        m.data = rng.choice(TEMPLATE_TEXTS) if TEMPLATE_TEXTS else "{}"
    return m


def leaves(msg, path=()):
    """(owner, slot, type) of every field, recursing into sub-messages and message arrays."""
    out = []
    for slot, typ in zip(msg.__slots__, msg._slot_types):
        value = getattr(msg, slot)
        out.append((msg, slot, typ))
        if hasattr(value, "__slots__") and hasattr(value, "_slot_types"):
            out += leaves(value)
        elif isinstance(value, list) and value and hasattr(value[0], "_slot_types"):
            out += leaves(value[0])
    return out


def nasty_scalar(typ, rng):
    if typ in INT_RANGES:
        lo, hi = INT_RANGES[typ]
        return rng.choice([0, 1, lo, hi, hi // 2 + 1, rng.randint(lo, hi)] + ([-1] if lo < 0 else []))
    if typ in ("float32", "float64"):
        return rng.choice(NASTY_FLOATS + [rng.gauss(0, 1000)])
    if typ == "bool":
        return rng.choice([True, False])
    if typ == "string":
        return rng.choice(NASTY_STRINGS)
    return None


def mutate_text(text, rng):
    """A model file (JSON) made wrong: truncated, a key dropped, a number made absurd."""
    choice = rng.randrange(4)
    if choice == 0 or not text.startswith("{"):
        return text[: rng.randrange(max(1, len(text)))]
    try:
        doc = json.loads(text)
    except ValueError:
        return text[::-1]
    def walk(node, depth=0):
        if isinstance(node, dict) and node:
            k = rng.choice(list(node))
            if choice == 1 and depth > 0 or rng.random() < 0.2:
                del node[k]
            else:
                node[k] = walk(node[k], depth + 1)
        elif isinstance(node, list) and node:
            i = rng.randrange(len(node))
            node[i] = walk(node[i], depth + 1)
            if rng.random() < 0.2:
                del node[rng.randrange(len(node)):]
        elif isinstance(node, (int, float)) and not isinstance(node, bool):
            return rng.choice([0, -1, 1e308, 2**40, 3.5, "NaN"])
        elif isinstance(node, str):
            return rng.choice(NASTY_STRINGS)
        return node
    return json.dumps(walk(doc), allow_nan=True)


def mutate(msg, rng):
    fields = [f for f in leaves(msg) if f[2] != "Header"]
    for owner, slot, typ in rng.sample(fields, min(len(fields), rng.randint(1, 3))):
        if typ == "string" and owner._type == "std_msgs/String":
            setattr(owner, slot, mutate_text(getattr(owner, slot), rng))
            continue
        scalar = nasty_scalar(typ, rng)
        if scalar is not None:
            setattr(owner, slot, scalar)
            continue
        if typ in ("time", "duration"):
            v = getattr(owner, slot)
            v.secs = rng.choice([0, 1, 2**31 - 1, rng.randint(0, 2**31 - 1)]) if typ == "time" else rng.randint(-2**31, 2**31 - 1)
            v.nsecs = rng.choice([0, 999999999])
            continue
        if typ.endswith("]"):
            base, _, n = typ[:-1].partition("[")
            old = getattr(owner, slot)
            if n:  # fixed length: keep it, hostile elements
                setattr(owner, slot, [nasty_scalar(base, rng) if rng.random() < 0.5 else x for x in old])
            elif base in ("uint8", "char"):
                length = rng.choice([0, 1, 3, max(0, len(old) - 1), len(old) // 2, len(old) * 2, 100000])
                setattr(owner, slot, bytes(rng.getrandbits(8) for _ in range(min(length, 4096))) * (length // 4096 + 1))
                setattr(owner, slot, getattr(owner, slot)[:length])
            elif nasty_scalar(base, rng) is not None:
                length = rng.choice([0, 1, 3, 4, 5, 9, 12, 100, 10000])
                setattr(owner, slot, [nasty_scalar(base, rng) for _ in range(length)])
            elif old:  # message array: none, or many copies
                setattr(owner, slot, rng.choice([[], old * rng.choice([2, 50])]))
    return msg


def messages(cls, family, count, rng):
    """Serialized bodies (no frame prefix) for one family."""
    out = []
    while len(out) < count:
        msg = template(cls, rng)
        try:
            if family == "values":
                out.append(serialize(mutate(msg, rng)))
                continue
            good = bytearray(serialize(msg))
        except (genpy.SerializationError, struct.error, TypeError, ValueError, OverflowError, AttributeError):
            continue  # genpy refused the value itself: try another
        if family == "wire":
            if len(good) >= 4 and rng.random() < 0.7:
                at = rng.randrange(len(good) - 3)
                good[at:at + 4] = struct.pack("<I", rng.choice([0xFFFFFFFF, 0x80000000, 0x01000000, len(good), len(good) + 1, 0]))
            else:
                for _ in range(rng.randint(1, 8)):
                    if good:
                        good[rng.randrange(len(good))] = rng.getrandbits(8)
            out.append(bytes(good))
        elif family == "truncated":
            out.append(bytes(good[: rng.randrange(max(1, len(good)))]))
    return out


class FakePublisher:
    """One publisher of `topic` with its own slave API and TCPROS port."""

    def __init__(self, master, name, topic, type_name):
        self.master, self.name, self.topic, self.type_name = master, name, topic, type_name
        self.tcp = socket.socket()
        self.tcp.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.tcp.bind(("127.0.0.1", 0))
        self.tcp.listen(16)
        self.tcp.settimeout(10)
        self.xml = SimpleXMLRPCServer(("127.0.0.1", 0), logRequests=False, allow_none=True)
        port = self.tcp.getsockname()[1]
        self.xml.register_function(lambda caller, topic, protocols: [1, "", ["TCPROS", "127.0.0.1", port]], "requestTopic")
        self.xml.register_function(lambda caller: [1, "", os.getpid()], "getPid")
        self.xml.register_function(lambda caller: [1, "", []], "getBusInfo")
        self.xml.register_function(lambda caller: [1, "", [[topic, type_name]]], "getPublications")
        self.xml.register_function(lambda caller: [1, "", []], "getSubscriptions")
        self.xml.register_function(lambda caller: [1, "", master_uri], "getMasterUri")
        self.xml.register_function(lambda caller, msg="": [1, "", 0], "shutdown")
        self.xml.register_function(lambda caller, topic, pubs: [1, "", 0], "publisherUpdate")
        self.xml.register_function(lambda caller, key, value: [1, "", 0], "paramUpdate")
        threading.Thread(target=self.xml.serve_forever, daemon=True).start()
        self.uri = "http://127.0.0.1:%d/" % self.xml.server_address[1]
        self.master.registerPublisher(name, topic, type_name, self.uri)

    def accept(self):
        """One subscriber's connection, handshaken; returns (socket, its header fields)."""
        conn, _ = self.tcp.accept()
        conn.settimeout(30)
        raw = recv_exact(conn, struct.unpack("<I", recv_exact(conn, 4))[0])
        fields, i = {}, 0
        while i < len(raw):
            n = struct.unpack("<I", raw[i:i + 4])[0]
            k, _, v = raw[i + 4:i + 4 + n].decode("utf-8", "replace").partition("=")
            fields[k] = v
            i += 4 + n
        cls = msg_class(fields.get("type", self.type_name))
        md5 = fields.get("md5sum", "*")
        reply = {"callerid": self.name, "md5sum": cls._md5sum if md5 == "*" else md5, "type": cls._type,
                 "topic": self.topic, "latching": "0", "message_definition": cls._full_text}
        body = b"".join(struct.pack("<I", len(s)) + s for s in ("%s=%s" % kv for kv in reply.items()) for s in [s.encode()])
        conn.sendall(frame(body))
        return conn, fields

    def close(self):
        try:
            self.master.unregisterPublisher(self.name, self.topic, self.uri)
        except OSError:
            pass
        self.xml.shutdown()
        self.tcp.close()


def recv_exact(conn, n):
    buf = b""
    while len(buf) < n:
        chunk = conn.recv(n - len(buf))
        if not chunk:
            raise ConnectionError("closed during the handshake")
        buf += chunk
    return buf


def send_paced(conn, frames, pace_s):
    sent = 0
    try:
        for f in frames:
            conn.sendall(f)
            sent += 1
            time.sleep(pace_s)
    except OSError:
        pass  # the subscriber hung up (a frame it refused): what was sent counts
    return sent


def fuzz_topic(master, topic, type_name, subscribers, ours, family, count, rng, pace_s, oversize_bytes):
    """Runs one family on one topic; returns (messages sent, connections made)."""
    cls = msg_class(type_name)
    sent = connections = 0
    rounds = 3 if family == "frames" else 1
    for r in range(rounds):
        pub = FakePublisher(master, "/fuzz_%d_%d" % (os.getpid(), rng.randrange(1 << 30)), topic, type_name)
        threads, results = [], []
        try:
            for _ in subscribers:
                conn, fields = pub.accept()
                if fields.get("callerid") not in ours:
                    conn.close()  # not a node under test (stereo_image_proc, rosbag): left alone
                    continue
                connections += 1
                if family == "frames":
                    good = frame(serialize(template(cls, rng)))
                    frames = [[frame(b""), struct.pack("<I", oversize_bytes) + bytes(oversize_bytes), good],
                              [good, struct.pack("<I", 2**31) + b"\1\2\3"],
                              [struct.pack("<I", 0xFFFFFFFF)]][r]
                else:
                    frames = [frame(b) for b in messages(cls, family, count, rng)]
                t = threading.Thread(target=lambda c=conn, f=frames: results.append(send_paced(c, f, pace_s)))
                t.start()
                threads.append((t, conn))
            for t, conn in threads:
                t.join()
                conn.close()
        except (socket.timeout, ConnectionError) as e:
            print("warning: %s: %s" % (topic, e), file=sys.stderr)
        finally:
            pub.close()
        sent += sum(results)
    return sent, connections


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--family", choices=["values", "wire", "truncated", "frames"], required=True)
    ap.add_argument("--count", type=int, default=300, help="messages per topic and subscriber")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--nodes", default="/terrain_classifier,/terrain_costmap,/terrain_planner,/terrain_motor,/stereo_ground,/stereo_monitor",
                    help="comma-separated node names whose inputs are fuzzed")
    ap.add_argument("--pace-ms", type=float, default=1.0, help="pause between messages on a connection")
    ap.add_argument("--oversize-bytes", type=int, default=32 << 20, help="the frames family's frame over the limit")
    ap.add_argument("--template-text", action="append", default=[], help="a file whose text std_msgs/String messages start from (a model)")
    args = ap.parse_args()
    global master_uri, TEMPLATE_TEXTS
    master_uri = os.environ["ROS_MASTER_URI"]
    TEMPLATE_TEXTS = [open(p).read() for p in args.template_text]
    master = xmlrpc.client.ServerProxy(master_uri)
    rng = random.Random("%s:%d" % (args.family, args.seed))
    nodes = set(args.nodes.split(","))
    _, _, (_, subs, _) = master.getSystemState("/fuzz")
    _, _, types = master.getTopicTypes("/fuzz")
    types = dict(types)
    for topic, subscribers in sorted(subs):
        ours = [s for s in subscribers if s in nodes]
        if not ours:
            continue
        type_name = types.get(topic) or known_type(topic)
        if type_name is None:
            print("warning: no type known for %s; skipped" % topic, file=sys.stderr)
            continue
        # Every subscriber of the topic connects; the nodes under test each get the same frames.
        sent, conns = fuzz_topic(master, topic, type_name, subscribers, ours, args.family, args.count, rng, args.pace_ms / 1000, args.oversize_bytes)
        print(json.dumps({"topic": topic, "type": type_name, "subscribers": ours, "sent": sent, "connections": conns}), flush=True)


def known_type(topic):
    """Types of inputs nobody publishes until a user does (goals, pushes)."""
    return {"/goal_fix": "sensor_msgs/NavSatFix", "/move_base_simple/goal": "geometry_msgs/PoseStamped",
            "/terrain_classifier/model": "std_msgs/String", "/tf_static": "tf2_msgs/TFMessage",
            "/odom": "nav_msgs/Odometry"}.get(topic)


TEMPLATE_TEXTS = []
master_uri = ""

if __name__ == "__main__":
    main()
