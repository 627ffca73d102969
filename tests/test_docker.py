"""docker/ cannot be built here (no Docker engine); check what can be checked: the files parse and
every command they run is one this project's command line accepts."""

from __future__ import annotations

import re
import shlex

import yaml

from planner_service.cli import build_parser
from tests.conftest import REPO

DOCKER = REPO / "docker"


def dockerfile() -> str:
    return (DOCKER / "Dockerfile").read_text()


def test_every_copied_path_exists():
    for line in dockerfile().splitlines():
        if line.startswith("COPY "):
            for source in line.split()[1:-1]:
                assert (REPO / source).exists(), source


def test_the_image_runs_our_console_script_as_a_non_root_user():
    text = dockerfile()
    assert 'ENTRYPOINT ["planner-service"]' in text
    assert re.search(r"^USER planner$", text, re.M)
    assert 'planner-service = "planner_service.cli:main"' in (REPO / "pyproject.toml").read_text()
    default = yaml.safe_load(re.search(r"^CMD (.*)$", text, re.M).group(1))
    build_parser().parse_args(default)


def test_the_health_check_is_a_valid_query():
    check = re.search(r"CMD (planner-service query .*?) \|\| exit 1", dockerfile(), re.S).group(1)
    words = shlex.split(check.replace("\\\n", " ").replace('"$(cat /tmp/planner-instance)"', "abc"))
    args = build_parser().parse_args([w.replace("${PLANNER_CONNECT:-tcp/127.0.0.1:7447}", "tcp/127.0.0.1:7447")
                                      for w in words[1:]])
    assert args.command == "query" and args.query == "health" and args.instance == "abc"


def parse_command(command: list[str]):
    from clients import controller, sim

    robot = {"sim": sim.build_parser, "controller": controller.build_parser}
    if command[0] in robot:
        return command[0], robot[command[0]]().parse_args(command[1:])
    args = build_parser().parse_args(command)
    return args.command, args


def test_compose_services_run_commands_that_exist():
    compose = yaml.safe_load((DOCKER / "compose.yaml").read_text())
    services = compose["services"]
    assert set(services) == {"router", "planner-a", "planner-b", "sim", "controller"}
    for name, service in services.items():
        command, args = parse_command(service["command"])
        assert command == ("serve" if name.startswith("planner") else name)
        if name != "router":
            assert args.connect == ["tcp/router:7447"], name
    stores = [services[p]["volumes"][0].split(":") for p in ("planner-a", "planner-b")]
    assert stores[0][0] != stores[1][0] and set(compose["volumes"]) == {"store-a", "store-b"}, "a store each"
    for name, (_, mount) in zip(("planner-a", "planner-b"), stores):
        assert parse_command(services[name].get("command", services["planner-a"]["command"]))[1].store == mount
    assert services["controller"]["volumes"] == ["./out:/data"]
