"""Parameter and state estimators: load-torque observer and more."""
