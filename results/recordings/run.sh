#!/bin/bash
# The acceptance run of `ulvio run` on a robot's recording: the street world along KITTI 07
# (all 1101 frames) through a 640 x 480 camera with radtan distortion, the IMU mounted rotated
# (20, -35, 60 degrees) at 200 Hz with its stamps 5 ms late, written as a ROS 2 bag (MCAP) and
# a ROS 1 bag by the Python rosbags package (scripts/bag_from_folder.py) and by this project's
# own writers (`ulvio synth --format mcap|rosbag`); each bag run with its Kalibr calibration,
# without it, and with the rotation left out of it (T_cam_imu's rotation the identity), beside
# the same drive rendered in the training camera.
#
# Usage, from the repository root with ../shared beside it:
#   results/recordings/run.sh [ULVIO] [PYTHON] > results/recordings/acceptance.log 2>&1
# PYTHON has rosbags and OpenCV: python3 -m venv /tmp/rosbags &&
#   /tmp/rosbags/bin/pip install rosbags opencv-python-headless
# Writes results/recordings/runs.jsonl (one `ulvio run --json` line per run, with its name)
# and results/recordings/acceptance.md (the table); the bags go to $WORK (default
# /tmp/ulvio-acceptance, about 4 GB), which is left for inspection.
set -euo pipefail
ulvio=$(realpath "${1:-target/release/ulvio}")
py=${2:-/tmp/rosbags/bin/python}
work=${WORK:-/tmp/ulvio-acceptance}
here=results/recordings
kitti=../shared/data/kitti
rig=(--drive kitti:07 --camera pinhole:640,480,440,440,320,240
  --distortion radtan:-0.28,0.07,2e-4,-1e-4 --imu-rate 200 --imu-rotation 20,-35,60
  --time-offset 0.005)
mkdir -p "$work"
runs=$here/runs.jsonl
: > "$runs"
t0=$SECONDS
stamp() { echo "== $* ($((SECONDS - t0)) s)"; }

stamp "the training camera"
line=$("$ulvio" run --data $kitti --seq 07 --world street --format tum --out "$work/training.tum" --json)
echo "{\"name\": \"training camera\", \"run\": $line}" >> "$runs"

stamp "render the rig folder"
rm -rf "$work/folder" "$work/rosbags" "$work/ours-mcap" "$work/ours-rosbag"
"$ulvio" synth "${rig[@]}" --format kitti --out "$work/folder"
stamp "rosbags: ROS 2 (PNG CompressedImage) and ROS 1 (raw bgr8 Image)"
"$py" scripts/bag_from_folder.py "$work/folder" "$work/rosbags" --ros2-images png --ros1-images raw
stamp "our writers"
"$ulvio" synth "${rig[@]}" --format mcap --out "$work/ours-mcap"
"$ulvio" synth "${rig[@]}" --format rosbag --out "$work/ours-rosbag"

# The calibration with the rotation left out: T_cam_imu's rotation the identity.
for d in rosbags ours-mcap ours-rosbag; do
  python3 - "$work/$d/camchain-imucam.yaml" "$work/$d/camchain-identity.yaml" <<'EOF'
import sys
lines = open(sys.argv[1]).read().splitlines()
i = lines.index("  T_cam_imu:")
for r in range(3):
    t = lines[i + 1 + r].split(",")[-1].strip(" ]")
    row = ["1.0" if c == r else "0.0" for c in range(3)] + [t]
    lines[i + 1 + r] = "  - [" + ", ".join(row) + "]"
open(sys.argv[2], "w").write("\n".join(lines) + "\n")
EOF
done

run() { # NAME BAG DIR [--calib FILE]
  local name=$1 bag=$2 dir=$3
  shift 3
  stamp "run: $name"
  local line
  line=$("$ulvio" run --data "$bag" "$@" --gt "$dir/gt.tum" --format tum --out "$work/$(echo "$name" | tr ' ,/' '___').tum" --json)
  echo "{\"name\": \"$name\", \"run\": $line}" >> "$runs"
}
for spec in "rosbags ROS 2 (MCAP)|rosbags/ros2|rosbags" "rosbags ROS 1|rosbags/ros1.bag|rosbags" \
  "our MCAP writer|ours-mcap/ros2|ours-mcap" "our ROS 1 writer|ours-rosbag/ros1.bag|ours-rosbag"; do
  IFS='|' read -r name bag dir <<< "$spec"
  run "$name, --calib" "$work/$bag" "$work/$dir" --calib "$work/$dir/camchain-imucam.yaml"
  run "$name, rotation left out" "$work/$bag" "$work/$dir" --calib "$work/$dir/camchain-identity.yaml"
  run "$name, no --calib" "$work/$bag" "$work/$dir"
done

stamp "table"
python3 $here/table.py "$runs" > $here/acceptance.md
cat $here/acceptance.md
stamp "done"
