#!/usr/bin/env python3
"""Writes a ROS 2 bag (MCAP storage) and a ROS 1 bag from a rig folder, with the standard
Python tooling (the `rosbags` package and OpenCV), not this project's writers: so the bag
readers are tested against bags they did not write themselves.

A rig folder is what `ulvio synth --format kitti` writes with any sensor flag (--camera,
--distortion, --imu-rate, --imu-rotation, --time-offset, --frame-rate):

    frames.csv            #timestamp [ns],filename (relative to the folder)
    imu0.csv              #timestamp [ns],wx,wy,wz,ax,ay,az (EuRoC's imu0/data.csv columns),
                          the IMU in its own axes, stamped by its own clock
    camchain-imucam.yaml  Kalibr: the camera's rostopic (image topic), T_cam_imu, ...
    imu.yaml              Kalibr: the IMU's rostopic
    gt.tum                the camera's poses at the frame stamps (t x y z qx qy qz qw)

Setup and use (the output bags are not committed; the Kalibr files and gt.tum are copied
beside them, so that OUT is laid out like ../shared/data/recordings/street07-40):

    python3 -m venv /tmp/rosbags && /tmp/rosbags/bin/pip install rosbags opencv-python-headless
    ulvio synth --drive kitti:07 --frames 40 --camera pinhole:640,480,440,440,320,240 \\
        --distortion radtan:-0.28,0.07,2e-4,-1e-4 --imu-rate 200 --imu-rotation 20,-35,60 \\
        --time-offset 0.005 --out /tmp/rig
    /tmp/rosbags/bin/python scripts/bag_from_folder.py /tmp/rig /tmp/rig-bags
    ulvio run --data /tmp/rig-bags/ros2 --calib /tmp/rig-bags/camchain-imucam.yaml \\
        --gt /tmp/rig-bags/gt.tum --format tum --out est.tum

Writes OUT/ros2/ (metadata.yaml, ros2.mcap: sensor_msgs/msg/Image bgr8, or with
--ros2-images png|jpeg sensor_msgs/msg/CompressedImage on <topic>/compressed;
sensor_msgs/msg/Imu; with --gt-topic, geometry_msgs/msg/PoseStamped) and OUT/ros1.bag (the
same in ROS 1 types, the images as --ros1-images says). Log times are the header stamps.
"""

import argparse
import csv
import shutil
import sys
from pathlib import Path

import cv2
import numpy as np
from rosbags.rosbag1 import Writer as Ros1Writer
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Ros2Writer
from rosbags.typesys import Stores, get_typestore


def rostopic(yaml_path, fallback):
    """The first `rostopic:` value of a Kalibr file (a line scan: Kalibr's files are flat)."""
    for line in Path(yaml_path).read_text().splitlines():
        key, _, value = line.strip().partition(":")
        if key == "rostopic" and value.strip():
            return value.strip()
    return fallback


def read_csv(path):
    with open(path, newline="") as f:
        return [row for row in csv.reader(f) if row and not row[0].startswith("#")]


def read_tum(path):
    rows = []
    for line in Path(path).read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            rows.append([float(v) for v in line.split()])
    return rows


def stamp(types, ns):
    return types["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)


def header(types, ns, frame_id, ros1):
    kw = {"seq": 0} if ros1 else {}
    return types["std_msgs/msg/Header"](stamp=stamp(types, ns), frame_id=frame_id, **kw)


def image_msg(types, ns, img, codec, ros1, jpeg_quality):
    h = header(types, ns, "cam0", ros1)
    if codec == "raw":
        grey = img.ndim == 2
        return "sensor_msgs/msg/Image", types["sensor_msgs/msg/Image"](
            header=h,
            height=img.shape[0],
            width=img.shape[1],
            encoding="mono8" if grey else "bgr8",
            is_bigendian=0,
            step=img.shape[1] * (1 if grey else 3),
            data=np.ascontiguousarray(img).reshape(-1),
        )
    if codec == "png":
        ok, buf = cv2.imencode(".png", img)
    else:
        ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, jpeg_quality])
    if not ok:
        sys.exit(f"OpenCV could not encode a {codec} image")
    enc = "mono8" if img.ndim == 2 else "bgr8"
    return "sensor_msgs/msg/CompressedImage", types["sensor_msgs/msg/CompressedImage"](
        header=h, format=f"{enc}; {codec} compressed {enc}", data=buf.reshape(-1)
    )


def imu_msg(types, ns, w, a, ros1):
    v3 = types["geometry_msgs/msg/Vector3"]
    zeros = np.zeros(9, dtype=np.float64)
    return types["sensor_msgs/msg/Imu"](
        header=header(types, ns, "imu0", ros1),
        orientation=types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=0.0),
        # Orientation unknown (covariance[0] = -1, as REP 145 says); rates and forces with
        # unknown covariance (zeros).
        orientation_covariance=np.array([-1.0] + [0.0] * 8),
        angular_velocity=v3(x=w[0], y=w[1], z=w[2]),
        angular_velocity_covariance=zeros,
        linear_acceleration=v3(x=a[0], y=a[1], z=a[2]),
        linear_acceleration_covariance=zeros,
    )


def pose_msg(types, ns, row, ros1):
    _, x, y, z, qx, qy, qz, qw = row
    return types["geometry_msgs/msg/PoseStamped"](
        header=header(types, ns, "world", ros1),
        pose=types["geometry_msgs/msg/Pose"](
            position=types["geometry_msgs/msg/Point"](x=x, y=y, z=z),
            orientation=types["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw),
        ),
    )


def events(folder, args):
    """(stamp ns, order, kind, payload) in time order: IMU, frames, ground truth."""
    out = []
    for row in read_csv(folder / "imu0.csv"):
        ns = int(row[0])
        v = [float(x) for x in row[1:7]]
        out.append((ns, 0, "imu", (v[0:3], v[3:6])))
    frames = read_csv(folder / "frames.csv")
    for row in frames:
        out.append((int(row[0]), 1, "image", folder / row[1]))
    if args.gt_topic:
        gt = read_tum(folder / "gt.tum")
        if len(gt) != len(frames):
            sys.exit(f"gt.tum has {len(gt)} poses for {len(frames)} frames")
        for row, g in zip(frames, gt):
            out.append((int(row[0]), 2, "pose", g))
    out.sort(key=lambda e: (e[0], e[1]))
    return out


def write(writer, store, evs, topics, codec, ros1, jpeg_quality):
    """Writes the events as messages of `store`'s types (CDR for ROS 2, ROS 1 wire format)."""
    types = store.types
    serialize = store.serialize_ros1 if ros1 else store.serialize_cdr
    image_topic, imu_topic, gt_topic = topics
    conns = {}
    for ns, _, kind, payload in evs:
        if kind == "imu":
            name, msg, topic = "sensor_msgs/msg/Imu", imu_msg(types, ns, *payload, ros1), imu_topic
        elif kind == "image":
            img = cv2.imread(str(payload), cv2.IMREAD_UNCHANGED)
            if img is None:
                sys.exit(f"{payload}: OpenCV cannot read it")
            name, msg = image_msg(types, ns, img, codec, ros1, jpeg_quality)
            topic = image_topic if codec == "raw" else image_topic + "/compressed"
        else:
            name = "geometry_msgs/msg/PoseStamped"
            msg, topic = pose_msg(types, ns, payload, ros1), gt_topic
        if topic not in conns:
            conns[topic] = writer.add_connection(topic, name, typestore=store)
        writer.write(conns[topic], ns, serialize(msg, name))


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("folder", type=Path, help="the rig folder (frames.csv, imu0.csv, ...)")
    p.add_argument("out", type=Path, help="where ros2/ and ros1.bag go (made if missing)")
    p.add_argument("--ros2-images", choices=["raw", "png", "jpeg"], default="raw")
    p.add_argument("--ros1-images", choices=["raw", "png", "jpeg"], default="raw")
    p.add_argument("--jpeg-quality", type=int, default=95)
    p.add_argument("--gt-topic", default=None,
                   help="also write gt.tum as geometry_msgs/PoseStamped on this topic")
    p.add_argument("--only", choices=["ros2", "ros1"], default=None, help="write one bag")
    args = p.parse_args()

    folder = args.folder
    for f in ["frames.csv", "imu0.csv", "camchain-imucam.yaml", "imu.yaml", "gt.tum"]:
        if not (folder / f).is_file():
            sys.exit(f"{folder / f} is missing: is {folder} a rig folder of `ulvio synth`?")
    image_topic = rostopic(folder / "camchain-imucam.yaml", "/cam0/image_raw")
    imu_topic = rostopic(folder / "imu.yaml", "/imu0")
    topics = (image_topic, imu_topic, args.gt_topic)
    evs = events(folder, args)
    args.out.mkdir(parents=True, exist_ok=True)
    for f in ["camchain-imucam.yaml", "imu.yaml", "gt.tum"]:
        shutil.copyfile(folder / f, args.out / f)

    if args.only in (None, "ros2"):
        store = get_typestore(Stores.ROS2_HUMBLE)
        bag = args.out / "ros2"
        if bag.exists():
            shutil.rmtree(bag)
        with Ros2Writer(bag, version=8, storage_plugin=StoragePlugin.MCAP) as w:
            write(w, store, evs, topics, args.ros2_images, False, args.jpeg_quality)
        print(f"wrote {bag}")
    if args.only in (None, "ros1"):
        store = get_typestore(Stores.ROS1_NOETIC)
        bag = args.out / "ros1.bag"
        if bag.exists():
            bag.unlink()
        with Ros1Writer(bag) as w:
            write(w, store, evs, topics, args.ros1_images, True, args.jpeg_quality)
        print(f"wrote {bag}")


if __name__ == "__main__":
    main()
