"""Model-discrepancy diagnosis of drive recordings (issue 5): locate, name, fit, show.

``diagnose(recording, model=None, report_dir=None, json_out=None)`` is the Python API; the
command line is ``rig diagnose RECORDING [--model FILE] --json OUT [--report DIR]`` and the
concealed-effect benchmark ``rig diagnose-bench``. Pure modules (numpy/scipy), no rclpy.
"""

from .diagnose import Diagnosis, diagnose

__all__ = ["diagnose", "Diagnosis"]
