"""``rig node PKG EXE [--ros-args ...]``: start one node the way ``ros2 run`` would.

ros2cli is not installable here, so the rig resolves the same ament layout itself:
``<prefix>/lib/<package>/<executable>`` for each prefix on ``AMENT_PREFIX_PATH`` (a colcon
``install/`` or a full ROS 2 install) and then this environment's own prefix (editable
installs put executables there too); failing that, the console-script entry point the
package's distribution declares. It never shadows a real ``ros2``.
"""

from __future__ import annotations

import os
import sys
from importlib import metadata
from pathlib import Path

from drive_core.errors import RigError


def prefixes() -> list[Path]:
    out = [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    out.append(Path(sys.prefix))
    return out


def resolve(package: str, executable: str) -> list[str]:
    """argv that runs ``executable`` of ``package`` (with this interpreter where Python)."""
    for prefix in prefixes():
        path = prefix / "lib" / package / executable
        if path.is_file() and os.access(path, os.X_OK):
            return [sys.executable, str(path)] if _is_python_script(path) else [str(path)]
    for ep in metadata.entry_points(group="console_scripts"):
        if ep.name == executable and ep.value.split(".")[0] == package:
            return [sys.executable, "-c", f"import sys; from {ep.module} import {ep.attr} as m; sys.exit(m())"]
    known = list_executables()
    hint = ", ".join(f"{p} {e}" for p, es in sorted(known.items()) for e in es) or "none"
    if package not in known:
        raise RigError(f"package {package!r} not found (on AMENT_PREFIX_PATH or in this environment); "
                       f"known executables: {hint}")
    raise RigError(f"no executable {executable!r} in package {package!r}; it has: {', '.join(known[package])}")


def _is_python_script(path: Path) -> bool:
    try:
        with open(path, "rb") as f:
            return b"python" in f.readline()
    except OSError:
        return False


def list_executables() -> dict[str, list[str]]:
    """Packages with executables found on the prefixes (rig and others)."""
    found: dict[str, set[str]] = {}
    for prefix in prefixes():
        lib = prefix / "lib"
        if not lib.is_dir():
            continue
        for pkg_dir in lib.iterdir():
            marker = prefix / "share" / "ament_index" / "resource_index" / "packages" / pkg_dir.name
            if pkg_dir.is_dir() and marker.exists():
                exes = {p.name for p in pkg_dir.iterdir() if p.is_file() and os.access(p, os.X_OK)}
                if exes:
                    found.setdefault(pkg_dir.name, set()).update(exes)
    return {k: sorted(v) for k, v in found.items()}


def exec_node(package: str, executable: str, args: list[str]) -> None:
    """Replace this process with the node (signals go straight to it)."""
    from drive_ros import with_fastdds_profile

    argv = resolve(package, executable) + list(args)
    os.execve(argv[0], argv, with_fastdds_profile(os.environ))
