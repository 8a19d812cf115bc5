"""The core never imports rclpy: every non-node module imports with rclpy blocked."""

from __future__ import annotations

import pkgutil
import subprocess
import sys

import hop_monitor


def _core_modules() -> list[str]:
    names = [m.name for m in pkgutil.iter_modules(hop_monitor.__path__)]
    return [f"hop_monitor.{n}" for n in names if not (n.startswith("node") or n.startswith("ros"))]


def test_core_modules_import_without_rclpy():
    mods = _core_modules()
    assert {"hop_monitor.stability", "hop_monitor.operating_point", "hop_monitor.cli"} <= set(mods)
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
