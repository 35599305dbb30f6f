"""The sensor simulator: a 3-D world, smooth vehicle motions with exact derivatives, and the
sensors of the course (wheel encoders, IMU, magnetometer, GNSS, LiDAR; the RGB-D camera lives
in ``render`` / ``rgbd_sequences``), plus named sequences written in the real data-set formats.

Modules: ``world`` (primitives and scenes), ``motion`` (``SmoothTrajectory`` and generators),
``wheels``, ``imu``, ``gnss``, ``raycast``, ``lidar`` (sensor models), ``sequences`` (named
sequences and their cache), ``cli`` (``odolib data``).
"""
