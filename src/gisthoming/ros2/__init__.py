"""ROS support: a ROS 2 node (teach / repeat on topics), its command line, a latency tool.

Importing this package imports no ROS code; the modules that need ``rclpy`` say so (the image
message conversion, shared with the bag reader, is :mod:`gisthoming.imagemsg`):

* :mod:`gisthoming.ros2.params` -- :class:`~gisthoming.Config` as flat ROS parameters (no ROS);
* :mod:`gisthoming.ros2.cli` -- ``gisthoming-ros2`` / ``gisthoming ros2`` (rclpy when run);
* :mod:`gisthoming.ros2.node` -- :class:`~gisthoming.ros2.node.GisthomingNode` (rclpy);
* :mod:`gisthoming.ros2.latency` -- image-in to Twist-out latency over loopback (rclpy).

Install with ``pip install "gisthoming[ros]"`` (ROS 2 Kilted wheels from PyPI; no ROS
installation or sourcing needed).
"""
