"""Rig calibration from ChArUco board images (OpenCV): intrinsics, extrinsics, hand-eye.

``board``: the board's geometry, its printable image and corner detection; ``solve``: the
calibration maths (per camera K and distortion, camera-to-world poses from the board lying on
the table, the robot base from the board held by the robot). No simulator import: the same
code calibrates a real rig from photographs.
"""
