#!/usr/bin/python3
"""Well-formed nonsense for a running terrain_nav graph (#39): messages that decode fine and
make no sense, one kind per row of the issue, published with rospy while the sample bag plays
(phase `stretch`) or between stretches (phase `flood`).

  stretch  100 left camera_infos with fx = 100, stamped to match no image; pairs that are no
           pair (a 480x640 right image beside a 640x480 left; NaN in K, either side; a right
           P[5] = inf or P[2] = NaN; right baselines of -1e308, -1e-300 and -6.3e9); odometry
           with a NaN twist and stamped 0 s, 1 s and 2^32-1 s; a stereo frame stamped 0; models
           with a class cost of 255 and with one class id twice; one /tf far in the past and one
           far in the future
  flood    400 lone left images

`--graph one_process` sends camera frames as the raw pair the in-process stereo takes;
`--graph separate` sends them where the nodes behind stereo_image_proc read (its cloud and
rectified image), and the camera_infos straight to terrain_nav's nodes that read them (the
cost map, stereo_ground), over TCPROS connections of their own (`tcpros_fuzz.FakePublisher`):
those topics are Debian's stereo_image_proc's inputs too, and after nonsense camera_infos it
publishes no cloud again (its sense is not this project's to test).

Prints one JSON line: what was sent, by kind.
"""
import argparse
import copy
import json
import math
import struct
import time

import os
import sys
import threading
import xmlrpc.client

import rospy
from nav_msgs.msg import Odometry
from sensor_msgs.msg import CameraInfo, Image, PointCloud2, PointField
from std_msgs.msg import String
from tf2_msgs.msg import TFMessage
from geometry_msgs.msg import TransformStamped

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from tcpros_fuzz import FakePublisher, frame, serialize  # noqa: E402

W, H = 640, 480
CAM = "/stereo"


class DirectPublisher:
    """Publishes `type_name` on `topic` to the subscribers among `nodes` only: every subscriber
    connects to it (as to any publisher), the others' connections are closed at once."""

    def __init__(self, topic, type_name, nodes):
        self.conns, self.lock = [], threading.Lock()
        master = xmlrpc.client.ServerProxy(os.environ["ROS_MASTER_URI"])
        _, _, (_, subs, _) = master.getSystemState("/sense_inputs")
        subscribers = dict(subs).get(topic, [])
        self.pub = FakePublisher(master, "/sense_inputs_%s_%d" % (topic.replace("/", "_"), os.getpid()), topic, type_name)

        def accept():
            for _ in subscribers:
                conn, fields = self.pub.accept()
                if fields.get("callerid") in nodes:
                    with self.lock:
                        self.conns.append(conn)
                else:
                    conn.close()
        threading.Thread(target=accept, daemon=True).start()

    def publish(self, msg):
        data = frame(serialize(msg))
        with self.lock:
            for c in self.conns:
                c.sendall(data)


def info(stamp, right=False):
    m = CameraInfo()
    m.header.stamp, m.header.frame_id = stamp, "stereo_left"
    m.width, m.height, m.distortion_model = W, H, "plumb_bob"
    m.D = [0.0] * 5
    m.K = [525.0, 0, 320, 0, 525, 240, 0, 0, 1]
    m.R = [1.0, 0, 0, 0, 1, 0, 0, 0, 1]
    m.P = [525.0, 0, 320, -525.0 * 0.12 if right else 0.0, 0, 525, 240, 0, 0, 0, 1, 0]
    return m


def image(stamp, w=W, h=H):
    m = Image()
    m.header.stamp, m.header.frame_id = stamp, "stereo_left"
    m.width, m.height, m.encoding, m.step = w, h, "rgb8", w * 3
    row = bytes((x * 7) % 256 for x in range(w * 3))
    m.data = row * h
    return m


def cloud(stamp):
    """A flat patch 1.5 m below the camera, 3-8 m ahead: a cloud that would map if taken."""
    m = PointCloud2()
    m.header.stamp, m.header.frame_id = stamp, "stereo_left"
    pts = [(-1.0 + 0.1 * i, 1.5, 3.0 + 0.1 * j) for i in range(20) for j in range(50)]
    m.height, m.width = 1, len(pts)
    m.fields = [PointField(name=c, offset=4 * i, datatype=PointField.FLOAT32, count=1) for i, c in enumerate("xyz")]
    m.point_step, m.row_step, m.is_dense = 12, 12 * len(pts), True
    m.data = b"".join(struct.pack("<fff", *p) for p in pts)
    return m


def odometry(stamp, twist_nan=False):
    m = Odometry()
    m.header.stamp, m.header.frame_id, m.child_frame_id = stamp, "odom", "base_link"
    m.pose.pose.position.x = 3.0
    m.pose.pose.orientation.w = 1.0
    if twist_nan:
        m.twist.twist.linear.x = math.nan
    return m


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--graph", choices=["one_process", "separate"], required=True)
    ap.add_argument("--phase", choices=["stretch", "flood"], required=True)
    ap.add_argument("--seconds", type=float, default=8.0, help="how long the stretch rows are spread over [s, wall]")
    ap.add_argument("--model", required=True, help="the running model's file, to make nonsense of")
    a = ap.parse_args()
    rospy.init_node("sense_inputs", anonymous=True, disable_signals=True)
    pub = lambda topic, cls: rospy.Publisher(topic, cls, queue_size=100)
    if a.graph == "one_process":
        li, ri = pub(CAM + "/left/camera_info", CameraInfo), pub(CAM + "/right/camera_info", CameraInfo)
    else:
        li = DirectPublisher(CAM + "/left/camera_info", "sensor_msgs/CameraInfo", {"/terrain_costmap"})
        ri = DirectPublisher(CAM + "/right/camera_info", "sensor_msgs/CameraInfo", {"/stereo_ground"})
    lraw, rraw = pub(CAM + "/left/image_raw", Image), pub(CAM + "/right/image_raw", Image)
    rect, points = pub(CAM + "/left/image_rect_color", Image), pub(CAM + "/points2", PointCloud2)
    odom, tf, model = pub("/odom", Odometry), pub("/tf", TFMessage), pub("/terrain_classifier/model", String)
    time.sleep(3.0)  # every subscriber connected
    sent = {}

    def send(kind, publisher, msg):
        publisher.publish(msg)
        sent[kind] = sent.get(kind, 0) + 1

    def now():
        """Sim time from /clock (the bag's), off any frame's stamp by 37 ms."""
        t = rospy.get_rostime()
        while t.to_sec() == 0.0:
            time.sleep(0.01)
            t = rospy.get_rostime()
        return t + rospy.Duration(0.037)

    if a.phase == "flood":
        # Nothing plays (no /clock): stamps of their own, before the bag's. (Not after: behind
        # stereo_image_proc its point_cloud2 nodelet reads the rectified image too, and its
        # synchroniser would then drop the bag's frames as older than these.)
        base = rospy.Time(1600000000)
        target = lraw if a.graph == "one_process" else rect
        for k in range(400):
            send("lone_left_images", target, image(base + rospy.Duration(0.001 * (k + 1))))
            time.sleep(0.002)
        time.sleep(1.0)
        print(json.dumps(sent))
        return

    def pair(kind, spoil):
        """A stereo frame of its own stamp, spoilt by `spoil(left, right, left_info, right_info)`."""
        t = now()
        parts = [image(t), image(t), info(t), info(t, right=True)]
        spoil(*parts)
        if a.graph == "one_process":
            for p, m in zip([lraw, rraw, li, ri], parts):
                p.publish(m)
        else:
            # Behind stereo_image_proc the nodes read the camera_infos themselves.
            li.publish(parts[2])
            ri.publish(parts[3])
        sent[kind] = sent.get(kind, 0) + 1

    def right_480x640(l, r, lc, rc):
        r.width, r.height, r.step = H, W, H * 3
        rc.width, rc.height = H, W

    def k_nan_left(l, r, lc, rc):
        lc.K[0] = math.nan

    def k_nan_right(l, r, lc, rc):
        rc.K[4] = math.nan

    def p5_inf(l, r, lc, rc):
        rc.P[5] = math.inf

    def p2_nan(l, r, lc, rc):
        rc.P[2] = math.nan

    def baseline(b):
        def spoil(l, r, lc, rc):
            rc.P[3] = b
        return spoil

    pairs = [("right_480x640", right_480x640), ("k_nan_left", k_nan_left), ("k_nan_right", k_nan_right),
             ("right_p5_inf", p5_inf), ("right_p2_nan", p2_nan), ("baseline_-1e308", baseline(-1e308)),
             ("baseline_-1e-300", baseline(-1e-300)), ("baseline_-6.3e9", baseline(-6.3e9))]
    if a.graph == "separate":
        pairs = pairs[1:]  # a right image of another size is stereo_image_proc's to refuse

    text = open(a.model).read()
    doc = json.loads(text)
    cost255 = copy.deepcopy(doc)
    cost255["classes"][-1]["cost"] = 255
    twice = copy.deepcopy(doc)
    twice["classes"].append(dict(twice["classes"][-1], name="again"))

    def zero_frame():
        t = rospy.Time(0)
        if a.graph == "one_process":
            for p, m in zip([lraw, rraw, li, ri], [image(t), image(t), info(t), info(t, right=True)]):
                p.publish(m)
        else:
            rect.publish(image(t))
            points.publish(cloud(t))
        sent["frame_stamped_0"] = sent.get("frame_stamped_0", 0) + 1

    def stray_tf(stamp):
        ts = TransformStamped()
        ts.header.stamp, ts.header.frame_id, ts.child_frame_id = stamp, "odom", "base_link"
        ts.transform.translation.x = 40.0
        ts.transform.rotation.w = 1.0
        send("stray_tf", tf, TFMessage(transforms=[ts]))

    once = [lambda: send("odometry_nan_twist", odom, odometry(now(), twist_nan=True)),
            lambda: send("odometry_stamped_0", odom, odometry(rospy.Time(0))),
            lambda: send("odometry_stamped_1", odom, odometry(rospy.Time(1))),
            lambda: send("odometry_stamped_2^32-1", odom, odometry(rospy.Time(2**32 - 1))),
            zero_frame,
            lambda: send("model_cost_255", model, String(data=json.dumps(cost255))),
            lambda: send("model_class_id_twice", model, String(data=json.dumps(twice))),
            lambda: stray_tf(rospy.Time(1)),
            lambda: stray_tf(rospy.Time(2**32 - 1))]
    once += [lambda kind=kind, spoil=spoil: pair(kind, spoil) for kind, spoil in pairs]
    # 100 stray camera_infos over the stretch, the other rows spread between them.
    step = a.seconds / 100
    for k in range(100):
        stray = info(now())
        stray.K[0] = stray.K[4] = stray.P[0] = stray.P[5] = 100.0
        send("stray_camera_info_fx_100", li, stray)
        if k % (100 // len(once)) == 0 and k // (100 // len(once)) < len(once):
            once[k // (100 // len(once))]()
        time.sleep(step)
    time.sleep(1.0)
    print(json.dumps(sent))


if __name__ == "__main__":
    main()
