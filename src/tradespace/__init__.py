"""tradespace: agile tradespace exploration for spacecraft rendezvous mission design.

Pipeline (each a module; dependencies point down the list):
orbits → roe → dynamics → (scenarios → optimize → dataset → model → mission tools → evaluation) → cli
"""

__version__ = "0.1.0"
