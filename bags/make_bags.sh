#!/usr/bin/env bash
# Regenerates every shipped bag (see bags/README.md). Run from the repo root: ./dev.sh run bags/make_bags.sh
# With --expected-only, only the expected replay summaries (after a change to the model or estimator).
set -euo pipefail
cd "$(dirname "$0")"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( 20 + $$ % 70 ))}"
if [[ "${1:-}" != "--expected-only" ]]; then
# --compress: MCAP zstd chunk compression, a plain indexed .mcap (what ros2 bag record writes with a zstd
# storage preset); every tool that reads MCAP opens it
# The three scenarios carry /imu (sensor_msgs/Imu, 100 Hz, the scenario truck's frame IMU: see README.md).
for s in haul_cycle steep_loaded_descent unstable; do
  hop-monitor synth "$s" --out "synth/$s" --storage mcap --seed 0 --rate-hz 10 --compress --overwrite
done
# The haul cycle's sensor-fault variants and its sqlite3 copy are written without /imu: theirs would be
# synth/haul_cycle's /imu byte for byte (same truth, truck, road and seed), and at 100 Hz it would take
# bags/ past 5 MiB (~46 bytes a message in MCAP, ~400 in the uncompressed .db3): --no-imu.
for s in sensor_dropout noisy_sensors; do
  hop-monitor synth "$s" --out "synth/$s" --storage mcap --seed 0 --rate-hz 10 --compress --no-imu --overwrite
done
# sqlite3 uncompressed: a plain .db3 that sqlite tools and Foxglove open too (--compress would make it
# rosbag2's .db3.zstd, which only ros2 bag and rosbags read); all of bags/ stays under 5 MiB
hop-monitor synth haul_cycle --out synth/haul_cycle_sqlite3 --storage sqlite3 --seed 0 --rate-hz 10 --no-imu --overwrite
# live node on the synthetic publisher, recorded through ROS (sim time, 10x): inputs, /imu and outputs
# (the steep descent without /imu: its IMU would be synth/steep_loaded_descent's, and bags/ would pass 5 MiB)
hop-monitor record --out live/steep_loaded_descent --scenario steep_loaded_descent --speedup 10 --compress --no-imu --overwrite
hop-monitor record --out live/unstable --scenario unstable --speedup 10 --compress --overwrite
fi
# expected summaries of the offline replay (test/test_bags.py compares against these)
mkdir -p expected
for b in synth/haul_cycle synth/haul_cycle_sqlite3 synth/steep_loaded_descent synth/sensor_dropout synth/noisy_sensors \
         live/steep_loaded_descent; do
  hop-monitor replay "$b" --out "/tmp/hop_expected_$$" --no-bag --no-plot --no-progress > /dev/null
  cp "/tmp/hop_expected_$$/summary.json" "expected/$(echo "$b" | tr / _).json"
done
for b in synth/unstable live/unstable; do
  hop-monitor replay "$b" --config ../config/worn_tyres_truck.yaml --out "/tmp/hop_expected_$$" --no-bag --no-plot --no-progress > /dev/null
  cp "/tmp/hop_expected_$$/summary.json" "expected/$(echo "$b" | tr / _).json"
done
rm -rf "/tmp/hop_expected_$$"
