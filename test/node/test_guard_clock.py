"""The guard's stamp checks use a sim clock that never goes back: rclpy's TimeSource applies every /clock message,
also a malformed one from the past, and a clock set back used to make the guard reject the graph's own current
messages as future stamps (a lockstep run then stalled for good; found by test_fuzz_graph)."""
import numpy as np
import rclpy
from rclpy.parameter import Parameter
from rclpy.time import Time

from rov_dp import ros_io as rio
from rov_dp.guard import Guard


def test_clock_set_back_does_not_make_current_messages_future():
    rclpy.init(args=[])
    try:
        node = rclpy.create_node("guard_clock", parameter_overrides=[
            Parameter("use_sim_time", Parameter.Type.BOOL, True)])
        clock = node.get_clock()
        clock._set_ros_time_is_active(True)   # what the TimeSource does with use_sim_time
        g = Guard(node)
        t = 40.0
        clock.set_ros_time_override(Time(nanoseconds=rio.to_ns(t), clock_type=clock.clock_type))
        msg = rio.pose_msg(t, np.zeros(6))
        assert g.check("reference", msg) is not None
        clock.set_ros_time_override(Time(nanoseconds=rio.to_ns(2.0), clock_type=clock.clock_type))  # fuzzed /clock
        assert g.check("reference", rio.pose_msg(t + 0.1, np.zeros(6))) is not None   # still current, accepted
        assert g.check("reference", rio.pose_msg(t + 5.0, np.zeros(6))) is None       # really ahead: refused
        assert g.counter.counts == {("reference", "future_stamp"): 1}
        node.destroy_node()
    finally:
        rclpy.shutdown()
