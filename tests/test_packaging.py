"""A built wheel: it carries the shipped presets and one version, and works without the source.

The wheel is built from a copy of the source tree as ``pip install .`` builds it (``pip
wheel``, in build isolation: setuptools comes from the package index, as for a user),
installed with ``pip install --target`` into a temporary folder, and used from another
folder so that nothing of the source tree can be imported.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    tomllib = None

ROOT = Path(__file__).resolve().parent.parent


def _pyproject_version() -> str:
    text = (ROOT / "pyproject.toml").read_text(encoding="utf-8")
    if tomllib is not None:
        return tomllib.loads(text)["project"]["version"]
    line = next(ln for ln in text.splitlines() if ln.startswith("version"))
    return line.split("=", 1)[1].strip().strip('"')


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """(wheel file, folder the wheel was installed into)."""
    base = tmp_path_factory.mktemp("wheel")
    src = base / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, src / name)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info")
    for name in ("pepper_mpc", "app", "configs"):
        shutil.copytree(ROOT / name, src / name, symlinks=True, ignore=ignore)
    dist = base / "dist"
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q"] + ["-w", str(dist), str(src)],
        check=True,
        capture_output=True,
        timeout=300,
    )
    (wheel,) = dist.glob("pepper_mpc-*.whl")
    target = base / "site"
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(target)]
        + [str(wheel)],
        check=True,
        capture_output=True,
        timeout=300,
    )
    return wheel, target


def _run(target: Path, cwd: Path, *args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(target))
    return subprocess.run(
        [sys.executable, *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=300
    )


def test_wheel_carries_every_shipped_preset(installed: tuple[Path, Path]) -> None:
    wheel, _ = installed
    with zipfile.ZipFile(wheel) as archive:
        names = set(archive.namelist())
        for preset in sorted((ROOT / "configs").glob("*.yaml")):
            member = f"pepper_mpc/configs/{preset.name}"
            assert member in names, sorted(names)
            assert archive.read(member) == preset.read_bytes()


def test_installed_package_lists_and_runs_presets_without_the_source(
    installed: tuple[Path, Path], tmp_path: Path
) -> None:
    _, target = installed
    where = _run(target, tmp_path, "-c", "import pepper_mpc; print(pepper_mpc.__file__)")
    assert where.stdout.strip().startswith(str(target)), where.stdout + where.stderr
    listed = _run(target, tmp_path, "-m", "pepper_mpc.cli", "presets")
    assert listed.returncode == 0, listed.stderr
    for preset in (ROOT / "configs").glob("*.yaml"):
        assert preset.stem in listed.stdout
    out = tmp_path / "run.csv"
    ran = _run(
        target,
        tmp_path,
        "-m",
        "pepper_mpc.cli",
        "run",
        "--preset",
        "paper_set1",
        "--scenario",
        "sharp_turn",
        "--duration",
        "0.5",
        "--out",
        str(out),
        "--json",
    )
    assert ran.returncode == 0, ran.stderr
    assert f'"version": "{_pyproject_version()}"' in ran.stdout
    assert out.read_text().startswith("t,ref_x,")


def test_one_version_from_the_package_metadata(installed: tuple[Path, Path], tmp_path) -> None:
    _, target = installed
    shown = _run(target, tmp_path, "-m", "pepper_mpc.cli", "--version")
    assert shown.returncode == 0, shown.stderr
    assert shown.stdout.strip() == f"pepper-mpc {_pyproject_version()}"
