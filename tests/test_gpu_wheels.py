"""tools/fetch_gpu_wheels.sh, without network: the wheels it fetches for the offline CUDA host are
the GPU lock's pins (versions and hashes), none of them is on the host already, and quadjax imports
with the host's packages plus these (the ones left out, blocked, are really not needed); the lean
set (``gpu_wheels.py lean``) drops what it says and still serves every module but the sweep."""

import hashlib
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LOCK = ROOT / "locks" / "gpu-py312.txt"
SCRIPT = ROOT / "tools" / "fetch_gpu_wheels.sh"

sys.path.insert(0, str(ROOT / "tools"))
import gpu_wheels  # noqa: E402

# What quadjax needs on the host by any account: the mujoco / MJX / Brax stack, the entry points.
ESSENTIAL = ("mujoco", "mujoco-core", "mujoco-mjx", "brax", "jaxopt", "ml-collections", "trimesh",
             "tensorboardx", "gymnasium", "optuna", "sqlalchemy", "alembic")  # fmt: skip


def lock_pins() -> dict[str, str]:
    """name -> version, read independently of tools/gpu_wheels.py."""
    pins = {}
    for line in LOCK.read_text().splitlines():
        if match := re.match(r"^([A-Za-z0-9][\w.-]*)==(\S+)", line):
            pins[re.sub(r"[-_.]+", "-", match[1]).lower()] = match[2]
    return pins


def script_list(*args: str) -> dict[str, str]:
    out = subprocess.run(["bash", str(SCRIPT), *args, "--list"], capture_output=True, text=True,
                         timeout=60, check=True).stdout  # fmt: skip
    return dict(line.split("==") for line in out.splitlines())


def test_the_script_fetches_lock_pins_the_host_lacks():
    pins, fetched = lock_pins(), script_list()
    assert set(ESSENTIAL) <= set(fetched)
    for name, version in fetched.items():
        assert pins.get(name) == version, name
    host = gpu_wheels.read_host()
    assert "jax" in host and "flax" in host and not set(fetched) & host
    # Every pin of the lock is fetched, on the host, or left out with a reason.
    left_out = set(gpu_wheels.UNUSED) | set(gpu_wheels.OPTIONAL)
    assert set(pins) == set(fetched) | (set(pins) & host) | left_out
    assert not set(fetched) & left_out and left_out <= set(pins)
    with_video = script_list("--with", "imageio-ffmpeg")
    assert with_video == {**fetched, "imageio-ffmpeg": pins["imageio-ffmpeg"]}


def test_requirements_carry_every_hash_of_the_lock(tmp_path):
    out = tmp_path / "req.txt"
    assert gpu_wheels.main(["requirements", str(out)]) == 0
    lines = out.read_text().splitlines()
    text = LOCK.read_text()
    for line in lines:
        pin, *hashes = line.split()
        block = text[text.index(f"\n{pin} ") :].split("\n", 1)[1]
        block = block[: re.search(r"\n[a-z0-9]", block).start()]
        want = set(re.findall(r"sha256:([0-9a-f]{64})", block))
        assert want and {h.removeprefix("--hash=sha256:") for h in hashes} == want, pin


def test_verify_rejects_a_tampered_wheel_a_stray_and_a_gap(tmp_path):
    wanted = {"alpha": ("1.0", frozenset({hashlib.sha256(b"good").hexdigest()})),
              "beta-pkg": ("2.0", frozenset({hashlib.sha256(b"fine").hexdigest()}))}  # fmt: skip
    (tmp_path / "alpha-1.0-py3-none-any.whl").write_bytes(b"good")
    (tmp_path / "Beta_Pkg-2.0-py3-none-any.whl").write_bytes(b"fine")
    assert gpu_wheels.verify(tmp_path, wanted) == []
    (tmp_path / "Beta_Pkg-2.0-py3-none-any.whl").write_bytes(b"tampered")
    (tmp_path / "gamma-3.0-py3-none-any.whl").write_bytes(b"")
    (tmp_path / "alpha-1.0-py3-none-any.whl").rename(tmp_path / "alpha-1.1-py3-none-any.whl")
    problems = "\n".join(gpu_wheels.verify(tmp_path, wanted))
    assert "Beta_Pkg-2.0-py3-none-any.whl: sha256" in problems
    assert "gamma-3.0-py3-none-any.whl: not in the set" in problems
    assert "alpha-1.1-py3-none-any.whl: the lock pins alpha==1.0" in problems
    with pytest.raises(SystemExit):
        gpu_wheels.main(["--with", "numpy", "list"])


# The start of both probes below: the packages named in argv[1] (JSON) made unimportable, the
# error naming the set (SET) that leaves them out.
BLOCK = """
import importlib, importlib.abc, json, sys
blocked = set(json.loads(sys.argv[1]))

class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if any(name == b or name.startswith(b + ".") for b in blocked):
            raise ImportError(f"{name} is left out of the SET")

sys.meta_path.insert(0, Block())
"""

# Imports quadjax makes at run time (module level and inside functions), with the packages that the
# script leaves out made unimportable; prints the distributions of every module loaded.
PROBE = (
    BLOCK.replace("SET", "GPU wheels")
    + """
import importlib.metadata as md, pkgutil, tempfile
import quadjax
for m in pkgutil.walk_packages(quadjax.__path__, "quadjax."):
    if not m.name.endswith("__main__"):
        importlib.import_module(m.name)
for name in ("brax.training.agents.ppo.train", "brax.training.agents.ppo.networks", "flax.linen",
             "tensorboardX", "tqdm", "matplotlib.pyplot", "scipy.stats", "sqlalchemy.engine",
             "imageio.v2", "imageio.v3", "mujoco.mjx"):
    importlib.import_module(name)
import optuna
optuna.storages.RDBStorage(f"sqlite:///{tempfile.mkdtemp()}/s.db")  # alembic sets up the schema
loaded = {getattr(m, "__file__", None) for m in list(sys.modules.values())}
used = set()
for dist in md.distributions():
    files = (str(dist.locate_file(f)) for f in dist.files or () if f.suffix in (".py", ".so"))
    if any(f in loaded for f in files):
        used.add(dist.metadata["Name"])
print(json.dumps(sorted(used)))
"""
)


def top_modules(dist_name: str) -> set[str]:
    """Dotted names of the packages and modules a distribution installs at its roots."""
    import importlib.metadata as md

    try:
        files = md.distribution(dist_name).files or ()
    except md.PackageNotFoundError:
        return set()
    mods = set()
    for f in files:
        parts = f.parts
        if parts[0].endswith((".dist-info", ".data")) or ".." in parts:
            continue
        if parts[-1] == "__init__.py":
            mods.add(".".join(parts[:-1]))
        elif f.suffix in (".py", ".so"):
            mods.add(".".join((*parts[:-1], parts[-1].split(".")[0])))
    return {m for m in mods if not any(m.startswith(o + ".") for o in mods)}


@pytest.mark.timeout(600)
def test_quadjax_imports_with_the_host_packages_plus_the_fetched_ones():
    blocked = sorted(set().union(*(top_modules(n) for n in gpu_wheels.UNUSED)))
    assert "flask" in blocked and "gcsfs" in blocked and "google.cloud.storage" in blocked
    assert "mujoco.studio" in blocked and "mujoco_studio_wasm" in blocked
    proc = subprocess.run([sys.executable, "-c", PROBE, json.dumps(blocked)], cwd=ROOT,
                          capture_output=True, text=True, timeout=560)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    used = {gpu_wheels.normalize(n) for n in json.loads(proc.stdout.splitlines()[-1])}
    available = gpu_wheels.read_host() | set(script_list()) | {"quadjax"}
    assert "mujoco-mjx" in used and "brax" in used and "alembic" in used
    assert used <= available, sorted(used - available)


def _record_hash(data: bytes) -> str:
    """A RECORD line's hash field (PEP 376: urlsafe base64 of the sha256, no padding)."""
    import base64

    return "sha256=" + base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=").decode()


def _fake_wheel(path: Path, files: dict[str, bytes]) -> None:
    """A minimal wheel: ``files`` plus a RECORD that lists each with its hash."""
    import zipfile

    name, version = path.name.split("-")[:2]
    dist = f"{name}-{version}.dist-info"
    wheel = b"Wheel-Version: 1.0\nRoot-Is-Purelib: true\nTag: py3-none-any\n"
    metadata = f"Metadata-Version: 2.1\nName: {name}\nVersion: {version}\n".encode()
    files = {**files, f"{dist}/WHEEL": wheel, f"{dist}/METADATA": metadata}
    record = [f"{name},{_record_hash(data)},{len(data)}" for name, data in files.items()]
    with zipfile.ZipFile(path, "w") as z:
        for name, data in files.items():
            z.writestr(name, data)
        z.writestr(f"{dist}/RECORD", "\n".join([*record, f"{dist}/RECORD,,"]) + "\n")


def test_lean_drops_the_sweep_and_mjx_test_data_and_the_wheel_still_installs(tmp_path):
    import zipfile

    src, out = tmp_path / "whl", tmp_path / "lean"
    src.mkdir()
    mjx = src / "mujoco_mjx-3.17.0-py3-none-any.whl"
    _fake_wheel(mjx, {"mujoco/mjx/__init__.py": b"X = 1\n",
                      "mujoco/mjx/test_data/body.stl": b"\0" * 1000})  # fmt: skip
    _fake_wheel(src / "optuna-5.1.0-py3-none-any.whl", {"optuna/__init__.py": b""})
    _fake_wheel(src / "brax-0.14.2-py3-none-any.whl", {"brax/__init__.py": b""})
    out.mkdir()
    (out / "stale-0.1-py3-none-any.whl").write_bytes(b"")
    report = gpu_wheels.lean(src, out)
    assert sorted(p.name for p in out.iterdir()) == [
        "brax-0.14.2-py3-none-any.whl", "mujoco_mjx-3.17.0-py3-none-any.whl"]  # fmt: skip
    assert (out / "brax-0.14.2-py3-none-any.whl").read_bytes() == (
        src / "brax-0.14.2-py3-none-any.whl").read_bytes()  # fmt: skip
    assert any("optuna" in line and "left out" in line for line in report)
    assert any("1 files under mujoco/mjx/test_data/ dropped" in line for line in report)
    with zipfile.ZipFile(out / mjx.name) as z:
        names = z.namelist()
        record = z.read("mujoco_mjx-3.17.0.dist-info/RECORD").decode()
    assert "mujoco/mjx/__init__.py" in names and not any("test_data" in n for n in names)
    assert "mujoco/mjx/__init__.py," in record and "test_data" not in record
    site = tmp_path / "site"
    proc = subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-index", "--no-deps",
                           "--no-compile", "--target", str(site), str(out / mjx.name)],
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert (site / "mujoco/mjx/__init__.py").read_text() == "X = 1\n"
    assert not (site / "mujoco/mjx/test_data").exists()
    # A set that does not verify against the lock is not made lean.
    assert gpu_wheels.main(["lean", str(src), str(tmp_path / "lean2")]) == 1


# What the GPU commands run (tools/gpu_run.sh, tools/gpu_paper.sh) with the lean set: every
# quadjax module outside quadjax.sweep, with the sweep's packages (and the unused ones) blocked.
LEAN_PROBE = (
    BLOCK.replace("SET", "lean GPU wheels")
    + """
import pkgutil
import quadjax
sweep = sys.argv[2] == "sweep"  # the sweep's modules alone, else all the others
names = [m.name for m in pkgutil.walk_packages(quadjax.__path__, "quadjax.")
         if m.name.startswith("quadjax.sweep") == sweep and not m.name.endswith("__main__")]
for name in names:
    importlib.import_module(name)
print(len(names))
"""
)


@pytest.mark.timeout(600)
def test_every_module_but_the_sweep_imports_without_the_sweep_wheels():
    left_out = set(gpu_wheels.UNUSED) | set(gpu_wheels.SWEEP)
    blocked = sorted(set().union(*(top_modules(n) for n in left_out)))
    assert "optuna" in blocked and "sqlalchemy" in blocked and "alembic" in blocked

    def probe(which: str) -> subprocess.CompletedProcess:
        argv = [sys.executable, "-c", LEAN_PROBE, json.dumps(blocked), which]
        return subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, timeout=560)

    proc = probe("others")
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert int(proc.stdout.split()[-1]) > 50  # the package's modules were walked
    proc = probe("sweep")  # ...and the sweep does need them: the block is real
    assert proc.returncode != 0 and "left out of the lean GPU wheels" in proc.stderr
