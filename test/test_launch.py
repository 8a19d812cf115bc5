"""launch/hop_monitor.launch.py: its shape, its installation, and the command line it gives the node.

The ROS 2 `launch` / `launch_ros` packages are not installable here (no Jazzy wheel on PyPI), so the
file is checked three ways: statically (AST: arguments, Node action, imports from documented
modules only); by running it against recording stand-ins for the launch classes and turning the
recorded Node action into the command line launch_ros would run; and by starting the real
hop_monitor_node with that command line. The rendering follows launch_ros 0.26 (Jazzy)
``launch_ros/actions/node.py``: ``<exe> <arguments> --ros-args -r __node:=<name> -r __ns:=<ns>``,
then per parameter entry ``--params-file <file>`` (a path), ``-p <name>:=<yaml.dump(value)>``
(a ``launch_ros.parameter_descriptions.Parameter``) or ``--params-file <tmp>`` for a dict, written
as ``{<fully qualified node name>: {ros__parameters: dict}}``. A real ``ros2 launch`` is run elsewhere.
"""

from __future__ import annotations

import ast
import glob
import os
import signal
import subprocess
import sys
import threading
import time
import types
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
LAUNCH_FILE = REPO / "launch" / "hop_monitor.launch.py"
ARGS = {"params_file", "namespace", "use_sim_time", "log_level"}

# Names that exist in Jazzy's launch / launch_ros under these modules (the ones a launch file of
# this kind needs); anything else is either a typo or an API we have not checked.
DOCUMENTED = {
    "launch": {"LaunchDescription"},
    "launch.actions": {"DeclareLaunchArgument", "SetLaunchConfiguration", "GroupAction"},
    "launch.substitutions": {"LaunchConfiguration", "PathJoinSubstitution", "TextSubstitution"},
    "launch_ros.actions": {"Node", "PushRosNamespace", "SetParameter"},
    "launch_ros.substitutions": {"FindPackageShare", "FindPackagePrefix", "FindPackage", "ExecutableInPackage"},
    "launch_ros.parameter_descriptions": {"Parameter", "ParameterValue", "ParameterFile"},
    "launch_ros.descriptions": {"Parameter", "ParameterValue", "ParameterFile"},
}


# ----------------------------------------------------------------------------- static checks
@pytest.fixture(scope="module")
def tree() -> ast.Module:
    source = LAUNCH_FILE.read_text(encoding="utf-8")
    compile(source, str(LAUNCH_FILE), "exec")  # a syntax error fails every test here
    return ast.parse(source, str(LAUNCH_FILE))


def _calls(tree: ast.AST, name: str) -> list[ast.Call]:
    return [n for n in ast.walk(tree) if isinstance(n, ast.Call)
            and (getattr(n.func, "id", None) == name or getattr(n.func, "attr", None) == name)]


def _kw(call: ast.Call, name: str) -> ast.expr | None:
    return next((k.value for k in call.keywords if k.arg == name), None)


def _const(node: ast.AST | None):
    return node.value if isinstance(node, ast.Constant) else None


def _is_launch_config(node: ast.AST | None, name: str) -> bool:
    return (isinstance(node, ast.Call) and getattr(node.func, "id", None) == "LaunchConfiguration"
            and [_const(a) for a in node.args] == [name])


def _declared(tree: ast.Module) -> dict[str, ast.Call]:
    out = {}
    for call in _calls(tree, "DeclareLaunchArgument"):
        name = _const(call.args[0]) if call.args else _const(_kw(call, "name"))
        assert isinstance(name, str), ast.dump(call)
        assert name not in out, f"argument {name} declared twice"
        out[name] = call
    return out


def test_launch_file_compiles_and_defines_generate_launch_description(tree):
    funcs = [n.name for n in tree.body if isinstance(n, ast.FunctionDef)]
    assert "generate_launch_description" in funcs


def test_declares_exactly_the_four_arguments_each_with_a_description(tree):
    declared = _declared(tree)
    assert set(declared) == ARGS
    for name, call in declared.items():
        description = _const(_kw(call, "description"))
        assert isinstance(description, str) and description.strip(), f"{name}: no description"


def test_argument_defaults(tree):
    declared = _declared(tree)
    assert _const(_kw(declared["namespace"], "default_value")) == ""
    assert _const(_kw(declared["use_sim_time"], "default_value")) == "false"
    assert _const(_kw(declared["log_level"], "default_value")) == "info"
    default = _kw(declared["params_file"], "default_value")
    if isinstance(default, ast.Name):  # assigned to a local first
        assigns = [n.value for n in ast.walk(tree) if isinstance(n, ast.Assign)
                   and any(getattr(t, "id", None) == default.id for t in n.targets)]
        assert len(assigns) == 1
        default = assigns[0]
    assert isinstance(default, ast.Call) and default.func.id == "PathJoinSubstitution"
    parts = default.args[0].elts
    assert isinstance(parts[0], ast.Call) and parts[0].func.id == "FindPackageShare"
    assert [_const(a) for a in parts[0].args] == ["hop_monitor"]
    assert [_const(p) for p in parts[1:]] == ["config", "reference_truck.yaml"]


def test_node_action(tree):
    nodes = _calls(tree, "Node")
    assert len(nodes) == 1
    node = nodes[0]
    assert _const(_kw(node, "package")) == "hop_monitor"
    assert _const(_kw(node, "executable")) == "hop_monitor_node"
    assert _const(_kw(node, "name")) == "hop_monitor"
    assert _const(_kw(node, "output")) == "screen"
    assert _const(_kw(node, "emulate_tty")) is True
    assert _is_launch_config(_kw(node, "namespace"), "namespace")
    arguments = _kw(node, "arguments").elts
    assert [_const(a) for a in arguments[:2]] == ["--ros-args", "--log-level"]
    assert _is_launch_config(arguments[2], "log_level")
    parameters = _kw(node, "parameters").elts
    assert _is_launch_config(parameters[0], "params_file")
    # launch_ros writes a parameter dict to a temporary params file holding only those keys, and
    # hop_monitor_node validates every --params-file as a whole truck description: no dicts here.
    assert not any(isinstance(p, ast.Dict) for p in parameters)
    assert any(_const(p.args[0]) == "use_sim_time" and any(_is_launch_config(a, "use_sim_time") for a in p.args)
               for p in parameters[1:] if isinstance(p, ast.Call))


def test_every_launch_configuration_is_declared(tree):
    used = {_const(c.args[0]) for c in _calls(tree, "LaunchConfiguration")}
    assert used == ARGS


def test_imports_only_documented_launch_api(tree):
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            assert node.module in DOCUMENTED, node.module
            for alias in node.names:
                assert alias.name in DOCUMENTED[node.module], f"{node.module}.{alias.name}"
        elif isinstance(node, ast.Import):
            assert all(a.name in ("os",) for a in node.names), [a.name for a in node.names]


def test_setup_py_installs_the_launch_file():
    """setup.py's data_files has ("share/hop_monitor/launch", glob("launch/*.launch.py")) and it matches."""
    tree = ast.parse((REPO / "setup.py").read_text(encoding="utf-8"))
    setup = _calls(tree, "setup")[0]
    env = {"package_name": "hop_monitor"}
    found = []
    for entry in _kw(setup, "data_files").elts:
        dest, files = entry.elts
        dest = eval(compile(ast.Expression(dest), "setup.py", "eval"), {}, env)  # noqa: S307 - literal + name
        if dest == "share/hop_monitor/launch":
            assert isinstance(files, ast.Call) and files.func.id == "glob"
            found = sorted(glob.glob(str(REPO / _const(files.args[0]))))
    assert found, "no data_files entry installs launch files to share/hop_monitor/launch"
    assert str(LAUNCH_FILE) in found


def test_package_xml_has_launch_exec_depends():
    from catkin_pkg.package import parse_package
    pkg = parse_package(str(REPO / "package.xml"))
    exec_deps = {d.name for d in pkg.exec_depends}
    assert {"launch", "launch_ros"} <= exec_deps
    assert "python3-filterpy-pip" in exec_deps  # the node's Kalman filters run on filterpy


# ----------------------------------------------------------------------------- evaluated with stand-ins
class _Recorded:
    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


def _stub_modules(share_dir: Path) -> dict[str, types.ModuleType]:
    def cls(name: str) -> type:
        return type(name, (_Recorded,), {})

    mods = {name: types.ModuleType(name) for name in DOCUMENTED}
    for mod_name, names in DOCUMENTED.items():
        for n in names:
            setattr(mods[mod_name], n, cls(n))
    mods["launch_ros.descriptions"].__dict__.update(
        {n: getattr(mods["launch_ros.parameter_descriptions"], n) for n in DOCUMENTED["launch_ros.descriptions"]})
    mods["launch"].actions = mods["launch.actions"]
    mods["launch"].substitutions = mods["launch.substitutions"]
    mods["launch_ros"] = types.ModuleType("launch_ros")
    for sub in ("actions", "substitutions", "parameter_descriptions", "descriptions"):
        setattr(mods["launch_ros"], sub, mods[f"launch_ros.{sub}"])
    mods["launch_ros"]._share_dir = share_dir
    return mods


@pytest.fixture
def description(monkeypatch):
    """The launch file's generate_launch_description(), run against recording stand-ins."""
    mods = _stub_modules(REPO)  # FindPackageShare('hop_monitor') -> the source tree (same config/ layout)
    for name, mod in mods.items():
        monkeypatch.setitem(sys.modules, name, mod)
    namespace: dict = {"__name__": "hop_monitor_launch", "__file__": str(LAUNCH_FILE)}
    exec(compile(LAUNCH_FILE.read_text(encoding="utf-8"), str(LAUNCH_FILE), "exec"), namespace)  # noqa: S102
    ld = namespace["generate_launch_description"]()
    assert type(ld).__name__ == "LaunchDescription"
    return ld


def _subst(value, configs: dict[str, str]) -> str:
    """Evaluate a (list of) text / stand-in substitution(s) the way launch does."""
    if isinstance(value, str):
        return value
    if isinstance(value, (list, tuple)):
        return "".join(_subst(v, configs) for v in value)
    kind = type(value).__name__
    if kind == "LaunchConfiguration":
        return configs[value.args[0]]
    if kind == "TextSubstitution":
        return value.kwargs["text"]
    if kind == "FindPackageShare":
        assert _subst(value.args[0], configs) == "hop_monitor"
        return str(REPO)
    if kind == "PathJoinSubstitution":
        return os.path.join(*(_subst(p, configs) for p in value.args[0]))
    raise AssertionError(f"substitution {kind} not modelled")


def _typed(value, value_type, configs):
    if type(value).__name__ in ("LaunchConfiguration", "TextSubstitution", "PathJoinSubstitution") \
            or isinstance(value, list):
        value = yaml.safe_load(_subst(value, configs))
    if value_type is not None:
        assert isinstance(value, value_type), (value, value_type)
    return value


def render(ld, overrides: dict[str, str], tmp_path: Path) -> list[str]:
    """The command line launch_ros (Jazzy) would run for the description's Node action."""
    entities = ld.args[0]
    configs = {}
    for arg in (e for e in entities if type(e).__name__ == "DeclareLaunchArgument"):
        name = arg.args[0]
        configs[name] = overrides[name] if name in overrides else _subst(arg.kwargs["default_value"], configs)
    unknown = set(overrides) - set(configs)
    assert not unknown, f"not launch arguments: {unknown}"
    (node,) = [e for e in entities if type(e).__name__ == "Node"]
    kw = node.kwargs
    cmd = [_subst(a, configs) for a in kw.get("arguments", [])] + ["--ros-args"]
    name = _subst(kw["name"], configs)
    cmd += ["-r", f"__node:={name}"]
    ns = "/" + _subst(kw["namespace"], configs).strip("/") if "namespace" in kw else None
    if ns is not None:
        cmd += ["-r", f"__ns:={ns}"]
    fqn = (ns.rstrip("/") if ns else "") + "/" + name
    for i, p in enumerate(kw.get("parameters", [])):
        kind = type(p).__name__
        if isinstance(p, dict):
            values = {k: (_typed(v.args[0], v.kwargs.get("value_type"), configs)
                          if type(v).__name__ == "ParameterValue" else _typed(v, None, configs))
                      for k, v in p.items()}
            f = tmp_path / f"launch_params_{i}.yaml"
            f.write_text(yaml.dump({fqn: {"ros__parameters": values}}))
            cmd += ["--params-file", str(f)]
        elif kind == "Parameter":
            value = _typed(p.args[1], p.kwargs.get("value_type"), configs)
            cmd += ["-p", f"{_subst(p.args[0], configs)}:={yaml.dump(value)}"]
        else:
            path = _subst(p.args[0] if kind == "ParameterFile" else p, configs)
            cmd += ["--params-file", os.path.abspath(path)]
    return cmd


def test_rendered_command_line(description, tmp_path):
    cmd = render(description, {}, tmp_path)
    assert cmd[:3] == ["--ros-args", "--log-level", "info"]
    assert cmd[3:8] == ["--ros-args", "-r", "__node:=hop_monitor", "-r", "__ns:=/"]
    assert cmd[8:10] == ["--params-file", str(REPO / "config" / "reference_truck.yaml")]
    assert cmd[10] == "-p" and yaml.safe_load(cmd[11].split(":=", 1)[1]) is False


def _wildcard_copy(src: Path, tmp_path: Path) -> Path:
    """The same params with the top key '/**' (applies to the node under any namespace)."""
    doc = yaml.safe_load(src.read_text(encoding="utf-8"))
    out = tmp_path / f"wild_{src.name}"
    (section,) = doc.values()
    out.write_text(yaml.safe_dump({"/**": section}))
    return out


WORN = REPO / "config" / "worn_tyres_truck.yaml"
CASES = {
    "defaults": ({}, "reference-250t", "/speed"),
    "worn_sim_debug": ({"params_file": str(WORN), "use_sim_time": "true", "log_level": "debug"},
                       "worn-tyres-250t", "/speed"),
    "wildcard_file_namespaced": ({"params_file": "WILD", "namespace": "truck7", "use_sim_time": "true"},
                                 "worn-tyres-250t", "/truck7/speed"),
    "node_key_file_namespaced": ({"params_file": str(WORN), "namespace": "truck7"}, "worn-tyres-250t",
                                 "/truck7/speed"),
}


def _run_node(cmd: list[str], want: str, timeout: float = 60.0) -> tuple[int, str]:
    """Start hop_monitor_node with cmd; stop it (SIGINT) once `want` is logged; (rc, stderr)."""
    proc = subprocess.Popen([sys.executable, "-m", "hop_monitor.ros.node", *cmd], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=REPO)
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(proc.stderr), daemon=True)
    reader.start()
    deadline = time.monotonic() + timeout
    while proc.poll() is None and time.monotonic() < deadline and not any(want in ln for ln in lines):
        time.sleep(0.05)
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    try:
        rc = proc.wait(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()
        rc = proc.wait()
    reader.join(timeout=5)
    proc.stdout.close()
    return rc, "".join(lines)


@pytest.mark.ros
@pytest.mark.parametrize("case", [
    "defaults", "worn_sim_debug", "wildcard_file_namespaced",
    "node_key_file_namespaced",  # the shipped file's '/**/hop_monitor:' applies under any namespace
])
def test_node_starts_with_the_launch_command_line(description, tmp_path, case):
    overrides, truck_id, speed_topic = CASES[case]
    overrides = dict(overrides)
    if overrides.get("params_file") == "WILD":
        overrides["params_file"] = str(_wildcard_copy(WORN, tmp_path))
    cmd = render(description, overrides, tmp_path)
    rc, err = _run_node(cmd, "monitoring truck")
    assert rc == 0, f"hop_monitor_node {' '.join(cmd)!r} exited {rc}:\n{err[-3000:]}"
    assert f"monitoring truck '{truck_id}'" in err, err[-3000:]
    assert f"inputs {speed_topic}," in err, err[-3000:]


@pytest.mark.ros
@pytest.mark.parametrize("value,expected", [("false", False), ("true", True), ("True", True)])
def test_use_sim_time_reaches_the_node_as_a_bool(description, tmp_path, value, expected):
    import rclpy
    cmd = render(description, {"use_sim_time": value, "namespace": "truck7"}, tmp_path)
    ctx = rclpy.Context()
    rclpy.init(args=["hop_monitor_node", *cmd], context=ctx)
    try:
        node = rclpy.create_node("hop_monitor", context=ctx)
        assert node.get_fully_qualified_name() == "/truck7/hop_monitor"
        assert node.get_parameter("use_sim_time").value is expected
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)


def test_a_parameter_dict_would_be_refused_by_the_node(tmp_path):
    """Why the launch file must not pass use_sim_time as a dict: the file launch_ros writes for it."""
    from hop_monitor.errors import ConfigError
    from hop_monitor.model.params import load_params_file
    for fqn in ("/hop_monitor", "/truck7/hop_monitor"):
        f = tmp_path / "launch_params.yaml"
        f.write_text(yaml.dump({fqn: {"ros__parameters": {"use_sim_time": True}}}))
        with pytest.raises(ConfigError):
            load_params_file(f)
