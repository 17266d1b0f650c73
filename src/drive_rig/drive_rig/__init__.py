"""Experiments, recording, replay, benchmarks and the rig command line."""
