# Sourced first by the GPU commands (tools/gpu_run.sh, tools/gpu_paper.sh):
#   . "$(dirname "$0")/gpu_setup.sh" OUT_DIR
# creates OUT_DIR and sets `out` to its absolute path, changes to the repository root, exports
# PYTHONUNBUFFERED and QUADJAX_COMMIT (kept if set, else the checkout's short HEAD), installs the
# carried wheels (tools/gpu_env.sh: .whl-lean/ if it holds any, else .whl/, at the lock's
# versions) into /tmp/site when mujoco is not importable, puts the project on PYTHONPATH, and
# writes and prints OUT_DIR/card.txt (date, commit, card, jax and mujoco versions, the wheel folder
# installed). Exits 2 without wheels or mujoco.
mkdir -p "$1"
out=$(cd "$1" && pwd)
cd "$(dirname "${BASH_SOURCE[0]}")/.."
export PYTHONUNBUFFERED=1
export QUADJAX_COMMIT=${QUADJAX_COMMIT:-$(git rev-parse --short HEAD 2>/dev/null || echo unknown)}
wheels="none (mujoco importable)"
if ! python3 -c "import mujoco.mjx" 2>/dev/null; then
  . tools/gpu_env.sh || { echo "error: no wheels in .whl/ and no mujoco" >&2; exit 2; }
  wheels=$_wheels
else
  export PYTHONPATH=${PYTHONPATH:+$PYTHONPATH:}$PWD
fi
{
  date -u +"%F %T UTC"; echo "commit $QUADJAX_COMMIT"
  nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader 2>/dev/null || echo "no GPU"
  python3 -c "import jax, mujoco; print('jax', jax.__version__, jax.devices(), 'mujoco', mujoco.__version__)" 2>&1 | grep -v "Failed to import"
  echo "wheels installed: $wheels"
} > "$out/card.txt"
cat "$out/card.txt"
