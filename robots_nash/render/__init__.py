"""Pixels: the overlays, the video writer and the choice of a headless GL backend."""

__all__: list[str] = []
