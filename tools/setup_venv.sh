#!/usr/bin/env bash
# Create (or refresh) the project's virtual environment .venv from pinned requirements and
# install the rig's packages into it. Idempotent; quiet unless something fails.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
py=${PYTHON:-python3.11}
if [ ! -x .venv/bin/python ]; then
  "$py" -m venv .venv
fi
stamp=.venv/.requirements.sha
want=$(cat requirements.txt src/*/setup.py | sha256sum | cut -d' ' -f1)
if [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
  .venv/bin/python -m pip install -q --disable-pip-version-check -r requirements.txt
  # editable installs: console scripts in .venv/bin, sources stay in src/ (the runner
  # also resolves colcon's lib/<pkg>/<exe> layout over AMENT_PREFIX_PATH)
  args=()
  for p in src/*/setup.py; do args+=(-e "$(dirname "$p")"); done
  .venv/bin/python -m pip install -q --disable-pip-version-check --no-deps --no-build-isolation "${args[@]}"
  echo "$want" > "$stamp"
fi
# Editable installs put each package's executables in .venv/lib/<pkg>/<exe> (setup.cfg
# script_dir), the ament layout; make the venv a proper ament prefix (resource index
# markers + package.xml) so ament_index look-ups and `rig node` find them, and put the
# single command-line entry point `rig` on .venv/bin.
for d in src/*/; do
  p=$(basename "$d")
  mkdir -p .venv/share/ament_index/resource_index/packages ".venv/share/$p"
  : > ".venv/share/ament_index/resource_index/packages/$p"
  cp "$d/package.xml" ".venv/share/$p/package.xml"
done
ln -sf ../lib/drive_rig/rig .venv/bin/rig
# Compile the numba kernels once (cache=True, next to the sources): the node processes of a
# graph then load them from the cache instead of all compiling at once in their first period.
.venv/bin/python -c "from drive_rig.fused import warm_up; warm_up()"
