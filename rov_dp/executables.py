"""The package's executables: name -> entry point (module:function). setup.py makes them console scripts
(installed in lib/rov_dp by colcon); the preload server (rov_dp.preload) runs the same entry points in its
forked children. Pure data: read by setup.py without importing the package."""

# ROS nodes (thin) and the launchers
NODES = {
    "plant": "rov_sim.plant_node:main",
    "sensors": "rov_sim.sensors_node:main",
    "kalman": "rov_dp.kalman_node:main",
    "controller": "rov_dp.controller_node:main",
    "allocator": "rov_dp.allocator_node:main",
    "scenario": "rov_dp.scenario_node:main",
    "recorder": "rov_dp.recorder_node:main",
    "container": "rov_dp.container_node:main",  # several of the nodes above in one process (composition)
    "tuner": "rov_dp.tuner_node:main",
}
# not forked by the preload server: the launcher itself and the server
LAUNCHERS = {
    "ros2": "rov_dp.ros2_shim:main",  # `ros2 run rov_dp <exe>` without ros2cli; defers to a real ros2 on PATH
    "preload": "rov_dp.preload:main",  # the preload server (launch_scripts/run.sh starts it)
}
