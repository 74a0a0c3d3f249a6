#!/usr/bin/env bash
# On a networked machine: download into .whl/ the wheels that the offline CUDA host (Python 3.12,
# x86-64) lacks, at the versions of locks/gpu-py312.txt, and check every file's sha256 against the
# lock. The set is the lock minus tools/gpu_host_packages.txt minus what quadjax never imports
# (tools/gpu_wheels.py says which and why).
#   tools/fetch_gpu_wheels.sh                       (or `make gpu-wheels`), about 25 MB
#   tools/fetch_gpu_wheels.sh --with imageio-ffmpeg --with pyopengl
#                                                   also eval --video's mp4 writer and EGL (+71 MB)
#   tools/fetch_gpu_wheels.sh --list                 the packages, name==version, without network
#   tools/fetch_gpu_wheels.sh --lean                 then also .whl-lean/ (about 13 MB), the set for
#                                                   training runs: no sweep stack, MJX without its
#                                                   test meshes (tools/gpu_wheels.py lean); a device
#                                                   call that carries .whl-lean/ installs it instead
# Then copy the project with .whl/ to the host and there: . tools/gpu_env.sh
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
py=${PYTHON:-python3}
dest=${WHEEL_DIR:-$root/.whl}
list=false
lean=false
with=()
while (($#)); do
  case $1 in
    --list) list=true ;;
    --lean) lean=true ;;
    --with) with+=(--with "${2:?--with needs a package name}"); shift ;;
    *) echo "usage: $0 [--list] [--lean] [--with NAME]" >&2; exit 2 ;;
  esac
  shift
done
wheels() { "$py" "$root/tools/gpu_wheels.py" "${with[@]}" "$@"; }

if $list; then
  wheels list
  exit 0
fi

mkdir -p "$dest"
req=$(mktemp)
trap 'rm -f "$req"' EXIT
wheels requirements "$req"
# A wheel of another version left from an earlier lock would be installed too: drop it first.
pins=$(wheels list)
for f in "$dest"/*.whl; do
  [[ -e $f ]] || continue
  base=$(basename "$f")
  pin="$(cut -d- -f1 <<<"$base" | tr '_.A-Z' '--a-z')==$(cut -d- -f2 <<<"$base")"
  if ! grep -qxF "$pin" <<<"$pins"; then
    echo "removing $base: not in the lock's set for the host"
    rm -f "$f"
  fi
done
"$py" -m pip download -q --no-deps --require-hashes --only-binary=:all: \
  --python-version 3.12 --implementation cp --abi cp312 \
  --platform manylinux_2_28_x86_64 --platform manylinux_2_27_x86_64 \
  --platform manylinux_2_17_x86_64 --platform manylinux2014_x86_64 \
  --platform manylinux1_x86_64 --platform any -d "$dest" -r "$req"
wheels verify "$dest"
echo "$(wc -l <<<"$pins") wheels in $dest, $(du -sh "$dest" | cut -f1), sha256 as in the lock"
if $lean; then
  lean_dir=${LEAN_DIR:-$root/.whl-lean}
  wheels lean "$dest" "$lean_dir"
  echo "$(ls "$lean_dir"/*.whl | wc -l) wheels in $lean_dir, $(du -sh "$lean_dir" | cut -f1)"
fi
