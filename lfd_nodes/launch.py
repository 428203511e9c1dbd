"""Start and stop a rig's nodes as separate processes (there is no `ros2
launch` on our pip stack, DESIGN.md §7). Used by ``scripts/rig.sh``, the jobs
behind ``scripts/lfd.sh`` and the graph tests, so all three start nodes the
same way.

Each node runs as ``python -m lfd_nodes.nodes.<node> --ros-args
[--params-file config/<rig>.yaml] -r __node:=<name> -p key:=value ...`` in its
own process group; :meth:`Graph.stop` sends SIGINT (rclpy's clean shutdown:
a recorder finishes its bag), then SIGTERM, then SIGKILL, each after a
timeout, and reaps every process it started.
"""
from __future__ import annotations

import json
import operator
import os
import signal
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import yaml

NODES = ("sim", "haptic", "partner", "ft_filter", "recorder", "learner", "controller", "replay")
CLOCK_OWNERS = ("sim", "replay")  # they publish /clock; every other node follows it
ROOT = Path(__file__).resolve().parent.parent
CONFIG_DIR = ROOT / "config"
_SECURITY_OFF = ("false", "0", "no", "off")
# rcl's discovery settings (rcl/discovery_options.h) and Fast DDS 2.14's builtin transports.
DISCOVERY_RANGES = ("SUBNET", "LOCALHOST", "OFF", "SYSTEM_DEFAULT")
BUILTIN_TRANSPORTS = ("DEFAULT", "DEFAULTv6", "SHM", "UDPv4", "UDPv6", "LARGE_DATA", "LARGE_DATAv6")
STATIC_PEER_MAX_LENGTH = 256  # RMW_DISCOVERY_OPTIONS_STATIC_PEERS_MAX_LENGTH
#: The highest domain id Fast DDS can take (its port formula, 7400 + 250 d, overflows above it).
MAX_DOMAIN_ID = 232


class LaunchError(RuntimeError):
    """A node could not be started, or the environment asks for what we cannot give."""


def config_path(rig: str) -> Path | None:
    p = CONFIG_DIR / f"{rig}.yaml"
    return p if p.exists() else None


#: A declared parameter whose default is not a literal in the node's source (any type accepted).
UNKNOWN_DEFAULT = object()
#: Parameters rclpy declares on every node.
RCLPY_PARAMETERS = {"use_sim_time": False, "start_type_description_service": True}


def declared_parameters(node: str) -> dict:
    """``{name: default}`` of the parameters node ``node`` declares, read from its module's
    source (``lfd_nodes/nodes/<node>.py``: every ``declare_parameter("name", default, ...)``,
    also through an alias such as ``p = self.declare_parameter``) without importing it, plus
    rclpy's own (:data:`RCLPY_PARAMETERS`). A default that is not a literal is
    :data:`UNKNOWN_DEFAULT`.

    rclpy ignores an override of a parameter a node does not declare: ``-p bottle:=1.5l`` (or
    ``--set sim.bottle=1.5l``) ran the rig without a word; :func:`check_parameter` refuses it."""
    import ast

    if node not in NODES:
        raise LaunchError(f"unknown node {node!r}; nodes are {list(NODES)}")
    tree = ast.parse((Path(__file__).resolve().parent / "nodes" / f"{node}.py").read_text())
    aliases = {t.id for n in ast.walk(tree) if isinstance(n, ast.Assign)
               and isinstance(n.value, ast.Attribute) and n.value.attr == "declare_parameter"
               for t in n.targets if isinstance(t, ast.Name)}
    out = dict(RCLPY_PARAMETERS)
    for n in ast.walk(tree):
        if not isinstance(n, ast.Call) or not n.args:
            continue
        f = n.func
        if not ((isinstance(f, ast.Attribute) and f.attr == "declare_parameter")
                or (isinstance(f, ast.Name) and f.id in aliases)):
            continue
        name = n.args[0]
        if not (isinstance(name, ast.Constant) and isinstance(name.value, str)):
            raise LaunchError(f"lfd_nodes/nodes/{node}.py declares a parameter whose name is not a "
                              "string literal; declared_parameters cannot read it")
        try:
            default = ast.literal_eval(n.args[1]) if len(n.args) > 1 else UNKNOWN_DEFAULT
        except ValueError:
            default = UNKNOWN_DEFAULT
        out[name.value] = default
    return out


def _kind(value) -> str:
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, int):
        return "an integer"
    if isinstance(value, float):
        return "a number"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, (list, tuple)):
        return "a list"
    return f"a {type(value).__name__}"


def check_parameter(node: str, name: str, value, *, text: str | None = None, source: str = "--set"):
    """``value`` for parameter ``name`` of ``node`` as the node will accept it, else LaunchError
    naming the parameter (an unknown one with the node's parameters, a wrong type with the
    declared one): rclpy stops a node with a traceback when an override's type differs from the
    declared default's (``episode_duration_s:=5`` is an INTEGER for a DOUBLE).

    Conversions made for the user: an integer for a number parameter becomes a float (also in a
    list); a mapping or list for a string parameter becomes its JSON text (our nodes take
    structured values as JSON strings: ``rig_params``, ``lockstep_inputs``); a number or boolean
    for a string parameter becomes ``text``, the value as typed."""
    declared = declared_parameters(node)
    if name not in declared:
        raise LaunchError(f"{source} {node}.{name}: {node} has no parameter {name!r} (rclpy would ignore it "
                          f"without a word); its parameters: {', '.join(sorted(declared))}")
    if value is None:
        raise LaunchError(f"{source} {node}.{name}: no value (write {node}.{name}=VALUE)")
    default = declared[name]
    if default is UNKNOWN_DEFAULT:
        return value
    if isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if isinstance(default, (list, tuple)) and default and all(isinstance(d, float) for d in default) \
            and isinstance(value, list) and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                                for v in value):
        return [float(v) for v in value]
    if isinstance(default, str):
        if isinstance(value, (dict, list)):
            return json.dumps(value)
        if not isinstance(value, str):
            return text.strip() if text is not None else str(value)
        return value
    if _kind(value) != _kind(default):
        raise LaunchError(f"{source} {node}.{name}={text if text is not None else value!r}: {node}'s {name} is "
                          f"{_kind(default)} (default {default!r}), not {_kind(value)}")
    return value


def load_config(rig: str) -> dict:
    """The rig's parameter file as a dict ``{node: {param: value}}``."""
    p = config_path(rig)
    if p is None:
        return {}
    with open(p) as f:
        raw = yaml.safe_load(f) or {}
    return {node: (body or {}).get("ros__parameters", {}) for node, body in raw.items()}


def security_requests(env) -> list[str]:
    """Every ``ROS_SECURITY_*`` setting in ``env`` that asks for DDS security,
    as ``VAR='value'`` strings. Fail closed: any spelling counts (``true``,
    ``True``, `` TRUE ``, ``1``, ``yes``, a keystore, a strategy, an enclave
    override, a variable of older distributions, a lower-case name); only an
    unset or empty variable, or ``ROS_SECURITY_ENABLE`` set to ``false``,
    ``0``, ``no`` or ``off`` (any case), asks for nothing."""
    found = []
    for var in sorted(env):
        if not var.strip().upper().startswith("ROS_SECURITY"):
            continue
        value = env[var].strip()
        if value == "":
            continue
        if var.strip().upper() == "ROS_SECURITY_ENABLE" and value.lower() in _SECURITY_OFF:
            continue
        found.append(f"{var}={env[var]!r}")
    return found


def check_security_env(env) -> None:
    """Refuse to run when DDS security is requested in any spelling.

    The Fast DDS wheels are built without DDS security, and rcl enables it only
    when ``ROS_SECURITY_ENABLE`` is exactly ``true``: ``True`` or ``1`` would
    run unprotected without a word, and ``true`` fails late and obscurely.
    Raises LaunchError naming every variable (see :func:`security_requests`).
    """
    found = security_requests(env)
    if found:
        raise LaunchError(
            f"{', '.join(found)} asks for DDS security (SROS2), but the Fast DDS wheels on this "
            "stack are built without it: refusing to run unprotected. Nothing lfd_nodes sends "
            "is authenticated or encrypted (docs/multihost.md); unset "
            f"{' '.join(f.split('=')[0] for f in found)} to run without security.")


def check_domain_id(value, source: str = "ROS_DOMAIN_ID") -> int:
    """``value`` (an int, or the text of ``ROS_DOMAIN_ID``) as a domain id 0..:data:`MAX_DOMAIN_ID`,
    else LaunchError naming it.

    Text must be plain decimal digits: rcl reads the variable with ``strtoul(..., 0)``, so
    ``abc`` stops every node with a traceback, ``-1`` silently means the default domain 0,
    ``010`` is octal 8, ``0x10`` is 16 and ``12abc`` or `` 7`` run in 12 and 7 -- each a
    domain other than the one the user meant, where another rig may be running."""
    if isinstance(value, str):
        text = value
        if not (text.isascii() and text.isdigit()):
            raise LaunchError(f"{source}={text!r} is not a domain id: it must be a whole number "
                              f"0..{MAX_DOMAIN_ID} in plain digits, e.g. {source}=61")
        if len(text) > 1 and text.startswith("0"):
            raise LaunchError(f"{source}={text!r} has a leading zero, which rcl reads as an octal "
                              f"number; write {source}={text.lstrip('0') or '0'}")
        value = int(text)
    else:
        try:
            if isinstance(value, bool):
                raise TypeError
            value = operator.index(value)
        except TypeError:
            raise LaunchError(f"{source} is not a domain id (a whole number 0..{MAX_DOMAIN_ID}): "
                              f"{value!r}") from None
    if not 0 <= value <= MAX_DOMAIN_ID:
        raise LaunchError(f"{source} must be 0..{MAX_DOMAIN_ID} (Fast DDS's range), got {value}")
    return value


def domain_id_from_env(env) -> int | None:
    """``ROS_DOMAIN_ID`` of ``env`` checked by :func:`check_domain_id`; None when it is unset or
    empty (rcl's default domain 0)."""
    value = env.get("ROS_DOMAIN_ID")
    if value is None or value == "":
        return None
    return check_domain_id(value)


def _check_discovery_range(value: str, source: str) -> str:
    if value in DISCOVERY_RANGES:
        return value
    hint = f" (did you mean {value.strip().upper()}?)" if value.strip().upper() in DISCOVERY_RANGES else ""
    raise LaunchError(f"{source}={value!r} is not one of {list(DISCOVERY_RANGES)}{hint}; rcl would "
                      "silently fall back to LOCALHOST")


def _check_transports(value: str, source: str) -> str:
    kind = value.split("?", 1)[0]
    if kind not in BUILTIN_TRANSPORTS:
        raise LaunchError(f"{source}={value!r}: Fast DDS builtin transports are {list(BUILTIN_TRANSPORTS)}"
                          " (optionally with ?options)")
    return value


def _check_peers(peers, source: str) -> str:
    items = peers.split(";") if isinstance(peers, str) else list(peers)
    items = [p.strip() for p in items if p.strip()]
    for p in items:
        if len(p) >= STATIC_PEER_MAX_LENGTH or any(c.isspace() for c in p):
            raise LaunchError(f"{source}: bad static peer {p!r} (an address or host name, "
                              f"< {STATIC_PEER_MAX_LENGTH} characters)")
    return ";".join(items)


def discovery_env(env, *, discovery_range: str | None = None, static_peers=None,
                  transports: str | None = None) -> dict:
    """The discovery variables a node should get, from explicit settings (flags)
    over those already in ``env``, each validated so a typo stops the launch
    instead of changing who can hear the rig (docs/multihost.md).

    ``discovery_range``: ``ROS_AUTOMATIC_DISCOVERY_RANGE`` (SUBNET, LOCALHOST,
    OFF, SYSTEM_DEFAULT); ``static_peers``: ``ROS_STATIC_PEERS``, a list or a
    ``;``-separated string; ``transports``: ``FASTDDS_BUILTIN_TRANSPORTS``
    (``UDPv4`` keeps namespaced hosts on one machine off shared memory).
    Returns only the variables to set."""
    out = {}
    rng = discovery_range if discovery_range is not None else env.get("ROS_AUTOMATIC_DISCOVERY_RANGE")
    if rng is not None and rng != "":
        source = "discovery range" if discovery_range is not None else "ROS_AUTOMATIC_DISCOVERY_RANGE"
        out["ROS_AUTOMATIC_DISCOVERY_RANGE"] = _check_discovery_range(rng, source)
    peers = static_peers if static_peers is not None else env.get("ROS_STATIC_PEERS")
    if peers:
        out["ROS_STATIC_PEERS"] = _check_peers(
            peers, "static peers" if static_peers is not None else "ROS_STATIC_PEERS")
    tr = transports if transports is not None else env.get("FASTDDS_BUILTIN_TRANSPORTS")
    if tr:
        out["FASTDDS_BUILTIN_TRANSPORTS"] = _check_transports(
            tr, "transports" if transports is not None else "FASTDDS_BUILTIN_TRANSPORTS")
    if out.get("ROS_AUTOMATIC_DISCOVERY_RANGE") == "OFF" and out.get("ROS_STATIC_PEERS"):
        raise LaunchError("discovery range OFF ignores static peers (rcl drops ROS_STATIC_PEERS); "
                          "use LOCALHOST with peers to reach only them")
    if env.get("ROS_LOCALHOST_ONLY", "").strip() == "1" and (discovery_range or static_peers):
        raise LaunchError("ROS_LOCALHOST_ONLY=1 overrides the discovery range and static peers; "
                          "unset it (it is deprecated on Jazzy)")
    return out


def _param_arg(key: str, value) -> str:
    """``key:=value`` for ``-p``; rcl parses the value as YAML, so strings are
    quoted (a JSON string is a YAML string) and dicts go as JSON text, which
    is how our nodes declare structured parameters."""
    if isinstance(value, dict):
        value = json.dumps(value, sort_keys=True)
    if isinstance(value, str):
        return f"{key}:={json.dumps(value)}"
    if isinstance(value, (list, tuple)):
        return f"{key}:=[{', '.join(json.dumps(v) for v in value)}]"
    if isinstance(value, bool):
        return f"{key}:={'true' if value else 'false'}"
    return f"{key}:={value}"


@dataclass
class NodeSpec:
    """One process: ``node`` is the module under lfd_nodes.nodes."""

    node: str
    name: str | None = None
    params: dict = field(default_factory=dict)
    remaps: dict = field(default_factory=dict)
    namespace: str | None = None

    def argv(self, rig: str | None) -> list[str]:
        if self.node not in NODES:
            raise LaunchError(f"unknown node {self.node!r}; nodes are {list(NODES)}")
        args = [sys.executable, "-m", f"lfd_nodes.nodes.{self.node}", "--ros-args"]
        if rig and config_path(rig):
            args += ["--params-file", str(config_path(rig))]
        if self.name:
            args += ["-r", f"__node:={self.name}"]
        if self.namespace:
            args += ["-r", f"__ns:={self.namespace}"]
        for a, b in self.remaps.items():
            args += ["-r", f"{a}:={b}"]
        params = dict(self.params)
        if self.node not in CLOCK_OWNERS:
            params.setdefault("use_sim_time", True)  # DESIGN.md §3: sim time everywhere
        for k, v in params.items():
            args += ["-p", _param_arg(k, v)]
        return args


class Graph:
    """A set of node processes sharing one ROS_DOMAIN_ID; a context manager."""

    def __init__(self, rig: str | None = None, *, domain_id: int | None = None,
                 log_dir: str | os.PathLike | None = None, env: dict | None = None,
                 discovery_range: str | None = None, static_peers=None, transports: str | None = None):
        self.rig = rig
        self.env = dict(os.environ if env is None else env)
        check_security_env(self.env)
        self.env.update(discovery_env(self.env, discovery_range=discovery_range,
                                      static_peers=static_peers, transports=transports))
        if domain_id is not None:
            self.env["ROS_DOMAIN_ID"] = str(check_domain_id(domain_id))
        else:
            domain_id_from_env(self.env)   # a bad ROS_DOMAIN_ID stops here, before any node starts
        self.env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
        self.env["PYTHONUNBUFFERED"] = "1"
        self.log_dir = Path(log_dir) if log_dir else None
        self.procs: dict[str, subprocess.Popen] = {}
        self._logs = {}

    def start(self, spec: NodeSpec) -> subprocess.Popen:
        name = spec.name or spec.node
        if name in self.procs:
            raise LaunchError(f"a node named {name!r} is already running in this graph")
        out = None
        if self.log_dir:
            self.log_dir.mkdir(parents=True, exist_ok=True)
            out = open(self.log_dir / f"{name}.log", "wb")
            self._logs[name] = out
        proc = subprocess.Popen(spec.argv(self.rig), env=self.env, stdout=out,
                                stderr=subprocess.STDOUT if out else None,
                                start_new_session=True)
        self.procs[name] = proc
        return proc

    def alive(self, name: str) -> bool:
        return self.procs[name].poll() is None

    def wait(self, name: str, timeout: float | None = None) -> int:
        """Wait for one node to exit; returns its exit code."""
        return self.procs[name].wait(timeout=timeout)

    def check_running(self) -> None:
        """Raise LaunchError naming any node that has exited with an error."""
        for name, p in self.procs.items():
            rc = p.poll()
            if rc not in (None, 0):
                raise LaunchError(f"node {name} exited with code {rc}" + self._tail(name))

    def _tail(self, name: str, n: int = 15) -> str:
        if not self.log_dir:
            return ""
        path = self.log_dir / f"{name}.log"
        try:
            lines = path.read_text(errors="replace").splitlines()[-n:]
        except OSError:
            return ""
        return "; last lines of its log:\n  " + "\n  ".join(lines)

    def stop(self, name: str | None = None, timeout: float = 10.0) -> dict:
        """Stop one node (or all, in reverse start order): SIGINT, SIGTERM, SIGKILL."""
        names = [name] if name else list(reversed(self.procs))
        codes = {}
        for n in names:
            p = self.procs.get(n)
            if p is None:
                continue
            for sig, wait_s in ((signal.SIGINT, timeout), (signal.SIGTERM, 3.0), (signal.SIGKILL, 3.0)):
                if p.poll() is not None:
                    break
                try:
                    os.killpg(p.pid, sig)
                except ProcessLookupError:
                    break
                try:
                    p.wait(timeout=wait_s)
                except subprocess.TimeoutExpired:
                    continue
            codes[n] = p.wait()
            log = self._logs.pop(n, None)
            if log:
                log.close()
            del self.procs[n]
        return codes

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()
        return False


def main(argv=None) -> int:
    """``python -m lfd_nodes.launch --check-security``: exit 2 with the reason
    if the environment asks for DDS security (scripts/env.sh runs it)."""
    import argparse

    ap = argparse.ArgumentParser(description="environment checks for lfd_nodes launches")
    ap.add_argument("--check-security", action="store_true", required=True)
    ap.parse_args(argv)
    try:
        check_security_env(os.environ)
    except LaunchError as e:
        print(f"lfd_nodes: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
