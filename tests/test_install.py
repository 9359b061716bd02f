"""The non-editable install: the wheel carries the package with its experiments/ and mjcf/, and runs from
another folder with nothing of the checkout on the path."""

import json
import re
import subprocess
import sys
import zipfile

import pytest
from paths import EXPERIMENTS, MJCF, ROOT

pytestmark = pytest.mark.slow

MARK = "packaged-copy-marker"


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    """The wheel built from this checkout (`pip wheel --no-deps .`), unpacked into a folder: the files
    `pip install .` would put in site-packages."""
    build = tmp_path_factory.mktemp("wheel")
    proc = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet", "-w", str(build), str(ROOT)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    (wheel,) = build.glob("nlmpc_mj-*.whl")
    site = tmp_path_factory.mktemp("site")
    with zipfile.ZipFile(wheel) as archive:
        archive.extractall(site)
    return site


def python(site, cwd, *args):
    """``python *args`` in ``cwd`` with only the unpacked wheel added to the path (PYTHONPATH comes before
    site-packages, where the editable install's path hook is)."""
    import os

    env = {**os.environ, "PYTHONPATH": str(site)}
    return subprocess.run([sys.executable, *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=300)


def test_the_wheel_ships_every_experiment_and_the_mjcf(site):
    packaged = site / "nlmpc_mj"
    shipped = {p.relative_to(packaged / "experiments") for p in (packaged / "experiments").rglob("*.toml")}
    assert shipped == {p.relative_to(EXPERIMENTS) for p in EXPERIMENTS.rglob("*.toml")} and len(shipped) >= 19
    for name in ("scene.xml", "diffdrive.xml"):
        assert (packaged / "mjcf" / name).read_bytes() == (MJCF / name).read_bytes()
    assert (packaged / "constraints.txt").read_bytes() == (ROOT / "constraints.txt").read_bytes()  # the lock


def test_ci_runs_the_readmes_test_command_against_the_lock():
    """The README's first lines are the install-and-run and install-and-test commands; CI runs the second as
    written, and both install the lock."""
    block = re.search(r"```bash\n(.*?)```", (ROOT / "README.md").read_text(encoding="utf-8"), re.S)[1]
    run, test = (line.split("  #")[0].strip() for line in block.strip().splitlines()[:2])
    assert run.startswith("pip install -c constraints.txt ") and run.endswith("&& nlmpc-mj run")
    assert test.startswith("pip install -c constraints.txt ") and test.endswith("&& pytest")
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    assert f"\n  {test}\n" in ci


def test_the_installed_package_lists_and_runs_its_own_experiments_from_another_folder(site, tmp_path):
    """The packaged copies are marked (a description, a shorter duration): `list` and `run` must show the marks,
    so they read the installed files and not the checkout's."""
    packaged = site / "nlmpc_mj"
    fig07 = packaged / "experiments" / "mujoco" / "fig07_exponential.toml"
    text = fig07.read_text()
    assert "duration = 10.0" in text
    fig07.write_text(
        text.replace("duration = 10.0", "duration = 0.6").replace('description = "', f'description = "{MARK} ')
    )
    where = python(
        site,
        tmp_path,
        "-c",
        "import nlmpc_mj, nlmpc_mj.robot as r; from nlmpc_mj.config.experiments import experiments_root as e; "
        "print(nlmpc_mj.__file__); print(e()); print(r.SCENE)",
    )
    assert where.returncode == 0, where.stderr
    assert where.stdout.split() == [
        str(packaged / "__init__.py"),
        str(packaged / "experiments"),
        str(packaged / "mjcf" / "scene.xml"),
    ]
    listed = python(site, tmp_path, "-m", "nlmpc_mj.cli", "list")
    assert listed.returncode == 0, listed.stderr
    experiments, sweeps = listed.stdout.split("\nSweep files")
    lines = {line.split()[0]: line for line in [*experiments.splitlines(), *sweeps.splitlines()[1:]] if line}
    assert MARK in lines["mujoco/fig07_exponential"] and len(lines) == len(list(EXPERIMENTS.rglob("*.toml")))
    run = python(site, tmp_path, "-m", "nlmpc_mj.cli", "run", "mujoco/fig07_exponential", "--out", "out", "--no-rrd")
    assert run.returncode == 0, run.stderr
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert metrics["steps"] == 3 and metrics["status"] == "completed"  # 0.6 s at 0.2 s: the packaged file's
    assert metrics["config"]["plant"]["type"] == "mujoco" and metrics["physics_warnings"] == {}
    assert (tmp_path / "out" / "figure.png").read_bytes()[:4] == b"\x89PNG"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # nothing else written in the working folder


def readme_python_examples():
    """Every ```python block of the README, in order."""
    return re.findall(r"^```python\n(.*?)^```", (ROOT / "README.md").read_text(encoding="utf-8"), re.M | re.S)


def test_the_readmes_python_examples_run_from_another_folder_against_the_installed_package(site, tmp_path):
    """What a new user does after `pip install .`: copy the README's Python into a script and run it, anywhere."""
    examples = readme_python_examples()
    assert examples, "the README has a Python example"
    for i, code in enumerate(examples):
        script = tmp_path / f"readme_example_{i}.py"
        # The example runs as written, after a check that it is the packaged copy that it imports.
        check = f"import nlmpc_mj\nassert nlmpc_mj.__file__ == {str(site / 'nlmpc_mj' / '__init__.py')!r}\n"
        script.write_text(check + code, encoding="utf-8")
        proc = python(site, tmp_path, str(script))
        assert proc.returncode == 0, f"README example {i}:\n{code}\n{proc.stderr}"
        assert "Traceback" not in proc.stderr and "warning" not in proc.stderr.lower(), proc.stderr
        printed = proc.stdout.splitlines()
        assert len(printed) == len(re.findall(r"^print\(", code, re.M)), proc.stdout  # a line per print
        if 'metrics["status"]' in code:  # the run's status and its integrated error
            status, error = printed[0].split()
            assert status == "completed" and 0.0 < float(error) < 10.0, proc.stdout
        if ".shape" in code:  # numpy shapes, as the comments say
            assert all(re.fullmatch(r"\(\d+(, \d+)*\)", line) for line in printed if line.startswith("(")), printed
    leftovers = {p.name for p in tmp_path.iterdir()} - {f"readme_example_{i}.py" for i in range(len(examples))}
    assert leftovers <= {"runs"} and not (tmp_path / "MUJOCO_LOG.TXT").exists()
