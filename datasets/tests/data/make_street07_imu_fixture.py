#!/usr/bin/env python3
"""The first IMU samples and image stamps of the shared street07-40 recording, read by the
Python `rosbags` package (not by this project's readers), for the extrinsics test.

    python3 -m venv /tmp/rb && /tmp/rb/bin/pip install rosbags
    /tmp/rb/bin/python datasets/tests/data/make_street07_imu_fixture.py [SHARED]

SHARED defaults to ../shared beside the repository. Writes street07_imu_head.txt beside this
script; lines (whitespace-separated, header stamps as seconds and nanoseconds):

    image SEC NSEC                  /cam0/image_raw, the first 3
    imu SEC NSEC AX AY AZ WX WY WZ  /imu0, the first 41: linear_acceleration, angular_velocity
"""

import os
import sys
from pathlib import Path

from rosbags.highlevel import AnyReader

HERE = Path(__file__).resolve().parent
SHARED = Path(sys.argv[1]) if len(sys.argv) > 1 else HERE.parents[3] / "shared"
BAG = SHARED / "data" / "recordings" / "street07-40" / "ros1.bag"


def main():
    images, imu = [], []
    with AnyReader([BAG]) as r:
        for conn, _, raw in r.messages():
            m = r.deserialize(raw, conn.msgtype)
            st = (m.header.stamp.sec, m.header.stamp.nanosec)
            if conn.topic == "/imu0" and len(imu) < 41:
                a, w = m.linear_acceleration, m.angular_velocity
                imu.append((st, (a.x, a.y, a.z, w.x, w.y, w.z)))
            elif conn.topic == "/cam0/image_raw" and len(images) < 3:
                images.append(st)
    lines = ["# The first samples of %s, read with rosbags." % BAG.relative_to(SHARED.parent)]
    lines += ["image %d %d" % st for st in sorted(images)]
    for st, v in sorted(imu):
        lines.append("imu %d %d " % st + " ".join("%.17g" % x for x in v))
    out = HERE / "street07_imu_head.txt"
    out.write_text("\n".join(lines) + "\n")
    print("wrote", out, len(lines), "lines")


if __name__ == "__main__":
    main()
