"""Experiments, recording, replay, benchmarks and the rig command line."""

__version__ = "0.1.0"
