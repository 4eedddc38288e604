"""Recording demonstrations from a real rig into the raw episode format (``ocra record``).

``sources``: frame sources (RealSense by serial, UVC device by index, video or image-sequence
file by path); ``sync``: matching every stream to the slowest one by timestamp; ``recorder``:
the capture loop and the episode writer; ``config``: the ``record`` section of params.yaml.
"""
