# Sourced first by the GPU commands (tools/gpu_run.sh, tools/gpu_paper.sh):
#   . "$(dirname "$0")/gpu_setup.sh" OUT_DIR
# creates OUT_DIR and sets `out` to its absolute path, changes to the repository root, exports
# PYTHONUNBUFFERED and QUADJAX_COMMIT (kept if set, else the checkout's short HEAD, "+changes"
# when the files differ from it), installs the carried wheels (tools/gpu_env.sh: .whl-lean/ if it
# holds any, else .whl/, at the lock's versions) into /tmp/site when mujoco is not importable, puts
# the project on PYTHONPATH, points JAX_COMPILATION_CACHE_DIR at .jax_cache/ unless set, and
# writes and prints OUT_DIR/card.txt (date, commit and tree, card, jax and mujoco versions, the
# wheel folder installed, the cache and how many files it held). Exits 2 without wheels or mujoco.
# The tree is git's hash of the files that run (HEAD's tracked files as they are now, plus the
# untracked ones git does not ignore): a copy of the checkout may carry an older .git, whose HEAD
# then names the wrong commit; `git rev-parse COMMIT^{tree}` gives the same hash for the commit
# whose files ran.
mkdir -p "$1"
out=$(cd "$1" && pwd)
cd "$(dirname "${BASH_SOURCE[0]}")/.."
export PYTHONUNBUFFERED=1
tree=unknown
index=$(mktemp -d)/index
if GIT_INDEX_FILE=$index git read-tree HEAD 2>/dev/null && GIT_INDEX_FILE=$index git add -A . 2>/dev/null; then
  tree=$(GIT_INDEX_FILE=$index git write-tree | cut -c1-12)
fi
rm -rf "$(dirname "$index")"
if [ -z "${QUADJAX_COMMIT:-}" ]; then
  QUADJAX_COMMIT=$(git rev-parse --short HEAD 2>/dev/null || echo unknown)
  [ "$tree" = unknown ] || [ "$(git rev-parse HEAD^{tree} | cut -c1-12)" = "$tree" ] \
    || QUADJAX_COMMIT="$QUADJAX_COMMIT+changes"
fi
export QUADJAX_COMMIT
# A persistent compilation cache in the checkout (ignored by git, so it is neither in the tree
# hash nor carried): a later call on the same warm machine loads what an earlier one compiled,
# e.g. the same preset with another --seed. A cache already set (the test suite's) is kept.
export JAX_COMPILATION_CACHE_DIR=${JAX_COMPILATION_CACHE_DIR:-$PWD/.jax_cache}
cached=$(find "$JAX_COMPILATION_CACHE_DIR" -type f 2>/dev/null | wc -l)
wheels="none (mujoco importable)"
if ! python3 -c "import mujoco.mjx" 2>/dev/null; then
  . tools/gpu_env.sh || { echo "error: no wheels in .whl/ and no mujoco" >&2; exit 2; }
  wheels=$_wheels
else
  export PYTHONPATH=${PYTHONPATH:+$PYTHONPATH:}$PWD
fi
{
  date -u +"%F %T UTC"; echo "commit $QUADJAX_COMMIT, tree $tree"
  nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader 2>/dev/null || echo "no GPU"
  python3 -c "import jax, mujoco; print('jax', jax.__version__, jax.devices(), 'mujoco', mujoco.__version__)" 2>&1 | grep -v "Failed to import"
  echo "wheels installed: $wheels"
  echo "compilation cache: ${JAX_COMPILATION_CACHE_DIR#"$PWD"/}, $cached files at the start"
} > "$out/card.txt"
cat "$out/card.txt"
