"""The package builds with colcon as an ament_python package, and what it installs runs."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
COLCON = Path(sys.executable).with_name("colcon")
SKIP_DIRS = {".venv", ".git", "build", "install", "log", ".pytest_cache", ".hypothesis", "out", "__pycache__"}


def _copy_source(dst: Path) -> None:
    def ignore(_dir, names):
        return [n for n in names if n in SKIP_DIRS or n.endswith(".egg-info")]
    shutil.copytree(REPO, dst, ignore=ignore)


@pytest.fixture(scope="module")
def colcon_ws(tmp_path_factory) -> Path:
    ws = tmp_path_factory.mktemp("colcon_ws")
    _copy_source(ws / "src" / "hop_monitor")
    out = subprocess.run([str(COLCON), "build", "--base-paths", "src", "--event-handlers", "console_direct-"],
                         cwd=ws, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stdout + out.stderr
    return ws


def _env(ws: Path) -> dict[str, str]:
    env = dict(os.environ)
    site = ws / "install" / "hop_monitor" / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}" / "site-packages"
    env["PYTHONPATH"] = str(site)
    return env


def test_colcon_installs_entry_points_config_and_index(colcon_ws):
    inst = colcon_ws / "install" / "hop_monitor"
    for rel in ("lib/hop_monitor/hop_monitor_node", "lib/hop_monitor/hop-monitor"):
        assert os.access(inst / rel, os.X_OK), rel
    assert (inst / "share/hop_monitor/config/reference_truck.yaml").is_file()
    assert (inst / "share/hop_monitor/package.xml").is_file()
    assert (inst / "share/ament_index/resource_index/packages/hop_monitor").is_file()
    assert (inst / f"lib/python{sys.version_info.major}.{sys.version_info.minor}/site-packages/hop_monitor/model/stability.py").is_file()


def test_installed_cli_runs_from_the_install_space(colcon_ws, tmp_path):
    exe = colcon_ws / "install/hop_monitor/lib/hop_monitor/hop-monitor"
    out = subprocess.run([str(exe), "point", "--speed-kmh", "40", "--grade-percent", "-10", "--payload-t", "227",
                          "--json"], cwd=tmp_path, env=_env(colcon_ws), capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout)["verdict"] in {"STABLE", "POTENTIALLY_UNSTABLE", "UNSTABLE"}
    where = subprocess.run([sys.executable, "-c", "import hop_monitor.model.params as p; print(p.__file__); "
                            "print(p.default_config_path())"], cwd=tmp_path, env=_env(colcon_ws),
                           capture_output=True, text=True, timeout=60)
    module, config = where.stdout.split()
    assert module.startswith(str(colcon_ws / "install")), "imported the source tree, not the install"
    assert config == str(colcon_ws / "install/hop_monitor/share/hop_monitor/config/reference_truck.yaml")


def test_package_xml_is_format_3_ament_python():
    from catkin_pkg.package import parse_package
    pkg = parse_package(str(REPO / "package.xml"))
    assert pkg.package_format == 3 and pkg.name == "hop_monitor"
    assert pkg.get_build_type() == "ament_python"
    deps = {d.name for d in pkg.exec_depends}
    assert {"rclpy", "std_msgs", "diagnostic_msgs", "nav_msgs", "geometry_msgs", "python3-numpy",
            "python3-scipy"} <= deps


def test_installed_node_executable_runs(colcon_ws, tmp_path):
    exe = colcon_ws / "install/hop_monitor/lib/hop_monitor/hop_monitor_node"
    out = subprocess.run([str(exe), "--help"], cwd=tmp_path, env=_env(colcon_ws), capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert "usage: hop_monitor_node" in out.stdout and "truck.mass_empty_kg" in out.stdout
    bad = subprocess.run([str(exe), "--ros-args", "-p", "monitor.zeta_sm:=0.9"], cwd=tmp_path, env=_env(colcon_ws),
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "monitor.zeta_sm" in bad.stderr


def test_runs_on_ros2_jazzy_wheels():
    """The product is a Jazzy package: rclpy 7.1.x with rmw_fastrtps_cpp 8.4.x, common_interfaces 5.3.x,
    and no Kilted-era package pinned."""
    from importlib.metadata import version

    import rclpy  # noqa: F401  (the installed one really imports)

    assert version("rclpy").startswith("7.1."), version("rclpy")
    assert version("ros-jazzy-rclpy").startswith("7.1.")
    assert version("ros-rmw-fastrtps-cpp").startswith("8.4.")
    assert version("std_msgs").startswith("5.3.") and version("diagnostic_msgs").startswith("5.3.")
    pins = dict(line.strip().split("==", 1) for line in (REPO / "requirements/constraints.txt").read_text().splitlines()
                if "==" in line and not line.startswith("#"))
    assert pins["ros-rclpy"].startswith("7.1.") and pins["ros-rcl"].startswith("9.")
    assert pins["ros-rmw-fastrtps-cpp"].startswith("8.4.")
    assert "ros-jazzy-rclpy" in pins and "ros-jazzy-common-interfaces" in pins


def test_filterpy_is_a_runtime_dependency():
    """The node's input filters run on filterpy: it is installed with the package, not only for tests."""
    from catkin_pkg.package import parse_package

    pkg = parse_package(str(REPO / "package.xml"))
    exec_deps = {d.name for d in pkg.exec_depends}
    assert any("filterpy" in d for d in exec_deps), exec_deps
    setup = (REPO / "setup.py").read_text()
    install_requires = setup.split("install_requires=", 1)[1].split("]", 1)[0]
    assert "filterpy" in install_requires


def test_colcon_installs_the_launch_file(colcon_ws):
    """`ros2 launch hop_monitor hop_monitor.launch.py` finds the file in share/hop_monitor/launch."""
    installed = colcon_ws / "install/hop_monitor/share/hop_monitor/launch/hop_monitor.launch.py"
    assert installed.is_file(), "setup.py data_files must install launch/*.launch.py"
    assert installed.read_bytes() == (REPO / "launch/hop_monitor.launch.py").read_bytes()
