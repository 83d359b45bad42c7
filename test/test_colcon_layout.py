"""The ROS layout check: what `ros2 run glider_adcp_nav <exe>` needs on a vehicle.

`colcon build` (colcon from PyPI) of the package in a temporary workspace must install
every executable at install/glider_adcp_nav/lib/glider_adcp_nav/<exe>, the ament index
marker and package.xml, and the config files; each node executable must start with its
default parameters and exit 0 on SIGINT.
"""

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import REPO_ROOT

NODES = ("estimator_node", "postdive_node", "replay_node", "recorder_node", "onboard_node")
EXECUTABLES = NODES + ("glider-adcp-nav",)


def _source_files():
    """Files a clean clone would have: tracked plus untracked-but-not-ignored."""
    try:
        out = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard"],
                             cwd=REPO_ROOT, capture_output=True, text=True, check=True)
        return [p for p in out.stdout.splitlines() if (REPO_ROOT / p).is_file()]
    except (OSError, subprocess.CalledProcessError):
        skip = {".venv", ".git", "build", "install", "log"}
        return [str(p.relative_to(REPO_ROOT)) for p in REPO_ROOT.rglob("*")
                if p.is_file() and not skip & set(p.relative_to(REPO_ROOT).parts)]


@pytest.fixture(scope="module")
def colcon_install(tmp_path_factory):
    ws = tmp_path_factory.mktemp("colcon_ws")
    src = ws / "src" / "glider_adcp_nav"
    for rel in _source_files():
        if rel.startswith("bags/"):
            continue  # data, not needed to build
        dst = src / rel
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(REPO_ROOT / rel, dst)
    colcon = Path(sys.executable).parent / "colcon"
    res = subprocess.run([str(colcon), "build", "--base-paths", "src"], cwd=ws,
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, f"colcon build failed:\n{res.stdout}\n{res.stderr}"
    return ws / "install"


@pytest.mark.slow
def test_colcon_installs_every_executable_and_the_ament_marker(colcon_install):
    prefix = colcon_install / "glider_adcp_nav"
    for exe in EXECUTABLES:
        path = prefix / "lib" / "glider_adcp_nav" / exe
        assert path.is_file() and os.access(path, os.X_OK), f"missing executable {path}"
    assert (prefix / "share/ament_index/resource_index/packages/glider_adcp_nav").is_file()
    assert (prefix / "share/glider_adcp_nav/package.xml").is_file()
    configs = sorted(p.name for p in (prefix / "share/glider_adcp_nav/config").glob("*.yaml"))
    assert configs == sorted(p.name for p in (REPO_ROOT / "config").glob("*.yaml"))
    site = list(prefix.glob("lib/python3*/site-packages"))
    assert site and (site[0] / "glider_adcp_nav").is_dir() and (site[0] / "msg_adapters").is_dir()


@pytest.mark.slow
def test_each_node_executable_starts_and_exits_zero_on_sigint(colcon_install, tmp_path):
    prefix = colcon_install / "glider_adcp_nav"
    site = next(prefix.glob("lib/python3*/site-packages"))
    env = dict(os.environ)
    # What sourcing install/setup.bash provides on a vehicle.
    env["PYTHONPATH"] = os.pathsep.join([str(site), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    env["AMENT_PREFIX_PATH"] = str(prefix)
    env["ROS_LOG_DIR"] = str(tmp_path / "roslog")
    env["ROS_DOMAIN_ID"] = str(int(time.time() * 1000) % 100 + 1)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    procs, logs = {}, {}
    for exe in NODES:
        logs[exe] = tmp_path / f"{exe}.log"
        with open(logs[exe], "w") as out:
            procs[exe] = subprocess.Popen([str(prefix / "lib/glider_adcp_nav" / exe)], env=env,
                                          stdout=out, stderr=subprocess.STDOUT, text=True)
    try:
        # Each node logs "ready" once built and about to spin (rclpy imports take 1-2 s
        # on a quiet machine, much longer on a loaded one); a node that crashes at
        # start-up has exited instead.
        deadline = time.monotonic() + 90.0
        waiting = set(NODES)
        while waiting and time.monotonic() < deadline:
            for exe in list(waiting):
                assert procs[exe].poll() is None, \
                    f"{exe} exited early ({procs[exe].returncode}):\n{logs[exe].read_text()}"
                if "ready" in logs[exe].read_text():
                    waiting.discard(exe)
            time.sleep(0.2)
        assert not waiting, {exe: logs[exe].read_text() for exe in waiting}
        for p in procs.values():
            p.send_signal(signal.SIGINT)
        for exe, p in procs.items():
            p.wait(timeout=20)
            assert p.returncode == 0, \
                f"{exe} exited {p.returncode} on SIGINT:\n{logs[exe].read_text()}"
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
                p.wait()


def test_cli_runs_from_the_install(colcon_install):
    prefix = colcon_install / "glider_adcp_nav"
    site = next(prefix.glob("lib/python3*/site-packages"))
    env = dict(os.environ, PYTHONPATH=str(site))
    res = subprocess.run([str(prefix / "lib/glider_adcp_nav/glider-adcp-nav"), "--help"],
                         env=env, capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    assert "glider-adcp-nav" in res.stdout
