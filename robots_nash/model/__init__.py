"""The paper's mathematics: games, graphs, the rule's parameters, the communication schemes, the
network model, the NE solver and the theory. numpy, scipy and networkx only (and numba for the
objects' compiled forms); nothing here imports MuJoCo or draws."""

__all__: list[str] = []
