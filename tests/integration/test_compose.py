"""docker-compose.yml: its wiring, its validity for Compose, and its command lines run as local
processes without Docker (the router replaced by the embedded Python router on loopback, as in
docker-compose.local.yml), access control included: the `acl` service writes the credentials,
the router enforces them, every client logs in with its own."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
import time
import tomllib
import urllib.request
from collections.abc import Mapping
from importlib.metadata import version
from pathlib import Path
from typing import Any

import pytest
import yaml

from swarm.acl import run_grants, write_acl
from swarm.app.cli import build_parser
from swarm.app.launcher import free_tcp_port
from swarm.keys import Keys
from swarm.metrics import summarize
from swarm.record import read_record
from swarm.scenario import load_scenario
from swarm.session import SessionError, client_config, open_session
from tests.integration.procs import ENV, Proc, endpoint, processes

ROOT = Path(__file__).resolve().parents[2]
COMPOSE = ROOT / "docker-compose.yml"
LOCAL = ROOT / "docker-compose.local.yml"
HEALTHCHECK = ROOT / "docker" / "healthcheck.py"
ROUTER_EP = "tcp/router:7447"  # what every client connects to inside the compose network
ROUTER_LISTEN = "tcp/0.0.0.0:7447"
ACL_DIR = "/data/acl"  # the credentials volume, where every service mounts it
CLIENTS = ("world", "agent", "dashboard")

# Compose's variable syntax: $$ (a literal $), ${VAR}, ${VAR:-default} (unset or empty),
# ${VAR-default} (unset only) and $VAR.
_VAR = re.compile(r"\$(?:(\$)|\{([A-Za-z_]\w*)(?:(:?-)([^}]*))?\}|([A-Za-z_]\w*))")


def interpolate(value: Any, env: Mapping[str, str]) -> Any:
    """Substitute variables in every string of a loaded compose document, as Compose does."""
    if isinstance(value, str):

        def sub(m: re.Match[str]) -> str:
            if m.group(1):
                return "$"
            name, op, default = m.group(2) or m.group(5), m.group(3), m.group(4)
            got = env.get(name)
            if (op == ":-" and not got) or (op == "-" and got is None):
                return default
            return got or ""

        return _VAR.sub(sub, value)
    if isinstance(value, list):
        return [interpolate(v, env) for v in value]
    if isinstance(value, dict):
        return {k: interpolate(v, env) for k, v in value.items()}
    return value


def load_compose(*files: Path, env: Mapping[str, str] | None = None) -> dict[str, Any]:
    """The services of these compose files, later files overriding earlier ones key by key
    (enough for our override: scalars and lists replace, mappings merge), interpolated."""
    services: dict[str, dict[str, Any]] = {}
    for f in files or (COMPOSE,):
        doc = yaml.safe_load(f.read_text())
        for name, spec in doc["services"].items():
            merged = services.setdefault(name, {})
            for key, value in spec.items():
                if isinstance(value, dict) and isinstance(merged.get(key), dict):
                    merged[key] = {**merged[key], **value}
                else:
                    merged[key] = value
    return interpolate(services, env or {})


def _parses(cmd: list[str], acl: Path) -> None:
    """A service's command line parses (argparse exits otherwise), its credentials files read
    from ``acl`` in place of the container's volume."""
    build_parser().parse_args([a.replace(ACL_DIR, str(acl)) for a in cmd[1:]])


@pytest.fixture
def acl(tmp_path: Path) -> Path:
    """Credentials for circle, as the `acl` service writes them."""
    write_acl(tmp_path / "acl", run_grants(Keys(), 5, hardware=True), listen=[ROUTER_LISTEN])
    return tmp_path / "acl"


def _flag(cmd: list[str], name: str) -> str:
    assert name in cmd, f"{name} missing from {cmd}"
    return cmd[cmd.index(name) + 1]


def _environment(spec: Mapping[str, Any]) -> dict[str, str]:
    env = spec.get("environment") or {}
    if isinstance(env, list):  # the KEY=VALUE list form
        env = dict(item.split("=", 1) for item in env)
    return {k: str(v) for k, v in env.items()}


# --- (a) the file itself ----------------------------------------------------------------------
def test_services_ports_replicas_and_pinned_router(acl: Path) -> None:
    s = load_compose()
    assert set(s) == {"acl", "router", "world", "agent", "dashboard"}
    for name, spec in s.items():
        assert spec["init"] is True, name  # Python as PID 1 would ignore SIGTERM
        assert spec.get("restart") in ("on-failure", "unless-stopped", "always"), name
        if name != "acl":  # a one-shot: nothing to watch
            assert spec["healthcheck"]["test"][0] in ("CMD", "CMD-SHELL"), name

    # The router: the zenohd release of the Python package we pin, on 7447, no multicast.
    pinned = version("eclipse-zenoh")
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert f"eclipse-zenoh=={pinned}" in pyproject["project"]["dependencies"]
    router = s["router"]
    assert router["image"] == f"eclipse/zenoh:{pinned}"
    assert _flag(router["command"], "--listen") == ROUTER_LISTEN
    assert "--no-multicast-scouting" in router["command"]
    assert "7447:7447" in router["ports"]

    # Every client connects to the router, with a timeout that waits for it to come up.
    for name in CLIENTS:
        cmd = s[name]["command"]
        assert cmd[0] == "swarm", name
        assert _flag(cmd, "--connect") == ROUTER_EP, name
        assert int(_flag(cmd, "--connect-timeout-ms")) >= 10_000, name
        _parses(cmd, acl)
        if name != "agent":  # the agents run the slim image, built from the same Dockerfile
            assert s[name]["image"] == s["world"]["image"]
        assert s[name]["build"]["dockerfile"] == "docker/Dockerfile", name
    assert s["agent"]["build"]["target"] == "agent"
    assert s["agent"]["image"] != s["world"]["image"]
    world, agent, dash = (s[n]["command"] for n in CLIENTS)
    assert world[:3] == ["swarm", "world", "circle"] and "--realtime" in world
    assert agent[:2] == ["swarm", "agent"] and _flag(agent, "--id") == "auto"

    # One agent per robot by default, and the world waits for exactly those.
    replicas = int(s["agent"]["deploy"]["replicas"])
    assert replicas == len(load_scenario("circle").robots) == 5
    assert int(_flag(world, "--wait-for")) == replicas

    # The dashboard serves the web viewer on published ports, the same numbers inside and out.
    assert dash[:3] == ["swarm", "dashboard", "circle"] and "--serve-web" in dash
    web, grpc = _flag(dash, "--web-port"), _flag(dash, "--grpc-port")
    assert s["dashboard"]["ports"] == [f"{web}:{web}", f"{grpc}:{grpc}"]
    assert (web, grpc) == ("9090", "9877")


def test_access_control_is_on_by_default(acl: Path) -> None:
    """The router listens beyond loopback (published 7447): the one-shot `acl` writes the
    scenario's credentials into the shared volume before anyone starts, the router enforces
    them, and every client logs in with its own (the agents each take a free agent-K.json)."""
    s = load_compose()
    acl_cmd = s["acl"]["command"]
    assert acl_cmd[:3] == ["swarm", "acl", "circle"] and "--keep" in acl_cmd
    assert _flag(acl_cmd, "--out") == ACL_DIR and _flag(acl_cmd, "--listen") == ROUTER_LISTEN
    _parses(acl_cmd, acl)
    assert s["acl"]["volumes"] == [f"acl:{ACL_DIR}"]  # the only writer
    router = s["router"]
    assert _flag(router["command"], "--config") == f"{ACL_DIR}/router.json5"
    assert router["working_dir"] == ACL_DIR  # zenohd opens credentials.txt from its cwd
    done = {"condition": "service_completed_successfully"}
    for name in ("router", *CLIENTS):
        assert f"acl:{ACL_DIR}:ro" in s[name]["volumes"], name
        assert s[name]["depends_on"]["acl"] == done, name
    world, agent, dash = (s[n]["command"] for n in CLIENTS)
    assert _flag(world, "--credentials") == f"{ACL_DIR}/world.json"
    assert _flag(dash, "--credentials") == f"{ACL_DIR}/dashboard.json"
    assert _flag(agent, "--credentials-dir") == ACL_DIR
    assert "--insecure-open" not in " ".join(str(v) for spec in s.values() for v in spec["command"])
    assert "acl" in yaml.safe_load(COMPOSE.read_text())["volumes"]


def test_environment_variables_drive_the_deployment() -> None:
    s = load_compose(env={"SCENARIO": "circle10", "AGENTS": "10", "ROUTER": "tcp/lab-pc:7447"})
    assert int(s["agent"]["deploy"]["replicas"]) == 10
    assert _flag(s["world"]["command"], "--wait-for") == "10"
    assert s["world"]["command"][2] == "circle10"
    assert s["dashboard"]["command"][2] == "circle10"
    for name in CLIENTS:
        assert _flag(s[name]["command"], "--connect") == "tcp/lab-pc:7447"
    s = load_compose(env={"DASHBOARD_WEB_PORT": "8080", "DASHBOARD_GRPC_PORT": "8081"})
    assert s["dashboard"]["ports"] == ["8080:8080", "8081:8081"]
    assert s["dashboard"]["healthcheck"]["test"][-4:] == [
        *("--listening", "8080"),
        *("--listening", "8081"),
    ]


def test_local_override_runs_our_router(acl: Path) -> None:
    s = load_compose(COMPOSE, LOCAL)
    router = s["router"]
    assert router["image"] == s["world"]["image"]
    assert router["command"] == ["swarm", "router", "--acl", ACL_DIR, "--listen", ROUTER_LISTEN]
    _parses(router["command"], acl)
    assert router["depends_on"]["acl"] == {"condition": "service_completed_successfully"}
    assert router["healthcheck"]["test"] == ["CMD", "swarm-healthcheck", "--listening", "7447"]
    assert router["init"] is True and "7447:7447" in router["ports"]


def test_world_gives_up_on_a_missing_router_after_its_connect_timeout(tmp_path: Path) -> None:
    """--connect-timeout-ms, which the compose world uses to wait for the router, is honoured."""
    t0 = time.monotonic()
    r = subprocess.run(
        [
            *(sys.executable, "-m", "swarm", "world", "circle", "--realtime"),
            *("--connect", endpoint(), "--connect-timeout-ms", "1000"),
            *("--out", str(tmp_path / "run")),
        ],
        capture_output=True,
        text=True,
        timeout=60,
        env=ENV,
        check=False,
    )
    assert r.returncode == 3, r.stderr
    assert "cannot open a Zenoh client session" in r.stderr
    assert time.monotonic() - t0 < 15  # 1 s of timeout + start-up on a loaded machine


# --- (b) Compose's own validation -------------------------------------------------------------
@pytest.mark.skipif(shutil.which("docker-compose") is None, reason="docker-compose not installed")
@pytest.mark.parametrize("files", [(COMPOSE,), (COMPOSE, LOCAL)], ids=["base", "local"])
def test_docker_compose_config(files: tuple[Path, ...]) -> None:
    clean = {k: v for k, v in ENV.items() if k not in ("SCENARIO", "AGENTS", "ROUTER")}
    args = ["docker-compose", *(a for f in files for a in ("-f", str(f))), "config"]
    r = subprocess.run([*args, "-q"], capture_output=True, text=True, env=clean, check=False)
    assert r.returncode == 0, r.stderr
    # Compose's interpolation agrees with ours, types included.
    r = subprocess.run(
        args, capture_output=True, text=True, env={**clean, "AGENTS": "3"}, check=True
    )
    resolved = yaml.safe_load(r.stdout)["services"]
    ours = load_compose(*files, env={"AGENTS": "3"})
    assert resolved["agent"]["deploy"]["replicas"] == 3
    for name in ours:
        assert resolved[name]["command"] == ours[name]["command"], name
        if "healthcheck" in ours[name]:
            assert resolved[name]["healthcheck"]["test"] == ours[name]["healthcheck"]["test"]
        # Compose 1.29 keeps the start conditions (the credentials exist before anyone starts).
        assert resolved[name].get("depends_on") == ours[name].get("depends_on"), name


# --- the healthcheck script -------------------------------------------------------------------
def _healthcheck(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, str(HEALTHCHECK), *args],
        capture_output=True,
        text=True,
        timeout=30,
        env=ENV,
        check=False,
    )


def test_healthcheck_reads_the_socket_table(tmp_path: Path) -> None:
    ep = endpoint()
    port = int(ep.rsplit(":", 1)[1])
    with processes(tmp_path) as procs:
        router = Proc("router", ["-m", "swarm", "router", "--listen", ep], tmp_path)
        procs.append(router)
        router.wait_log("listening on")
        assert _healthcheck("--listening", str(port)).returncode == 0
        r = _healthcheck("--connected", ep)
        assert r.returncode == 1 and f"no established TCP connection to port {port}" in r.stderr
        with open_session(client_config([ep])):
            assert _healthcheck("--connected", ep, "--listening", str(port)).returncode == 0
    r = _healthcheck("--listening", str(free_tcp_port()))
    assert r.returncode == 1 and "nothing listens on TCP port" in r.stderr
    assert _healthcheck("--connected", "router").returncode == 2  # not proto/host:port


# --- (c) the compose topology as local processes ----------------------------------------------
def _argv(cmd: list[str]) -> list[str]:
    """A container command as arguments of this interpreter (the image's PATH has ``swarm`` and
    ``swarm-healthcheck``; here they are ``python -m swarm`` and docker/healthcheck.py)."""
    if cmd[0] == "swarm":
        return ["-m", "swarm", *cmd[1:]]
    if cmd[0] == "swarm-healthcheck":
        return [str(HEALTHCHECK), *cmd[1:]]
    raise AssertionError(f"not one of our commands: {cmd}")


@pytest.mark.timeout(300)
def test_compose_topology_runs_the_scenario_without_docker(tmp_path: Path) -> None:
    """Each service's command with its environment, replicas as processes, the router that of
    docker-compose.local.yml on loopback, under the access control the `acl` service writes:
    the swarm completes circle collision-free; one agent more than robots finds every
    agent-K.json held (exit 4, Docker's standby); a client without credentials cannot connect."""
    web, grpc = free_tcp_port(), free_tcp_port()
    env = {"DASHBOARD_WEB_PORT": str(web), "DASHBOARD_GRPC_PORT": str(grpc)}
    s = load_compose(COMPOSE, LOCAL, env=env)
    ep = endpoint()
    acl = tmp_path / "acl"

    def local(cmd: list[str]) -> list[str]:
        swaps = ((ROUTER_EP, ep), (ROUTER_LISTEN, ep), (ACL_DIR, str(acl)))
        out = []
        for a in cmd:
            for container, here in swaps:
                a = a.replace(container, here)
            out.append(a)
        return out

    # The one-shot first (compose: the others depend on its successful completion).
    r = subprocess.run(
        [sys.executable, *_argv(local(s["acl"]["command"]))],
        capture_output=True,
        text=True,
        timeout=60,
        env=ENV,
        check=False,
    )
    assert r.returncode == 0, r.stderr
    assert {p.name for p in acl.glob("agent-*.json")} == {f"agent-{k}.json" for k in range(5)}
    assert all(p.stat().st_mode & 0o777 == 0o600 for p in acl.iterdir())
    replicas = int(s["agent"]["deploy"]["replicas"])
    with processes(tmp_path) as procs:

        def start(name: str, service: str) -> Proc:
            spec = s[service]
            env = {**ENV, **_environment(spec)}
            p = Proc(name, _argv(local(spec["command"])), tmp_path, env=env, cwd=tmp_path)
            procs.append(p)
            return p

        router = start("router", "router")
        router.wait_log("listening on", timeout_s=60)
        dashboard = start("dashboard", "dashboard")
        world = start("world", "world")
        agents = [start(f"agent.{i + 1}", "agent") for i in range(replicas)]
        world.wait_log("run_started", timeout_s=150)
        standby = start("standby", "agent")  # --scale agent=6
        assert standby.popen.wait(timeout=60) == 4, standby.log()[-2000:]
        assert "is held by a running agent" in standby.log()
        intruder = Proc(
            "intruder",
            ["-m", "swarm", "agent", "--connect", ep, "--connect-timeout-ms", "2000"],
            tmp_path,
        )
        procs.append(intruder)
        assert intruder.popen.wait(timeout=60) == 3, intruder.log()[-2000:]
        dashboard.wait_log(f"dashboard: open http://localhost:{web}/?url=", timeout_s=60)
        # The healthchecks people's containers run, on the same processes.
        for service in CLIENTS:
            test = s[service]["healthcheck"]["test"]
            assert test[0] == "CMD", service
            r = subprocess.run(
                [sys.executable, *_argv(local(test[1:]))],
                capture_output=True,
                text=True,
                timeout=30,
                env=ENV,
                check=False,
            )
            assert r.returncode == 0, f"{service}: {r.stderr}"
        with urllib.request.urlopen(f"http://127.0.0.1:{web}/", timeout=10) as page:
            assert page.status == 200  # the web viewer is served on its (published) port
        assert world.popen.wait(timeout=180) == 0, world.log()[-3000:]
        for a in agents:
            assert a.popen.poll() is None, f"{a.name} exited:\n{a.log()[-3000:]}"
        dashboard.wait_log("event run_finished", timeout_s=15.0)  # it took in the last tick
        assert dashboard.stop() == 0, dashboard.log()[-3000:]
    ids = set()
    for a in agents:
        m = re.search(r"driving robot (\d+) of circle", a.log())
        assert m, a.log()[-3000:]
        ids.add(int(m.group(1)))
    assert ids == set(range(replicas))  # ids came from world/join, one robot each

    (run,) = (tmp_path / "runs").glob("circle-world-*")  # the world's default run folder
    summary = summarize(read_record(run))
    assert summary["transport"] == "zenoh-realtime"
    assert (summary["collisions"], summary["reached"]) == (0, replicas), summary
    assert summary["min_separation_m"] > 2 * load_scenario("circle").robot.radius_m
    line = next(x for x in dashboard.log().splitlines() if x.startswith("dashboard summary "))
    frames = json.loads(line[len("dashboard summary ") :])["frames_logged"]
    assert len(frames) == replicas and min(frames.values()) > 0


# --- (d) opt-in: the real thing on a running Docker engine -------------------------------------
def _docker_engine() -> str | None:
    """Why the real-engine test cannot run here, or None when it can."""
    if shutil.which("docker") is None or shutil.which("docker-compose") is None:
        return "docker or docker-compose not installed"
    try:
        info = subprocess.run(["docker", "info"], capture_output=True, text=True, timeout=10)
    except subprocess.TimeoutExpired:
        return "docker info timed out"
    if info.returncode != 0:
        return "no Docker engine running (start dockerd to run it)"
    for name in (REAL_IMAGE, REAL_AGENT_IMAGE):
        image = subprocess.run(["docker", "image", "inspect", name], capture_output=True)
        if image.returncode != 0:
            return f"image {name} not built (docker-compose build, README 'Docker compose')"
    return None


REAL_IMAGE = "safeswarm:latest"  # docker-compose.yml's SWARM_IMAGE default
REAL_AGENT_IMAGE = "safeswarm-agent:latest"  # and its SWARM_AGENT_IMAGE default
REAL_ENV = {**ENV, "SWARM_IMAGE": REAL_IMAGE, "SWARM_AGENT_IMAGE": REAL_AGENT_IMAGE}


@pytest.mark.docker
@pytest.mark.timeout(400)
def test_real_compose_up(tmp_path: Path) -> None:
    """`docker-compose -f docker-compose.yml -f docker-compose.local.yml up` on a real engine:
    acl first, the router refusing a client without credentials, five agents on five different
    robots, a sixth refused (exit 4), 0 collisions and 5/5 reached in the world's summary.json,
    `down` in seconds. The image must be built already (this test does not reach a registry)."""
    if why := _docker_engine():
        pytest.skip(why)
    project = f"sstest{time.time_ns() % 10**9}"
    compose = ["docker-compose", "-p", project, "-f", str(COMPOSE), "-f", str(LOCAL)]
    env = REAL_ENV

    def dc(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [*compose, *args], capture_output=True, text=True, timeout=timeout, env=env
        )

    try:
        # The named services only: Compose 1.29's --abort-on-container-exit would otherwise
        # stop everything when the one-shot acl exits.
        up = subprocess.Popen(
            [*compose, "up", "--no-build", "--exit-code-from", "world", "world", "agent"],
            stdout=(tmp_path / "up.log").open("w"),
            stderr=subprocess.STDOUT,
            env=env,
        )
        deadline = time.monotonic() + 120
        while "run_started" not in dc("logs", "--no-color", "world").stdout:
            assert up.poll() is None and time.monotonic() < deadline, (
                tmp_path / "up.log"
            ).read_text()
            time.sleep(1)

        def inspect(name: str, fmt: str) -> str:
            got = subprocess.run(
                ["docker", "inspect", "-f", fmt, f"{project}_{name}_1"],
                capture_output=True,
                text=True,
                check=True,
            )
            return got.stdout.strip()

        def when(name: str, field: str) -> tuple[str, str]:
            """A container's state time, RFC 3339 with up to 9 fraction digits, as (seconds,
            nanoseconds padded) so that it compares in order."""
            whole, _, frac = inspect(name, "{{.State." + field + "}}").rstrip("Z").partition(".")
            return whole, frac.ljust(9, "0")

        # The one-shot ran first (`run agent` below starts it again, so look now).
        assert inspect("acl", "{{.State.ExitCode}}") == "0"
        assert when("acl", "FinishedAt") <= when("router", "StartedAt")
        # No credentials: the router (port 7447, published) refuses the session.
        with pytest.raises(SessionError):
            open_session(client_config(["tcp/127.0.0.1:7447"], timeout_ms=3000))
        extra = dc("run", "--rm", "agent", timeout=90)
        assert extra.returncode == 4, extra.stdout + extra.stderr
        assert "every agent-K.json in /data/acl is held" in extra.stderr
        assert up.wait(timeout=120) == 0, (tmp_path / "up.log").read_text()

        robots = re.findall(
            r"driving robot (\d+) of circle", dc("logs", "--no-color", "agent").stdout
        )
        assert sorted(robots) == ["0", "1", "2", "3", "4"]
        got = subprocess.run(
            [
                "docker",
                "run",
                "--rm",
                "-v",
                f"{project}_runs:/data/runs",
                REAL_IMAGE,
                "sh",
                "-c",
                "cat /data/runs/*/summary.json",
            ],
            capture_output=True,
            text=True,
            check=True,
            timeout=60,
        )
        summary = json.loads(got.stdout)
        assert (summary["collisions"], summary["reached"]) == (0, 5)
    finally:
        start = time.monotonic()
        down = dc("down", "-v", "--remove-orphans", timeout=60)
        took = time.monotonic() - start
        if up.poll() is None:  # a failed assertion above left it attached
            up.kill()
    assert down.returncode == 0, down.stderr
    assert took < 20, f"docker-compose down took {took:.1f} s"  # init: true forwards SIGTERM


@pytest.mark.docker
@pytest.mark.timeout(300)
def test_real_compose_restarts_a_crashed_agent_not_a_stopped_one() -> None:
    """The README's restart claim, on a real engine: an agent container whose process dies on
    its own (here SIGKILL from the host, exit 137: what the kernel's OOM killer does; a crash
    exits 1 the same way) is restarted by Docker (restart: on-failure) and drives its robot
    again; one stopped by the user (`docker kill`; `docker stop` alike) stays stopped —
    Docker's rule for a container stopped by hand."""
    if why := _docker_engine():
        pytest.skip(why)
    project = f"sstest{time.time_ns() % 10**9}"
    compose = ["docker-compose", "-p", project, "-f", str(COMPOSE), "-f", str(LOCAL)]
    env = {**REAL_ENV, "SCENARIO": "headon", "AGENTS": "2"}

    def dc(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [*compose, *args], capture_output=True, text=True, timeout=timeout, env=env
        )

    def state(n: int, field: str) -> str:
        """A field of the container's inspect (``State.Status``, ``RestartCount``)."""
        got = subprocess.run(
            ["docker", "inspect", "-f", "{{." + field + "}}", f"{project}_agent_{n}"],
            capture_output=True,
            text=True,
            check=True,
        )
        return got.stdout.strip()

    def wait(what: str, predicate: Any, timeout_s: float = 90.0) -> None:
        deadline = time.monotonic() + timeout_s
        while not predicate():
            assert time.monotonic() < deadline, f"{what} within {timeout_s} s"
            time.sleep(0.5)

    try:
        up = dc("up", "-d", "--no-build", "world", "agent")
        assert up.returncode == 0, up.stderr
        wait("two agents driving", lambda: dc("logs", "agent").stdout.count("driving robot") == 2)
        # A crash: the agent's process (docker-init's child) killed from the host.
        init_pid = state(1, "State.Pid")
        children = Path(f"/proc/{init_pid}/task/{init_pid}/children").read_text().split()
        assert children, "docker-init has no child process"
        subprocess.run(["kill", "-KILL", children[0]], check=True)
        wait("the crashed agent restarted", lambda: int(state(1, "RestartCount") or 0) >= 1)
        wait("it drives again", lambda: dc("logs", "agent").stdout.count("driving robot") >= 3)
        assert state(1, "State.Running") == "true"
        # Stopped by the user: Docker does not restart it.
        subprocess.run(["docker", "kill", f"{project}_agent_2"], check=True, capture_output=True)
        time.sleep(10.0)  # Docker's first restart delay is 100 ms: a restart would have come
        assert (state(2, "State.Status"), state(2, "RestartCount")) == ("exited", "0")
    finally:
        dc("down", "-v", "--remove-orphans", timeout=60)
