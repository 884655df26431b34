"""The ROS layer: QoS profiles (qos), packing into rclpy messages (messages), parameters from specs
(parameters), the one spin loop (spin), the sample-driven node base (sample_driven), the console
entry points (entry), a child's tie to its launcher (lifeline) and the real-time settings (realtime)."""
