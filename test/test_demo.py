"""The README's first quick-start command: the live demo prints the margin stream as ros2 topic echo does."""

from __future__ import annotations

import re
import subprocess
import sys

import pytest

pytestmark = pytest.mark.ros


def test_demo_prints_echo_stream_and_verdicts():
    out = subprocess.run([sys.executable, "-m", "hop_monitor.cli", "demo", "--duration", "70", "--speedup", "10"],
                         capture_output=True, text=True, timeout=180)
    assert out.returncode == 0, out.stderr
    text = out.stdout
    assert "# hop_monitor demo: scenario haul_cycle" in text and "LOCALHOST discovery" in text
    blocks = re.findall(r"# /hop_monitor/margin .*\ndata: (\S+)\n---", text)
    assert len(blocks) >= 5
    assert all(b == ".nan" or re.fullmatch(r"-?\d+\.\d+(e-?\d+)?", b) for b in blocks)
    seq = re.search(r"# verdict sequence: (.*)", text).group(1).split(" -> ")
    assert "STABLE" in seq and "POTENTIALLY_UNSTABLE" in seq and "INFEASIBLE" in seq  # queue, loading, loaded
    # each comment is the status message of the cycle whose margin it sits beside, uncut
    for comment, data in re.findall(r"# /hop_monitor/margin  \(t = .*?\)   (.*)\ndata: (\S+)\n---", text):
        shown = re.search(r"margin ([+-]\d+\.\d+)", comment)
        if data == ".nan":
            assert shown is None and comment.startswith(("INFEASIBLE", "STALE", "ERROR")), comment
        else:
            assert shown and abs(float(shown.group(1)) - float(data)) <= 0.0005 + 1e-12, (comment, data)
        assert comment.count("(") == comment.count(")"), comment  # not cut mid-sentence
