"""Provenance records: package versions and the dependency lock's hash."""

import hashlib
import importlib.metadata
import sys

import pytest

from quadjax import provenance


def test_versions_name_every_package_that_decides_the_numbers():
    found = provenance.versions()
    assert set(found) == {"python", *provenance.PACKAGES}
    assert found["jax"] == importlib.metadata.version("jax")
    assert found["orbax-checkpoint"] == importlib.metadata.version("orbax-checkpoint")


def test_lock_hash_is_the_sha256_of_the_lock_for_this_python(tmp_path):
    (tmp_path / "locks").mkdir()
    (tmp_path / "locks" / "cpu-py311.txt").write_text("jax==0.10.2 \\\n    --hash=sha256:00\n")
    want = hashlib.sha256((tmp_path / "locks" / "cpu-py311.txt").read_bytes()).hexdigest()
    assert provenance.lock_hash(tmp_path, (3, 11)) == want
    assert provenance.lock_hash(tmp_path, (3, 12)) is None  # no gpu lock in tmp_path
    assert provenance.lock_hash(tmp_path, (3, 13)) is None  # no lock for that python
    assert provenance.lock_pins(tmp_path / "locks" / "cpu-py311.txt") == {"jax": "0.10.2"}


def test_record_names_the_lock_and_the_packages_that_differ_from_it(tmp_path, monkeypatch):
    minor = sys.version_info[:2]
    if minor not in provenance.LOCKS:
        pytest.skip(f"no lock for Python {minor}")
    lock = tmp_path / provenance.LOCKS[minor]
    lock.parent.mkdir()
    jax_version = importlib.metadata.version("jax")
    lock.write_text(f"jax=={jax_version} \\\n    --hash=sha256:00\nflax==0.0.1 \\\n")
    record = provenance.record(tmp_path)
    assert record["lock"]["file"] == provenance.LOCKS[minor]
    assert record["lock"]["sha256"] == hashlib.sha256(lock.read_bytes()).hexdigest()
    assert record["lock"]["differs_from_lock"] == ["flax"]
    assert provenance.record(tmp_path / "elsewhere")["lock"] is None
