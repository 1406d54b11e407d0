"""Datasets of solved instances: generation (parallel, resumable), HDF5 storage, splits, statistics."""

from tradespace.dataset.generate import DEFAULT_SHARD_SIZE, GenerateReport, generate, solve_instance
from tradespace.dataset.reader import SPLITS, Trajectories, info, load, split_of, statistics
from tradespace.dataset.store import DatasetError, manifest_hash

__all__ = [
    "generate",
    "solve_instance",
    "GenerateReport",
    "DEFAULT_SHARD_SIZE",
    "load",
    "info",
    "split_of",
    "statistics",
    "Trajectories",
    "SPLITS",
    "DatasetError",
    "manifest_hash",
]
