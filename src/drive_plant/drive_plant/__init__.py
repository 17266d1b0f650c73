"""Simulated drive plant: machines, converter, sensors, load machine."""
