"""
Bring-up of the graph: what starts the nodes together and measures them.

The graph description (``graph``), the simulated session that plays the operator (``session``)
and its report, the soak, the closed-loop timing benchmark, the benchmark registry and paper
002's experiment.
"""
