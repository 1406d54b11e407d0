"""Mission tools: catalogs, Pareto fronts over flight time, catalog sweeps."""
