"""MuJoCo behind the plant interface: the robot scene (``MjSpec``) and the MuJoCo plant."""

__all__: list[str] = []
