"""The core never imports rclpy: every module outside hop_monitor.ros imports with rclpy blocked."""

from __future__ import annotations

import pkgutil
import subprocess
import sys

import hop_monitor


def _core_modules() -> list[str]:
    """Every module outside ``hop_monitor.ros`` (the one package that may import rclpy)."""
    names = [m.name for m in pkgutil.walk_packages(hop_monitor.__path__, "hop_monitor.")]
    return [n for n in names if not (n == "hop_monitor.ros" or n.startswith("hop_monitor.ros."))]


def test_core_modules_import_without_rclpy():
    mods = _core_modules()
    assert {"hop_monitor.model.stability", "hop_monitor.monitor.pipeline", "hop_monitor.bags.replay",
            "hop_monitor.study.sweep", "hop_monitor.cli"} <= set(mods)
    assert not any(m.startswith("hop_monitor.ros") for m in mods)
    code = ("import sys\nfor m in ('rclpy', 'rclpy.node', 'std_msgs', 'std_msgs.msg', 'diagnostic_msgs'):\n"
            "    sys.modules[m] = None\n"
            + "".join(f"import {m}\n" for m in mods)
            + "assert 'rclpy' in sys.modules and sys.modules['rclpy'] is None\nprint('ok')\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"


def test_blocking_really_blocks():
    """The check above can fail: a module that imports rclpy is caught."""
    code = "import sys\nsys.modules['rclpy'] = None\nimport rclpy\n"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode != 0 and "ModuleNotFoundError" in out.stderr
