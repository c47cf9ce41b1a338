"""Fixtures of the deployment tests: the aarch64 bundle (built by scripts/build-aarch64, which
scripts/test runs before pytest), a staged install of it into a temporary DESTDIR, the process
graph from `remora graph --json`, and a parser of systemd unit files.

No test here skips itself: without the bundle they fail and say which command builds it."""

import json
import os
import re
import shutil
import subprocess
import tarfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DEPLOY = ROOT / "deploy"
UNITS = DEPLOY / "systemd"


def workspace_version() -> str:
    text = (ROOT / "Cargo.toml").read_text()
    m = re.search(r'\[workspace\.package\][^\[]*?\nversion\s*=\s*"([^"]+)"', text)
    assert m, "no [workspace.package] version in Cargo.toml"
    return m.group(1)


VERSION = workspace_version()
BUNDLE = ROOT / "dist" / f"remora-{VERSION}-aarch64.tar.gz"


def parse_unit(path: Path) -> dict:
    """A unit file as {section: {key: [values in order]}} (keys repeat in systemd units)."""
    sections: dict = {}
    current = None
    for raw in path.read_text().splitlines():
        line = raw.strip()
        if not line or line.startswith(("#", ";")):
            continue
        if line.startswith("[") and line.endswith("]"):
            current = sections.setdefault(line[1:-1], {})
            continue
        key, _, value = line.partition("=")
        assert current is not None, f"{path}: {raw!r} outside a section"
        current.setdefault(key.strip(), []).append(value.strip())
    return sections


def words(unit: dict, section: str, key: str) -> list:
    """Every space-separated word of every occurrence of key."""
    return [w for v in unit.get(section, {}).get(key, []) for w in v.split()]


def one(unit: dict, section: str, key: str):
    values = unit.get(section, {}).get(key, [])
    return values[-1] if values else None


@pytest.fixture(scope="session")
def graph() -> dict:
    remora = ROOT / "target" / "release" / "remora"
    assert remora.exists(), f"{remora} missing: run scripts/bootstrap"
    out = subprocess.run([remora, "graph", "--json"], check=True, capture_output=True, text=True)
    return json.loads(out.stdout)


@pytest.fixture(scope="session")
def bundle(tmp_path_factory) -> Path:
    """The unpacked aarch64 bundle."""
    assert BUNDLE.exists(), f"{BUNDLE} missing: run scripts/build-aarch64 (scripts/test does)"
    dest = tmp_path_factory.mktemp("bundle")
    with tarfile.open(BUNDLE) as tar:
        tar.extractall(dest, filter="tar")
    (path,) = dest.iterdir()
    return path


def run_install(bundle: Path, destdir: Path, *args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, DESTDIR=str(destdir))
    proc = subprocess.run([bundle / "install.sh", *args], env=env, capture_output=True, text=True)
    assert proc.returncode == 0, f"install.sh {' '.join(args)} failed:\n{proc.stdout}\n{proc.stderr}"
    return proc


@pytest.fixture(scope="session")
def installed(bundle, tmp_path_factory) -> Path:
    """The bundle installed into a temporary DESTDIR, with the real-time drop-ins."""
    destdir = tmp_path_factory.mktemp("destdir")
    run_install(bundle, destdir, "--realtime")
    return destdir


def verify_root(destdir: Path, tmp_path_factory) -> Path:
    """A copy of the installed tree completed with what the board provides and a DESTDIR does
    not hold: systemd's own units (sysinit.target, ...) and /usr/bin/python3 (the venv's
    interpreter). `systemd-analyze verify --root=` then resolves every unit against the tree."""
    root = tmp_path_factory.mktemp("verify-root")
    shutil.copytree(destdir, root, dirs_exist_ok=True, symlinks=True)
    shutil.copytree("/usr/lib/systemd/system", root / "usr/lib/systemd/system", symlinks=True,
                    dirs_exist_ok=True)
    py = root / "usr/bin/python3"
    py.parent.mkdir(parents=True, exist_ok=True)
    py.write_text("#!/bin/sh\n")
    py.chmod(0o755)
    return root
