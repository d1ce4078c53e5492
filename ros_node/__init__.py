"""ROS 2 front end of detune_sim: rotor node, monitor node, MCAP replay (needs rclpy).

``python -m ros_node`` runs the rotor node (rotor_node.py lists its topics, parameters and
services); ``python -m ros_node.monitor_node`` the monitor; ``replay_ros.republish`` plays an MCAP
log onto ROS topics.  detune_sim never imports this package.
"""
