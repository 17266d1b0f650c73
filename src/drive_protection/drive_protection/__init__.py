"""Protection supervisor: energy-meter overcurrent, overspeed, watchdog."""
