"""heeltoe_bringup: the launch file that starts the heeltoe node suite on a native ROS 2 install."""
