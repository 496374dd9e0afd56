"""MJCF scene templates of robots_nash (data only; shipped in the wheel as ``robots_nash.mjcf``)."""
