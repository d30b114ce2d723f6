#!/usr/bin/env bash
# Makes MuJoCo 3.17.0 available to conductor-sim's `mujoco` feature: installs the PyPI wheel
# (if it is not there) and links its libmujoco into target/mujoco, where .cargo/config.toml
# points mujoco-rs (MUJOCO_DYNAMIC_LINK_DIR) and the simulator's tests find it at run time.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
python="${PYTHON:-python3}"
version="3.17.0"
if ! "$python" -c "import mujoco, sys; sys.exit(mujoco.__version__ != '$version')" 2>/dev/null; then
  "$python" -m pip install --quiet "mujoco==$version"
fi
lib="$("$python" -c "import mujoco, os; print(os.path.join(os.path.dirname(mujoco.__file__), 'libmujoco.so.$version'))")"
if [ ! -f "$lib" ]; then
  echo "mujoco-setup: the mujoco wheel has no $lib" >&2
  exit 1
fi
mkdir -p "$root/target/mujoco"
ln -sf "$lib" "$root/target/mujoco/libmujoco.so"
ln -sf "$lib" "$root/target/mujoco/libmujoco.so.$version"
echo "MuJoCo $version: $lib → $root/target/mujoco"
