"""rosbag2 files without ROS (rosbags): synthetic telemetry, the offline replay and its outputs.

``scenarios``  synthetic haul-cycle telemetry (speed, grade, payload over time)
``format``     a rosbag2 writer producing Jazzy's metadata (MCAP and sqlite3)
``replay``     read a bag, run the monitor over it, write timeline/summary/report/results bag
"""
