"""Params files under a namespace or a renamed node: the sections ROS 2 applies, applied and validated.

The matching rules are rcl's (rcl_yaml_param_parser builds the section name; rclpy/rclcpp prepend a
'/' and match '/*' as one name token, '/**' as any number of them against the fully qualified name),
checked here both offline and against what rclpy itself puts into the node's overrides.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import pytest
import yaml

from hop_monitor.errors import ConfigError
from hop_monitor.ros.demo import stop_node
from hop_monitor.model import params as P  # attributes looked up per test: each test fails on its own

REPO = Path(__file__).resolve().parents[1]
WORN = REPO / "config" / "worn_tyres_truck.yaml"
DAMPING = "truck.tyre_damping_front_n_s_per_m"


def _worn_as(tmp_path: Path, key: str, name: str = "worn.yaml") -> Path:
    """The worn-tyre truck file with its section under another key (nested keys: 'a/b' -> a: b:)."""
    (section,) = yaml.safe_load(WORN.read_text()).values()
    doc: dict = section
    for part in reversed(key.split("|")):
        doc = {part: doc}
    out = tmp_path / name
    out.write_text(yaml.safe_dump(doc))
    return out


# ----------------------------------------------------------------------------- the rules, offline
@pytest.mark.parametrize("key,fqn,applies", [
    ("hop_monitor", "/hop_monitor", True),
    ("hop_monitor", "/truck7/hop_monitor", False),  # relative means the root namespace, as in rcl
    ("/hop_monitor", "/truck7/hop_monitor", False),
    ("/truck7/hop_monitor", "/truck7/hop_monitor", True),
    ("truck7/hop_monitor", "/truck7/hop_monitor", True),
    ("/**", "/truck7/hop_monitor", True),
    ("/**", "/hop_monitor", True),
    ("/**/hop_monitor", "/truck7/hop_monitor", True),
    ("/**/hop_monitor", "/hop_monitor", True),
    ("/**/hop_monitor", "/a/b/hop_monitor", True),
    ("/**/hop_monitor", "/truck7/mon", False),
    ("/truck7/*", "/truck7/hop_monitor", True),
    ("/truck7/*", "/truck8/hop_monitor", False),
    ("/truck7/*", "/truck7/x/hop_monitor", False),  # '*' is one name token
    ("/*", "/hop_monitor", True),
    ("/*", "/truck7/hop_monitor", False),
    ("/**/*", "/truck7/hop_monitor", True),
    ("hop_monitor", "/hop_monitor_2", False),
])
def test_section_matching_follows_rcl(key, fqn, applies):
    assert P.section_applies(key, fqn) is applies


def test_offline_matching_equals_what_rclpy_applies(tmp_path):
    """Every key form, one parameter each, against the node rclpy creates under /truck7: the sections
    params.section_applies picks are exactly the ones rclpy put into the node's overrides."""
    import rclpy
    from rclpy.node import Node

    keys = ["hop_monitor", "/hop_monitor", "/**/hop_monitor", "/truck7/*", "/truck7/hop_monitor", "/**",
            "truck7/hop_monitor", "/**/*", "/truck8/*", "/*", "/**/other"]
    f = tmp_path / "all.yaml"
    f.write_text(yaml.safe_dump({k: {"ros__parameters": {f"p{i}": i}} for i, k in enumerate(keys)}))
    ctx = rclpy.Context()
    rclpy.init(args=["x", "--ros-args", "--params-file", str(f), "-r", "__ns:=/truck7"], context=ctx)
    try:
        node = Node("hop_monitor", context=ctx)
        got = {n for n in node._parameter_overrides if n.startswith("p")}
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
    assert got == {f"p{i}" for i, k in enumerate(keys) if P.section_applies(k, "/truck7/hop_monitor")}
    assert got == {"p2", "p3", "p4", "p5", "p6", "p7"}


def test_file_for_another_node_name_is_refused_offline(tmp_path):
    root = _worn_as(tmp_path, "hop_monitor")  # a bare 'hop_monitor:' key means /hop_monitor only
    with pytest.raises(ConfigError) as exc:
        P.load_params_file(root, node="/truck7/hop_monitor")
    msg = str(exc.value)
    assert "\n" not in msg and str(root) in msg and "/truck7/hop_monitor" in msg and "/**/hop_monitor" in msg
    assert P.load_params_file(root)[DAMPING] == 5000.0  # the root-namespace node: it applies
    # the shipped files use '/**/hop_monitor:', which applies in any namespace
    assert P.load_params_file(WORN, node="/truck7/hop_monitor")[DAMPING] == 5000.0


@pytest.mark.parametrize("key", ["/truck7/hop_monitor", "/**/hop_monitor", "/truck7/*", "/**", "truck7|hop_monitor",
                                 "/truck7|hop_monitor"])
def test_every_key_form_that_applies_loads_offline(tmp_path, key):
    params = P.load_params_file(_worn_as(tmp_path, key), node="/truck7/hop_monitor")
    assert params[DAMPING] == 5000.0 and params["truck.id"] == "worn-tyres-250t"


def test_scalars_are_typed_as_rcl_types_them(tmp_path):
    """'5e3' is a double to rcl (strtod), a string to PyYAML: the node and the offline tools agree with rcl."""
    text = WORN.read_text().replace("tyre_damping_front_n_s_per_m: 5000.0", "tyre_damping_front_n_s_per_m: 5e3")
    assert "5e3" in text
    f = tmp_path / "t.yaml"
    f.write_text(text)
    assert P.load_params_file(f)[DAMPING] == 5000.0


def test_layered_files_later_wins_offline(tmp_path):
    base = _worn_as(tmp_path, "/**/hop_monitor")
    over = tmp_path / "over.yaml"
    over.write_text(yaml.safe_dump({"/truck7/hop_monitor": {"ros__parameters": {"truck": {
        "tyre_damping_front_n_s_per_m": 7000}}}}))
    params = P.load_params_files([base, over], node="/truck7/hop_monitor")
    assert params[DAMPING] == 7000.0 and params["truck.id"] == "worn-tyres-250t"
    with pytest.raises(ConfigError, match="missing required parameter"):
        P.load_params_file(over, node="/truck7/hop_monitor")  # alone it is not a truck


def test_rclpy_own_parameters_are_accepted_and_other_nodes_parameters_in_wildcard_sections(tmp_path):
    doc = yaml.safe_load(_worn_as(tmp_path, "/truck7/hop_monitor").read_text())
    doc["/truck7/hop_monitor"]["ros__parameters"].update(
        use_sim_time=True, start_type_description_service=True,
        qos_overrides={"/truck7/speed": {"subscription": {"depth": 5, "reliability": "best_effort"}}})
    doc["/**"] = {"ros__parameters": {"frame_id": "map"}}  # for every node of a launch: not a typo of ours
    f = tmp_path / "dump_like.yaml"
    f.write_text(yaml.safe_dump(doc))
    assert P.load_params_file(f, node="/truck7/hop_monitor")[DAMPING] == 5000.0
    doc["/truck7/hop_monitor"]["ros__parameters"]["frame_id"] = "map"  # in our own section it is one
    f.write_text(yaml.safe_dump(doc))
    with pytest.raises(ConfigError, match="unknown parameter 'frame_id'"):
        P.load_params_file(f, node="/truck7/hop_monitor")


# ----------------------------------------------------------------------------- the real node
def _env() -> dict:
    return dict(os.environ)


@contextmanager
def running_node(*ros_args: str, want: str = "monitoring truck", timeout: float = 60.0):
    """hop_monitor_node in its own process (this test's private domain); yields (proc, stderr lines)."""
    proc = subprocess.Popen([sys.executable, "-m", "hop_monitor.ros.node", "--ros-args", *ros_args], env=_env(),
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, cwd=REPO)
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(proc.stderr), daemon=True)
    reader.start()
    deadline = time.monotonic() + timeout
    try:
        while proc.poll() is None and time.monotonic() < deadline and not any(want in ln for ln in lines):
            time.sleep(0.05)
        yield proc, lines
    finally:
        stop_node(proc, timeout_s=20)
        reader.join(timeout=5)


def _remote_params(fqn: str, names: list[str] | None = None, timeout: float = 20.0) -> dict:
    """Parameters of a running node through its parameter services, as `ros2 param` reads them:
    {name: (python value, Parameter.Type)}; every parameter when names is None."""
    import rclpy
    from rclpy.parameter import Parameter, parameter_value_to_python
    from rclpy.parameter_client import AsyncParameterClient

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("param_probe", context=ctx)
    ex = rclpy.executors.SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    try:
        client = AsyncParameterClient(node, fqn)
        deadline = time.monotonic() + timeout
        while not client.services_are_ready():
            assert time.monotonic() < deadline, f"no parameter services of {fqn}"
            ex.spin_once(timeout_sec=0.05)

        def wait(fut):
            while not fut.done():
                assert time.monotonic() < deadline, "parameter service call timed out"
                ex.spin_once(timeout_sec=0.05)
            return fut.result()
        if names is None:
            names = sorted(wait(client.list_parameters()).result.names)
        values = wait(client.get_parameters(names)).values
        return {n: (parameter_value_to_python(v), Parameter.Type(v.type)) for n, v in zip(names, values)}
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


@pytest.mark.ros
def test_namespaced_node_refuses_the_root_namespace_file(tmp_path):
    """The reported defect: under -r __ns:=/truck7 the worn file's 'hop_monitor:' section (as it was
    shipped) does not apply (rcl: /hop_monitor only). The node ran the reference truck (STABLE where the
    worn truck warns); now it refuses, one line, exit 2."""
    root = _worn_as(tmp_path, "hop_monitor")
    out = subprocess.run([sys.executable, "-m", "hop_monitor.ros.node", "--ros-args", "-r", "__ns:=/truck7",
                          "--params-file", str(root)], capture_output=True, text=True, timeout=60, env=_env(),
                         cwd=REPO)
    lines = out.stderr.strip().splitlines()
    assert out.returncode == 2, out.stderr[-2000:]
    assert len(lines) == 1 and str(root) in lines[0] and "/truck7/hop_monitor" in lines[0], out.stderr
    assert "Traceback" not in out.stderr


@pytest.mark.ros
def test_renamed_node_refuses_the_file_for_the_old_name():
    out = subprocess.run([sys.executable, "-m", "hop_monitor.ros.node", "--ros-args", "-r", "__node:=monitor7",
                          "--params-file", str(WORN)], capture_output=True, text=True, timeout=60, env=_env(),
                         cwd=REPO)
    assert out.returncode == 2 and "/monitor7" in out.stderr and len(out.stderr.strip().splitlines()) == 1


@pytest.mark.ros
@pytest.mark.parametrize("key", ["/truck7/hop_monitor", "/**/hop_monitor", "truck7|hop_monitor", "/truck7/*"])
def test_namespaced_node_runs_the_worn_truck_from_keys_that_apply(tmp_path, key):
    f = _worn_as(tmp_path, key)
    with running_node("-r", "__ns:=/truck7", "--params-file", str(f)) as (proc, lines):
        assert any("monitoring truck 'worn-tyres-250t'" in ln for ln in lines), "".join(lines)[-3000:]
        got = _remote_params("/truck7/hop_monitor", [DAMPING, "truck.id", "truck.tyres_rear"])
    from rclpy.parameter import Parameter
    assert got[DAMPING] == (5000.0, Parameter.Type.DOUBLE)
    assert got["truck.id"][0] == "worn-tyres-250t" and got["truck.tyres_rear"] == (4, Parameter.Type.INTEGER)


@pytest.mark.ros
def test_layered_params_files_later_wins(tmp_path):
    """Base truck file + a partial override file, in order: the node runs on the override's value and the
    base's others (each file alone need not be a whole truck; together they must)."""
    base = _worn_as(tmp_path, "/**/hop_monitor")
    over = tmp_path / "over.yaml"
    over.write_text(yaml.safe_dump({"/truck7/hop_monitor": {"ros__parameters": {
        "truck": {"tyre_damping_front_n_s_per_m": 7000}, "monitor": {"zeta_sm": 0.06}}}}))
    with running_node("-r", "__ns:=/truck7", "--params-file", str(base), "--params-file", str(over)) as (proc, lines):
        assert any("monitoring truck 'worn-tyres-250t'" in ln for ln in lines), "".join(lines)[-3000:]
        got = _remote_params("/truck7/hop_monitor", [DAMPING, "truck.tyre_damping_rear_n_s_per_m", "monitor.zeta_sm"])
    assert got[DAMPING][0] == 7000.0 and got["truck.tyre_damping_rear_n_s_per_m"][0] == 5000.0
    assert got["monitor.zeta_sm"][0] == 0.06


@pytest.mark.ros
def test_a_layer_that_applies_to_nothing_here_is_refused(tmp_path):
    base = _worn_as(tmp_path, "/**/hop_monitor")
    other = tmp_path / "other.yaml"
    other.write_text(yaml.safe_dump({"/truck8/hop_monitor": {"ros__parameters": {"monitor": {"zeta_sm": 0.06}}}}))
    out = subprocess.run([sys.executable, "-m", "hop_monitor.ros.node", "--ros-args", "-r", "__ns:=/truck7",
                          "--params-file", str(base), "--params-file", str(other)], capture_output=True, text=True,
                         timeout=60, env=_env(), cwd=REPO)
    lines = out.stderr.strip().splitlines()
    assert out.returncode == 2 and len(lines) == 1 and str(other) in lines[0] and "'/truck8/hop_monitor:'" in lines[0]


def _dump(fqn: str) -> dict:
    """What `ros2 param dump FQN` writes (ros2param verb/dump.py): every parameter, names split at '.'."""
    params = _remote_params(fqn)
    tree: dict = {}
    for name, (value, _) in params.items():
        node, parts = tree, name.split(".")
        # insert_dict: split(PARAMETER_SEPARATOR_STRING, 1) recursively, i.e. at every '.'
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = value
    return {fqn: {"ros__parameters": tree}}


@pytest.mark.ros
@pytest.mark.parametrize("ns", ["/truck7", ""])
def test_a_param_dump_loads_back(tmp_path, ns):
    """`ros2 param dump` of the running node (with rclpy's use_sim_time, start_type_description_service and
    the qos_overrides.* of its subscriptions) is a params file the node starts from, on the same values."""
    fqn = f"{ns}/hop_monitor"
    f = _worn_as(tmp_path, "/**/hop_monitor")
    remap = ["-r", f"__ns:={ns}"] if ns else []
    with running_node(*remap, "--params-file", str(f)) as (proc, lines):
        assert any("monitoring truck" in ln for ln in lines), "".join(lines)[-3000:]
        dump = _dump(fqn)
        before = _remote_params(fqn)
    rp = dump[fqn]["ros__parameters"]
    assert {"use_sim_time", "start_type_description_service", "qos_overrides", "truck"} <= set(rp)
    dumped = tmp_path / "dump.yaml"
    dumped.write_text(yaml.dump(dump, default_flow_style=False))
    with running_node(*remap, "--params-file", str(dumped)) as (proc, lines):
        assert any("monitoring truck 'worn-tyres-250t'" in ln for ln in lines), "".join(lines)[-3000:]
        after = _remote_params(fqn)
    ours = {p.name for p in P.ALL_PARAMS}
    assert {n: v for n, v in after.items() if n in ours} == {n: v for n, v in before.items() if n in ours}
    assert after.keys() == before.keys()


@pytest.mark.ros
def test_integer_for_a_float_parameter_stays_a_double(tmp_path):
    """-p NAME:=5000 and 'NAME: 5000' in a file: the parameter is a DOUBLE (ros2 param get shows 5000.0),
    set later with an integer too; a wrong type is still refused naming the parameter."""
    import rclpy
    from rclpy.parameter import Parameter

    from hop_monitor.ros.node import HopMonitorNode

    f = tmp_path / "int.yaml"
    f.write_text(WORN.read_text().replace("tyre_damping_rear_n_s_per_m: 5000.0", "tyre_damping_rear_n_s_per_m: 5000")
                 .replace("      power_max_w: 1864000.0", "      power_max_w: 1864000"))
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = HopMonitorNode(context=ctx, cli_args=[
        "--ros-args", "--params-file", str(f), "-p", f"{DAMPING}:=5000", "-p", "monitor.zeta_sm:=0"])
    try:
        for name, value in ((DAMPING, 5000.0), ("truck.tyre_damping_rear_n_s_per_m", 5000.0),
                            ("truck.power_max_w", 1864000.0), ("monitor.zeta_sm", 0.0)):
            p = node.get_parameter(name)
            assert p.type_ == Parameter.Type.DOUBLE and p.value == value and isinstance(p.value, float), name
        assert node.get_parameter("truck.tyres_rear").type_ == Parameter.Type.INTEGER
        res = node.set_parameters([Parameter("monitor.zeta_sm", value=0)])[0]
        assert res.successful, res.reason
        assert node.get_parameter("monitor.zeta_sm").type_ == Parameter.Type.DOUBLE
        res = node.set_parameters([Parameter("monitor.enter_cycles", value=4.0)])[0]  # whole double for an int
        assert res.successful and node.get_parameter("monitor.enter_cycles").type_ == Parameter.Type.INTEGER
        res = node.set_parameters([Parameter("monitor.zeta_sm", value="high")])[0]
        assert not res.successful and "monitor.zeta_sm = 'high' has the wrong type" in res.reason
        assert math.isclose(node.monitor.settings.zeta_sm, 0.0)
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def test_help_lists_the_key_forms():
    out = subprocess.run([sys.executable, "-m", "hop_monitor.ros.node", "--help"], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0
    for form in ("/**/hop_monitor:", "/truck7/hop_monitor:", "/**:", "/truck7/*:", "root namespace only"):
        assert form in out.stdout, form
