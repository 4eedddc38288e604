"""Adapters for real hardware: FAIRINO arm (``fairino``), Jodell gripper over Modbus RTU
(``jodell``), Intel RealSense cameras (``realsense``), tactile pads seen by a camera each
(``camera``, deploy.hardware.tactile_camera); and the simulated robot's (``sim``), which wrap a
simulated world handed in as ``world=``.

Each imports its SDK lazily, at construction, and fails then with what to install or which
device, port or address to check. They are registered by name in deploy.interfaces.
"""
