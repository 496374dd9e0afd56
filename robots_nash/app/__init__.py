"""The user surface: the command line, scenario files (``config``), outputs, plots, tables,
sweeps and the benchmark. Nothing below this package reads a scenario file."""

__all__: list[str] = []
