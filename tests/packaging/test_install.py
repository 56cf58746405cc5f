"""The wheel installs one package, ``delaycons``, and nothing a user's own folders could collide with.

The package is installed non-editable into a fresh virtual environment; the test then runs from a
folder holding its own ``analysis/`` package (as research repositories often do) and imports both.
"""
from __future__ import annotations

import importlib.metadata
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def _source_copy(dest: Path) -> Path:
    """The committed-looking source tree (no build leftovers, no venvs) copied to ``dest``."""
    ignore = shutil.ignore_patterns(".git", ".ci-venv", ".venv", "build", "*.egg-info", "__pycache__",
                                    ".pytest_cache", ".hypothesis", "docs", "tests", "benchmarks", "*.so")
    shutil.copytree(REPO, dest, ignore=ignore)
    return dest


def _setuptools_major() -> int:
    try:
        return int(importlib.metadata.version("setuptools").split(".")[0])
    except importlib.metadata.PackageNotFoundError:
        return 0


@pytest.fixture(scope="module")
def fresh_env(tmp_path_factory):
    root = tmp_path_factory.mktemp("install")
    src = _source_copy(root / "src")
    env = root / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(env)], check=True)
    python = env / "bin" / "python"
    # the new environment borrows this one's third-party packages through a .pth file; a .pth
    # inside a borrowed folder is not processed, so no editable finder of this environment leaks in
    purelib = Path(subprocess.check_output([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                                           text=True).strip())
    import numpy
    (purelib / "borrowed.pth").write_text(str(Path(numpy.__file__).resolve().parents[1]) + "\n")
    # build with this environment's setuptools when it is recent enough (the test extra asks for it)
    isolation = ["--no-build-isolation"] if _setuptools_major() >= 77 else []
    subprocess.run([sys.executable, "-m", "pip", "--python", str(python), "install", "-q", "--no-deps",
                    *isolation, str(src)], check=True, env={**os.environ, "PIP_DISABLE_PIP_VERSION_CHECK": "1"})
    return python, purelib


def test_only_delaycons_is_installed_at_top_level(fresh_env):
    _, purelib = fresh_env
    names = {p.name for p in purelib.iterdir() if not p.name.endswith((".dist-info", ".pth"))}
    assert "delaycons" in names
    assert not names & {"analysis", "simulation", "reports"}, names


def test_user_analysis_folder_does_not_shadow_the_package(fresh_env, tmp_path):
    python, _ = fresh_env
    work = tmp_path / "research"
    (work / "analysis").mkdir(parents=True)
    (work / "analysis" / "__init__.py").write_text("MINE = 'the user package'\n")
    (work / "reports").mkdir()
    (work / "reports" / "__init__.py").write_text("MINE = 'also the user package'\n")
    script = textwrap.dedent("""
        import analysis, reports
        import delaycons
        import importlib, pkgutil
        import delaycons.analysis, delaycons.reports.load
        from delaycons.analysis import Network
        installed = []
        for pkg in ("delaycons.analysis", "delaycons.simulation", "delaycons.reports"):
            installed.append(pkg)
            for info in pkgutil.walk_packages(importlib.import_module(pkg).__path__, pkg + "."):
                importlib.import_module(info.name)
                installed.append(info.name)
        assert analysis.MINE == 'the user package' and reports.MINE == 'also the user package'
        assert 'site-packages' in delaycons.analysis.__file__, delaycons.analysis.__file__
        net = Network.from_edges(2, [(1, 2, 1.0, 1.0, 0.5), (2, 1, 1.0, 1.0, 0.5)])
        print(delaycons.__version__, net.n, delaycons.reports.load.builtin_path('paper-leader').is_file())
        print(" ".join(installed))
    """)
    out = subprocess.run([str(python), "-c", script], cwd=work, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    first, second = out.stdout.splitlines()
    version, n, builtin = first.split()
    assert n == "2" and builtin == "True"
    # every module of the source tree is in the wheel (a subpackage missing from the packages
    # list shows only here)
    source = set()
    for folder in ("analysis", "simulation", "reports"):
        for path in (REPO / folder).rglob("*.py"):
            rel = path.relative_to(REPO).with_suffix("")
            parts = list(rel.parts[:-1]) if rel.name == "__init__" else list(rel.parts)
            source.add(".".join(["delaycons"] + parts))
    assert source <= set(second.split()), source - set(second.split())
    cli = subprocess.run([str(python), "-m", "delaycons", "--version"], cwd=work, capture_output=True, text=True)
    assert cli.returncode == 0 and cli.stdout.strip() == f"delaycons {version}"


def test_the_install_compiles_the_kernels_where_a_compiler_is_at_hand(fresh_env, tmp_path):
    from _compiled import skip_without_compiler

    skip_without_compiler()
    python, _ = fresh_env
    script = ("from delaycons import native, _native; from delaycons.simulation import native as arms; "
              "print(native.built(), arms.built(), 'site-packages' in _native.__file__)")
    out = subprocess.run([str(python), "-c", script], cwd=tmp_path, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["True", "True", "True"]
