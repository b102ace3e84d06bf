"""The installed package is self-contained: the wheel carries the robot models (the top-level
``models/`` folder, mapped into the package as ``hsmm_drake.models.data``), and a WAM
station builds and runs from a folder outside the repository, in a fresh virtual environment
whose hsmm_drake is the wheel's (not the editable install of the repository)."""

import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

SCRIPT = textwrap.dedent("""
    import sys
    from pathlib import Path
    import numpy as np
    import hsmm_drake
    from hsmm_drake.models import models_dir
    from hsmm_drake.scenes.station import WamScenario, make_wam_station
    from pydrake.systems.analysis import Simulator

    here = Path(hsmm_drake.__file__).resolve()
    assert Path(sys.prefix).resolve() in here.parents, f"not the wheel's hsmm_drake: {here}"
    assert here.parent in models_dir().resolve().parents, models_dir()      # inside the installed package
    station = make_wam_station(WamScenario())
    context = station.CreateDefaultContext()
    station.GetInputPort("velocity_command").FixValue(context, np.zeros(3))
    simulator = Simulator(station, context)
    simulator.AdvanceTo(0.2)
    tip = station.GetOutputPort("wam.tip_position").Eval(simulator.get_context())
    print("tip", np.round(tip, 3), "from", here)
""")


PANDA_SCRIPT = textwrap.dedent("""
    import sys
    from pathlib import Path
    import numpy as np
    import hsmm_drake
    from hsmm_drake.scenes.station import WamScenario, controller_of, make_wam_station
    from pydrake.systems.analysis import Simulator

    here = Path(hsmm_drake.__file__).resolve()
    assert Path(sys.prefix).resolve() in here.parents, f"not the wheel's hsmm_drake: {here}"
    station = make_wam_station(WamScenario(robot="panda"))
    context = station.CreateDefaultContext()
    station.GetInputPort("velocity_command").FixValue(context, np.zeros(3))
    simulator = Simulator(station, context)
    simulator.AdvanceTo(0.2)
    arm = controller_of(station).plant
    tip = station.GetOutputPort("wam.tip_position").Eval(simulator.get_context())
    print("panda", arm.num_actuators(), "actuators, effort", arm.GetEffortUpperLimits().tolist(),
          "tip", np.round(tip, 3))
""")


def outer_package_dirs() -> list[str]:
    """The folders this interpreter imports packages from, for the inner environment to see too.

    ``venv --system-site-packages`` made from a virtual environment's interpreter sees the *base*
    interpreter's site-packages, not this environment's (where pydrake may be); PYTHONPATH, which
    the subprocesses drop, may hold others. So every folder on sys.path except the ones holding an
    hsmm_drake (the repository or a worktree: the inner environment must import the wheel's) is
    handed over; the ones the inner interpreter already has are skipped by ``site.addsitedir``.
    """
    dirs = []
    for entry in sys.path:
        path = Path(entry or ".").resolve()
        if entry and path.is_dir() and not (path / "hsmm_drake").exists() and str(path) not in dirs:
            dirs.append(str(path))
    return dirs


def see_outer_packages(venv: Path, env: dict) -> None:
    """A .pth file in the inner environment that adds :func:`outer_package_dirs` after its own
    site-packages (so the wheel's hsmm_drake comes first; their own .pth files are processed)."""
    python = venv / "bin" / "python"
    purelib = subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                             capture_output=True, text=True, check=True, env=env).stdout.strip()
    lines = [f"import site; site.addsitedir({d!r})" for d in outer_package_dirs()]
    (Path(purelib) / "_hsmm_drake_test_outer_packages.pth").write_text("\n".join(lines) + "\n")


def test_the_inner_environment_sees_the_outer_packages(tmp_path):
    """However this interpreter was set up (system, virtual environment, PYTHONPATH), the inner
    environment imports pydrake and numpy from where this one does, and hsmm_drake from itself."""
    venv = tmp_path / "venv"
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    subprocess.run([sys.executable, "-m", "venv", "--system-site-packages", str(venv)], check=True, env=env)
    see_outer_packages(venv, env)
    import numpy
    import pydrake

    probe = "import numpy, pydrake; print(numpy.__file__); print(pydrake.__file__)"
    done = subprocess.run([str(venv / "bin" / "python"), "-c", probe], capture_output=True, text=True, env=env,
                          cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-2000:]
    seen = [str(Path(p).resolve()) for p in done.stdout.split()]
    assert seen == [str(Path(numpy.__file__).resolve()), str(Path(pydrake.__file__).resolve())], done.stdout


def test_wheel_installs_and_runs_a_wam_scene_outside_the_repository(tmp_path):
    source = tmp_path / "source"                     # build from a copy: no build/ left in the repository
    for folder in ("hsmm_drake", "models"):       # models/ is mapped into the package (setup.py)
        shutil.copytree(ROOT / folder, source / folder, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    for name in ("pyproject.toml", "setup.py", "README.md", "LICENSE"):
        shutil.copy(ROOT / name, source / name)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    env["PIP_DISABLE_PIP_VERSION_CHECK"] = "1"
    wheels = tmp_path / "wheels"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--no-index",
                    "-q", "-w", str(wheels), str(source)], check=True, env=env, cwd=tmp_path)
    (wheel,) = wheels.glob("hsmm_drake-*.whl")
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--system-site-packages", str(venv)], check=True, env=env)
    see_outer_packages(venv, env)
    python = venv / "bin" / "python"
    subprocess.run([str(python), "-m", "pip", "install", "--no-deps", "--force-reinstall", "--no-index", "-q",
                    str(wheel)], check=True, env=env, cwd=tmp_path)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    done = subprocess.run([str(python), "-c", SCRIPT], capture_output=True, text=True, env=env, cwd=elsewhere)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "tip [0.124 0.    1.20" in done.stdout and str(venv) in done.stdout, done.stdout
    cli = subprocess.run([str(venv / "bin" / "hsmm-drake"), "--help"], capture_output=True, text=True, env=env,
                         cwd=elsewhere)
    assert cli.returncode == 0 and "s-shape" in cli.stdout, cli.stderr

    # The robots extra: declared in the wheel, and with it installed (pip resolves it offline from
    # what the environment has) a Panda station builds from the other folder.
    import zipfile

    with zipfile.ZipFile(wheel) as archive:
        metadata = next(archive.read(n).decode() for n in archive.namelist() if n.endswith(".dist-info/METADATA"))
    assert "Provides-Extra: robots" in metadata
    assert any(line.startswith("Requires-Dist: example-robot-data") and "extra == \"robots\"" in line
               for line in metadata.splitlines()), metadata
    from hsmm_drake.station.arms import example_robot_data_dir

    if example_robot_data_dir() is None:
        return                    # the extra cannot be installed offline here
    subprocess.run([str(python), "-m", "pip", "install", "--no-index", "-q", f"hsmm_drake[robots] @ {wheel.as_uri()}"],
                   check=True, env=env, cwd=tmp_path)
    done = subprocess.run([str(python), "-c", PANDA_SCRIPT], capture_output=True, text=True,
                          env=env | {"HSMM_DRAKE_CACHE": str(tmp_path / "cache")}, cwd=elsewhere)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "panda 7 actuators, effort [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]" in done.stdout, done.stdout

def test_models_are_found_in_a_bare_checkout_and_at_the_top_level():
    """The design's layout: the models at the top level; a checkout used through PYTHONPATH (no
    install) finds them there, and the package folder holds only the code that finds them."""
    from hsmm_drake import models

    assert (ROOT / "models" / "package.xml").is_file()
    assert not (ROOT / "hsmm_drake" / "models" / "package.xml").exists()
    assert (models.models_dir() / "package.xml").read_bytes() == (ROOT / "models" / "package.xml").read_bytes()
