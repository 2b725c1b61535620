"""The package works when installed, not only from a checkout: a wheel carries the scenarios, the
FMU and Modelica sources and the paper's targets, and the commands find them there."""

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from biobot_cosim.fmi import build as fmu_build
from biobot_cosim.paths import CHECKOUT_DIR

DATA_FOLDERS = ("scenarios", "fmus", "modelica")


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """The package as a wheel unpacks it (into site-packages), without the checkout beside it."""
    out = tmp_path_factory.mktemp("wheel")
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", str(CHECKOUT_DIR), "-w", str(out)],
        check=True,
        capture_output=True,
    )
    wheel = next(out.glob("biobot_cosim-*.whl"))
    site = out / "site"
    with zipfile.ZipFile(wheel) as z:
        z.extractall(site)
        names = set(z.namelist())
    return site, names


def _tracked(folder: str) -> list[str]:
    files = subprocess.run(
        ["git", "ls-files", folder], cwd=CHECKOUT_DIR, capture_output=True, text=True, check=True
    ).stdout.split()
    return [f for f in files if not f.endswith((".gitignore",))]


@pytest.mark.slow  # long (a process, a cluster or a build of its own): the slow tier, which CI runs too
def test_the_wheel_carries_every_data_file(installed):
    _, names = installed
    for folder in DATA_FOLDERS:
        files = _tracked(folder)
        assert files, folder
        missing = [f for f in files if f"biobot_cosim/{f}" not in names]
        assert not missing, f"not in the wheel (add the folder to pyproject.toml): {missing}"
    assert "biobot_cosim/results/paper_targets.toml" in names
    assert "biobot_cosim/fmi/native/batch_exchange.c" in names


def _installed_command(site: Path, *args: str, build_dir: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(site), "BIOBOT_COSIM_BUILD_DIR": str(build_dir)}
    return subprocess.run(
        [sys.executable, "-m", "biobot_cosim", *args], cwd=site.parent, env=env, capture_output=True, text=True
    )


@pytest.mark.slow  # shares the module's expensive fixture with the slow tests above
def test_the_installed_package_finds_its_scenarios_and_fmus(installed, land_fmus):
    site, _ = installed
    code = (
        "import biobot_cosim.paths as p; print(p.SCENARIOS_DIR); print(p.FMU_SOURCES); print(p.running_from_checkout())"
    )
    env = {**os.environ, "PYTHONPATH": str(site)}
    lines = subprocess.run(
        [sys.executable, "-c", code], cwd=site.parent, env=env, capture_output=True, text=True, check=True
    ).stdout.split()
    assert lines == [str(site / "biobot_cosim" / "scenarios"), str(site / "biobot_cosim" / "fmus"), "False"]
    # the paper's scenarios, from the package, with the FMUs of this checkout's build
    vs = site / "biobot_cosim" / "scenarios" / "paper" / "VS.toml"
    result = _installed_command(site, "check", str(vs), build_dir=fmu_build.BUILD_DIR.parent)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "OK (VS" in result.stdout


@pytest.mark.slow  # long (a process, a cluster or a build of its own): the slow tier, which CI runs too
def test_the_installed_package_builds_its_fmus_from_package_data(installed, tmp_path):
    site, _ = installed
    result = _installed_command(site, "fmu", "build", build_dir=tmp_path)
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "fmus" / "fmi2" / "LandCardiomyocyte.fmu").exists()
    assert (tmp_path / "fmus" / "native").is_dir()


def _locked() -> dict[str, str]:
    """{normalised name: version} of every package the lock pins."""
    import re

    pins = {}
    for line in (CHECKOUT_DIR / ".ci" / "requirements.lock").read_text().splitlines():
        m = re.match(r"^([A-Za-z0-9_.\-]+)==([^\s;]+)", line)
        if m:
            pins[re.sub(r"[-_.]+", "-", m.group(1)).lower()] = m.group(2)
    return pins


def test_the_environment_is_the_lock(tmp_path):
    """What `make` installed is what .ci/requirements.lock pins, package by package (the figures in docs/
    were measured with these versions); the lock covers every dependency pyproject.toml names."""
    import re
    import tomllib
    from importlib import metadata

    pins = _locked()
    assert len(pins) > 50  # the whole tree: the dev extras and what they need
    wrong = {}
    for name, version in pins.items():
        try:
            have = metadata.version(name)
        except metadata.PackageNotFoundError:
            have = "not installed"
        if have != version:
            wrong[name] = (version, have)
    assert not wrong, f"installed versions differ from the lock (locked, installed): {wrong}; run make"
    project = tomllib.loads((CHECKOUT_DIR / "pyproject.toml").read_text())["project"]
    named = project["dependencies"] + project["optional-dependencies"]["dev"]
    for requirement in named:
        name = re.sub(r"[-_.]+", "-", re.split(r"[\[<>=!~ ;]", requirement, maxsplit=1)[0]).lower()
        assert name in pins, f"{requirement}: not in the lock (make lock)"


def test_the_cycle_contract_fails_on_a_circle(tmp_path):
    """The acyclic_siblings contract of pyproject.toml, applied to a package with one circle
    (a -> b -> a), is broken: `lint-imports` would fail CI on a circle in biobot_cosim."""
    import tomllib

    pkg = tmp_path / "circled"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from circled import b  # noqa\n")
    (pkg / "b.py").write_text("def f():\n    from circled import a  # noqa: a lazy import counts too\n")
    ours = tomllib.loads((CHECKOUT_DIR / "pyproject.toml").read_text())["tool"]["importlinter"]["contracts"]
    (cycle,) = [c for c in ours if c["type"] == "acyclic_siblings"]
    (tmp_path / ".importlinter").write_text(
        "[importlinter]\nroot_package = circled\n\n[importlinter:contract:cycles]\n"
        f"name = {cycle['name']}\ntype = acyclic_siblings\nancestors = circled\n"
    )
    lint = Path(sys.executable).parent / "lint-imports"
    env = {**os.environ, "PYTHONPATH": str(tmp_path)}
    done = subprocess.run([str(lint), "--no-cache"], cwd=tmp_path, capture_output=True, text=True, env=env)
    assert done.returncode == 1 and "BROKEN" in done.stdout and "circled" in done.stdout
