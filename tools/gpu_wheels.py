"""The wheels the offline CUDA host lacks, read from the GPU lock (for tools/fetch_gpu_wheels.sh).

The set is the lock's packages minus the host's preinstalled ones (tools/gpu_host_packages.txt)
minus UNUSED, the stacks that the lock holds but nothing quadjax runs imports, and minus OPTIONAL
unless asked for (``--with NAME``). Versions and sha256 hashes come from the lock only. Standard
library only: it runs on the networked machine before anything is installed.

    python3 tools/gpu_wheels.py list                  # name==version, one a line
    python3 tools/gpu_wheels.py requirements OUT.txt  # the same with the lock's --hash lines
    python3 tools/gpu_wheels.py verify DIR            # one wheel per package, hashes match
    python3 tools/gpu_wheels.py lean DIR OUT          # DIR's wheels for training runs (below)

``lean`` copies a verified set for the device calls that carry the tree and the wheels together
under a size limit: without the sweep's stack (SWEEP: only ``quadjax.sweep`` imports it, and the
GPU commands of tools/gpu_run.sh run no sweep), and with mujoco-mjx rewritten without
``mujoco/mjx/test_data/`` (6.5 MB of meshes that only MJX's own tests read; its RECORD lists what
is left, with their hashes), about 13 MB instead of 25.
"""

from __future__ import annotations

import argparse
import hashlib
import re
import shutil
import sys
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LOCK = ROOT / "locks" / "gpu-py312.txt"
HOST = ROOT / "tools" / "gpu_host_packages.txt"

# In the lock, but nothing quadjax runs on the host imports them (tests/test_gpu_wheels.py imports
# quadjax with them blocked), by what pulls them in:
_UNUSED_BY_WHY = {
    # orbax-checkpoint's etils[epath]: gs:// paths; quadjax reads and writes local paths only
    "etils gcs": ("gcsfs", "google-api-core", "google-auth", "google-auth-oauthlib",
                  "google-cloud-core", "google-cloud-storage", "google-cloud-storage-control",
                  "google-crc32c", "google-resumable-media", "googleapis-common-protos",
                  "grpc-google-iam-v1", "grpcio-status", "opentelemetry-api", "proto-plus",
                  "pyasn1", "pyasn1-modules", "oauthlib", "requests-oauthlib", "cryptography",
                  "decorator", "cffi", "pycparser"),
    # brax.visualizer's web server
    "brax flask": ("flask", "flask-cors", "blinker", "itsdangerous"),
    # mujoco's Studio app and Filament renderer (mujoco.studio, mujoco.mjrf; 11 MB of wheels):
    # quadjax renders through mujoco.Renderer and opens mujoco.viewer only on a desktop
    "mujoco studio": ("mujoco-studio", "mujoco-studio-wasm"),
}  # fmt: skip
UNUSED = frozenset(name for names in _UNUSED_BY_WHY.values() for name in names)

# Imported by one command only, and large: fetched with ``--with NAME``.
OPTIONAL = {
    "imageio-ffmpeg": "mp4 writer of `quadjax.eval --video` (a 68 MB wheel: ffmpeg inside)",
    "pyopengl": "mujoco's EGL / OSMesa rendering, `quadjax.eval --video` only (a 3 MB wheel)",
}

# Imported by `quadjax.sweep` alone (Optuna and what it pulls in): left out by ``lean``.
SWEEP = ("optuna", "sqlalchemy", "alembic", "mako", "colorlog")
# A wheel's folder that nothing outside the package's tests reads: dropped by ``lean``.
TEST_DATA = {"mujoco-mjx": "mujoco/mjx/test_data/"}

_PIN = re.compile(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==([^\s;\\]+)")
_HASH = re.compile(r"--hash=sha256:([0-9a-f]{64})")


def normalize(name: str) -> str:
    """PEP 503 name: lower case, runs of ``-_.`` as one ``-``."""
    return re.sub(r"[-_.]+", "-", name).lower()


def read_lock(path: Path = LOCK) -> dict[str, tuple[str, frozenset[str]]]:
    """``{name: (version, sha256 hashes)}`` of a ``uv pip compile --generate-hashes`` file."""
    pins: dict[str, tuple[str, frozenset[str]]] = {}
    name = None
    for line in path.read_text().splitlines():
        if match := _PIN.match(line):
            name = normalize(match[1])
            pins[name] = (match[2], frozenset(_HASH.findall(line)))
        elif name and (hashes := _HASH.findall(line)):
            version, known = pins[name]
            pins[name] = (version, known | set(hashes))
        elif not line.startswith(" "):
            name = None
    return pins


def read_host(path: Path = HOST) -> set[str]:
    """Normalized names of the host's preinstalled packages (``#`` starts a comment)."""
    lines = (line.split("#")[0].strip() for line in path.read_text().splitlines())
    return {normalize(line) for line in lines if line}


def missing(
    lock: Path = LOCK, host: Path = HOST, extra: tuple[str, ...] = ()
) -> dict[str, tuple[str, frozenset[str]]]:
    """The lock's pins that the host lacks and quadjax needs (OPTIONAL ones only if in ``extra``),
    sorted by name."""
    pins, have = read_lock(lock), read_host(host)
    extra = tuple(normalize(n) for n in extra)
    if unknown := [n for n in extra if n not in OPTIONAL]:
        raise ValueError(f"--with takes one of {sorted(OPTIONAL)}, not {unknown}")
    skip = have | UNUSED | (set(OPTIONAL) - set(extra))
    return {n: pins[n] for n in sorted(pins) if n not in skip}


def wheel_package(filename: str) -> str:
    """Normalized distribution name of a wheel file (``name-version-...-tag.whl``)."""
    return normalize(filename.split("-")[0])


def verify(directory: Path, wanted: dict[str, tuple[str, frozenset[str]]]) -> list[str]:
    """Problems with ``directory``'s wheels: each wanted package once, at its pinned version, with
    a sha256 the lock lists; nothing else. Empty when all is well."""
    problems, seen = [], {}
    for path in sorted(directory.glob("*.whl")):
        name = wheel_package(path.name)
        if name not in wanted:
            problems.append(f"{path.name}: not in the set for the host")
            continue
        version, hashes = wanted[name]
        if path.name.split("-")[1] != version:
            problems.append(f"{path.name}: the lock pins {name}=={version}")
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
        if digest not in hashes:
            problems.append(f"{path.name}: sha256 {digest} is not among the lock's hashes")
        seen.setdefault(name, []).append(path.name)
    for name in wanted:
        if len(seen.get(name, [])) != 1:
            problems.append(f"{name}: {len(seen.get(name, []))} wheels, expected 1")
    return problems


def strip_wheel(src: Path, dest: Path, prefix: str) -> int:
    """Writes ``src`` to ``dest`` without the members under ``prefix`` (and their RECORD lines);
    returns how many were dropped."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as zout:
        members = [m for m in zin.infolist() if not m.filename.startswith(prefix)]
        dropped = len(zin.infolist()) - len(members)
        for member in members:
            data = zin.read(member)
            if member.filename.endswith(".dist-info/RECORD"):
                lines = data.decode().splitlines()
                data = ("\n".join(ln for ln in lines if not ln.startswith(prefix)) + "\n").encode()
            zout.writestr(member, data)
    return dropped


def lean(directory: Path, out: Path) -> list[str]:
    """Copies ``directory``'s wheels into ``out`` (emptied of wheels first) without SWEEP's, each
    TEST_DATA folder dropped; returns one line per wheel changed or left out."""
    out.mkdir(parents=True, exist_ok=True)
    for old in out.glob("*.whl"):
        old.unlink()
    report = []
    for path in sorted(directory.glob("*.whl")):
        name = wheel_package(path.name)
        if name in SWEEP:
            report.append(f"{path.name}: left out (the sweep's)")
        elif name in TEST_DATA:
            dropped = strip_wheel(path, out / path.name, TEST_DATA[name])
            report.append(f"{path.name}: {dropped} files under {TEST_DATA[name]} dropped")
        else:
            shutil.copy2(path, out / path.name)
    return report


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lock", type=Path, default=LOCK)
    parser.add_argument("--host", type=Path, default=HOST)
    parser.add_argument("--with", dest="extra", action="append", default=[], metavar="NAME",
                        help=f"also one of {', '.join(OPTIONAL)}")  # fmt: skip
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("list")
    sub.add_parser("requirements").add_argument("out", type=Path)
    sub.add_parser("verify").add_argument("directory", type=Path)
    lean_parser = sub.add_parser("lean")
    lean_parser.add_argument("directory", type=Path)
    lean_parser.add_argument("out", type=Path)
    args = parser.parse_args(argv)
    try:
        wanted = missing(args.lock, args.host, tuple(args.extra))
    except ValueError as exc:
        parser.error(str(exc))
    if args.command == "list":
        print("\n".join(f"{n}=={v}" for n, (v, _) in wanted.items()))
    elif args.command == "requirements":
        lines = [f"{n}=={v} " + " ".join(f"--hash=sha256:{h}" for h in sorted(hs))
                 for n, (v, hs) in wanted.items()]  # fmt: skip
        args.out.write_text("\n".join(lines) + "\n")
    elif args.command == "lean":
        if problems := verify(args.directory, wanted):
            for problem in problems:
                print(f"error: {problem}", file=sys.stderr)
            return 1
        print("\n".join(lean(args.directory, args.out)))
    else:
        problems = verify(args.directory, wanted)
        for problem in problems:
            print(f"error: {problem}", file=sys.stderr)
        return 1 if problems else 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
