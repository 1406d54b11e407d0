"""Trajectory optimization: convex relaxation, chance-constrained passive safety, SCvx*."""
