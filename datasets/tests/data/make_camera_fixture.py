#!/usr/bin/env python3
"""Reference projections and undistortions from OpenCV, for the camera model's tests.

Writes camera_fixture.txt beside this script (run it from anywhere):

    python3 -m venv /tmp/cv && /tmp/cv/bin/pip install opencv-python-headless numpy
    /tmp/cv/bin/python datasets/tests/data/make_camera_fixture.py

Lines (whitespace-separated, numbers with 17 significant digits):

    model NAME FX FY CX CY WIDTH HEIGHT radtan|equidistant C1 C2 C3 C4
    project NAME X Y Z U V        cv2.projectPoints / cv2.fisheye.projectPoints
    unproject NAME U V X Y        cv2.undistortPoints / cv2.fisheye.undistortPoints
                                  (normalised coordinates, iterated to convergence)
    unseen NAME U V               a fisheye pixel beyond 90 degrees: no point in front

Radtan is OpenCV's plumb-bob model with distortion coefficients (k1, k2, p1, p2) and k3 = 0,
equidistant is cv2.fisheye's (k1, k2, k3, k4): Kalibr's two models.
"""

import os

import cv2
import numpy as np

MODELS = [
    # The shared street07-40 recording's camchain-imucam.yaml.
    ("radtan_street07", 296.6, 296.6, 258.7, 125.4, 512, 256, "radtan",
     [-0.24, 0.055, 0.0004, -0.0003]),
    # EuRoC's cam0 (its sensor.yaml).
    ("radtan_euroc", 458.654, 457.296, 367.215, 248.375, 752, 480, "radtan",
     [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05]),
    # TUM-VI's cam0 (its Kalibr camchain), a fisheye.
    ("equidistant_tumvi", 190.97847715128717, 190.9733070521226, 254.93170605935475,
     256.8974428996504, 512, 512, "equidistant",
     [0.0034823894022493434, 0.0007150348452162257, -0.0020532361418706202,
      0.00020293673591811182]),
    # A stronger fisheye with unequal focal lengths.
    ("equidistant_strong", 300.0, 310.0, 321.5, 238.25, 640, 480, "equidistant",
     [0.1, -0.05, 0.02, -0.004]),
]


def g(x):
    return "%.17g" % x


def main():
    rng = np.random.default_rng(27)
    lines = [
        "# Written by make_camera_fixture.py with OpenCV %s and NumPy %s."
        % (cv2.__version__, np.__version__)
    ]
    for name, fx, fy, cx, cy, w, h, kind, d in MODELS:
        k = np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1]], dtype=np.float64)
        dist = np.array(d, dtype=np.float64)
        lines.append(" ".join(["model", name] + [g(v) for v in (fx, fy, cx, cy)]
                              + [str(w), str(h), kind] + [g(v) for v in d]))
        fisheye = kind == "equidistant"
        crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-15)

        def undistort(px):
            pts = np.asarray(px, dtype=np.float64).reshape(-1, 1, 2)
            if fisheye:
                out = cv2.fisheye.undistortPoints(pts, k, dist, criteria=crit)
            else:
                out = cv2.undistortPoints(pts, k, dist, criteria=crit)
            return out.reshape(-1, 2)

        def project(xyz):
            pts = np.asarray(xyz, dtype=np.float64).reshape(-1, 1, 3)
            zero = np.zeros(3)
            if fisheye:
                out, _ = cv2.fisheye.projectPoints(pts, zero, zero, k, dist)
            else:
                out, _ = cv2.projectPoints(pts, zero, zero, k, dist)
            return out.reshape(-1, 2)

        # Pixels over the whole image, corners and edges included.
        us = np.linspace(-0.5, w - 0.5, 7)
        vs = np.linspace(-0.5, h - 0.5, 5)
        px = np.array([[u, v] for v in vs for u in us]
                      + [[rng.uniform(0, w - 1), rng.uniform(0, h - 1)] for _ in range(15)])
        und = undistort(px)
        # OpenCV must have converged: its own projection gives the pixel back. A fisheye's
        # corners can lie beyond 90 degrees, where no camera point in front images: those
        # are written as `unseen NAME U V`, checked against theta_d(90 degrees).
        back = project(np.hstack([und, np.ones((len(und), 1))]))
        ok = np.abs(back - px).max(axis=1) < 1e-9
        if fisheye:
            t = np.pi / 2
            td90 = t * (1 + d[0] * t**2 + d[1] * t**4 + d[2] * t**6 + d[3] * t**8)
            rd = np.hypot((px[:, 0] - cx) / fx, (px[:, 1] - cy) / fy)
            assert np.array_equal(~ok, rd >= td90), name
        else:
            assert ok.all(), name
        for (u, v), (x, y), good in zip(px, und, ok):
            if good:
                lines.append(" ".join(["unproject", name] + [g(a) for a in (u, v, x, y)]))
            else:
                lines.append(" ".join(["unseen", name, g(u), g(v)]))
        und = und[ok]
        # Camera points in the directions the image sees, at depths 0.5 to 20 m.
        lo, hi = und.min(axis=0), und.max(axis=0)
        for _ in range(30):
            z = rng.uniform(0.5, 20.0)
            a = rng.uniform(lo[0], hi[0])
            b = rng.uniform(lo[1], hi[1])
            p = np.array([a * z, b * z, z])
            (u, v), = project(p)
            lines.append(" ".join(["project", name] + [g(c) for c in (*p, u, v)]))
    out = os.path.join(os.path.dirname(os.path.abspath(__file__)), "camera_fixture.txt")
    with open(out, "w") as f:
        f.write("\n".join(lines) + "\n")
    print("wrote", out, len(lines), "lines")


if __name__ == "__main__":
    main()
