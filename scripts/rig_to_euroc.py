#!/usr/bin/env python3
"""Rewrites a sensor-rig folder of `ulvio synth --format kitti --camera ...` (frames.csv,
imu0.csv, camchain-imucam.yaml, gt.tum) as an EuRoC ASL `mav0/` folder, the way a recording
of EuRoC's layout would come: cam0/data.csv with the frames (symlinked), imu0/data.csv moved
onto the camera's clock (EuRoC's sensors share one; Kalibr's t_imu = t_cam + timeshift), and
cam0/sensor.yaml with the intrinsics, the distortion and T_BS = inv(T_cam_imu) (the IMU is
EuRoC's body frame). Standard library and ruamel.yaml only.

    python3 scripts/rig_to_euroc.py RIG_FOLDER OUT   # writes OUT/mav0/
"""
import csv
import os
import sys

from ruamel.yaml import YAML


def invert(t):
    """The inverse of a rigid 4 x 4 transform (rows)."""
    r = [row[:3] for row in t[:3]]
    p = [row[3] for row in t[:3]]
    rt = [[r[j][i] for j in range(3)] for i in range(3)]
    q = [-sum(rt[i][k] * p[k] for k in range(3)) for i in range(3)]
    return [rt[i] + [q[i]] for i in range(3)] + [[0.0, 0.0, 0.0, 1.0]]


def main(rig, out):
    cam = YAML(typ="safe").load(open(os.path.join(rig, "camchain-imucam.yaml")))["cam0"]
    if cam["distortion_model"] != "radtan":
        sys.exit("only radtan cameras are written (EuRoC's radial-tangential)")
    shift_ns = round(float(cam.get("timeshift_cam_imu", 0.0)) * 1e9)
    mav0 = os.path.join(out, "mav0")
    for sub in ("cam0", "imu0"):
        os.makedirs(os.path.join(mav0, sub), exist_ok=True)
    data = os.path.join(mav0, "cam0", "data")
    os.makedirs(data, exist_ok=True)
    with open(os.path.join(rig, "frames.csv")) as f, open(
        os.path.join(mav0, "cam0", "data.csv"), "w"
    ) as g:
        g.write("#timestamp [ns],filename\n")
        for row in csv.reader(line for line in f if not line.startswith("#")):
            stamp, path = row[0], row[1]
            name = f"{stamp}.png"
            link = os.path.join(data, name)
            if not os.path.exists(link):
                os.symlink(os.path.abspath(os.path.join(rig, path)), link)
            g.write(f"{stamp},{name}\n")
    with open(os.path.join(rig, "imu0.csv")) as f, open(
        os.path.join(mav0, "imu0", "data.csv"), "w"
    ) as g:
        g.write("#timestamp [ns],w_x,w_y,w_z,a_x,a_y,a_z\n")
        for line in f:
            if line.startswith("#"):
                continue
            stamp, rest = line.split(",", 1)
            g.write(f"{int(stamp) - shift_ns},{rest}")
    t_bs = invert(cam["T_cam_imu"])
    flat = ", ".join(f"{v:.15g}" for row in t_bs for v in row)
    w, h = cam["resolution"]
    fx, fy, cx, cy = cam["intrinsics"]
    d = ", ".join(f"{v:.15g}" for v in cam["distortion_coeffs"])
    with open(os.path.join(mav0, "cam0", "sensor.yaml"), "w") as g:
        g.write(
            "sensor_type: camera\ncomment: written by scripts/rig_to_euroc.py\nT_BS:\n"
            f"  cols: 4\n  rows: 4\n  data: [{flat}]\nrate_hz: 10\nresolution: [{w}, {h}]\n"
            f"camera_model: pinhole\nintrinsics: [{fx}, {fy}, {cx}, {cy}] #fu, fv, cu, cv\n"
            f"distortion_model: radial-tangential\ndistortion_coefficients: [{d}]\n"
        )


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2])
