"""One way to start every program: the same zenoh flags everywhere, settings as data, one-line
errors. The configurations are checked as zenoh itself reads them (``zenoh.Config``)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from clients import controller, mapper, sim
from clients.slam import node as slam_node
from planner_service import cli
from planner_service.service.zenoh_config import DEFAULT_ENDPOINT, SessionSettings
from planner_service.service.zenoh_flags import session_settings
from tests.conftest import REPO

CLIENT_PROFILE = REPO / "docker" / "zenoh-secure-client.json5"
PARSERS = {"serve": lambda: cli.build_parser(), "sim": sim.build_parser, "controller": controller.build_parser,
           "mapper": mapper.build_parser, "slam": slam_node.build_parser}
REQUIRED = {"serve": ["serve"], "sim": ["--map", "door", "--pose", "1", "1.5", "0"],
            "controller": ["--map", "door", "--goal", "5", "1.5"],
            "mapper": ["--name", "m", "--size", "6", "6", "--origin", "0", "0"],
            "slam": ["--name", "m", "--size", "6", "6", "--origin", "0", "0"]}


def read(config, key):
    return json.loads(config.get_json(key))


@pytest.mark.parametrize("program", sorted(PARSERS))
def test_every_program_takes_the_same_session_flags(program, tmp_path):
    flags = ["--mode", "client", "--connect", "tls/127.0.0.1:1234", "--config", str(CLIENT_PROFILE),
             "--cfg", 'transport/auth/usrpwd/user:"robot"', "--cfg", "connect/timeout_ms:2000"]
    args = PARSERS[program]().parse_args(REQUIRED[program] + flags)
    config = session_settings(args).config()
    assert read(config, "mode") == "client"
    assert read(config, "connect/endpoints") == ["tls/127.0.0.1:1234"]  # the flag replaces the file's
    assert read(config, "transport/auth/usrpwd/user") == "robot"  # --cfg applied last
    assert read(config, "transport/link/tls/root_ca_certificate") == "/etc/planner-service/tls/ca.pem"  # the file's
    assert read(config, "scouting/multicast/enabled") is False


def test_a_config_file_gives_the_mode_and_endpoints_unless_a_flag_does():
    from_file = SessionSettings(config_file=str(CLIENT_PROFILE), default_mode="peer").config()
    assert read(from_file, "mode") == "client" and read(from_file, "connect/endpoints") == ["tls/router:7447"]
    flagged = SessionSettings(mode="peer", config_file=str(CLIENT_PROFILE)).config()
    assert read(flagged, "mode") == "peer"


def test_defaults_a_client_connects_to_the_default_endpoint_and_a_server_listens_there():
    assert read(SessionSettings().config(), "connect/endpoints") == [DEFAULT_ENDPOINT]
    serving = SessionSettings(default_mode="peer", serves=True).config()
    assert read(serving, "listen/endpoints") == [DEFAULT_ENDPOINT]
    assert read(SessionSettings(mode="client", serves=True).config(), "listen/endpoints") == []


@pytest.mark.parametrize("settings, words", [
    (SessionSettings(overrides=("no-colon",)), "KEY:VALUE"),
    (SessionSettings(overrides=("mode:[not json5",)), "--cfg mode:[not json5"),
    (SessionSettings(mode="satellite"), "zenoh mode 'satellite'"),
    (SessionSettings(config_file="/no/such/file.json5"), "/no/such/file.json5"),
])
def test_a_bad_session_setting_is_a_value_error_that_names_it(settings, words):
    with pytest.raises(ValueError, match=words.replace("[", r"\[")):
        settings.config()


def test_the_controllers_old_spellings_still_work_for_one_release_with_a_warning(capsys):
    argv = controller.old_spellings(["--map", "door", "--goal", "5", "1.5", "--mode", "field", "--zenoh-mode", "peer"])
    args = controller.build_parser().parse_args(argv)
    assert args.control == "field" and args.mode == "peer"
    err = capsys.readouterr().err
    assert "--mode path|field is deprecated" in err and "use --control" in err
    assert "--zenoh-mode is deprecated" in err and "use --mode" in err
    equals_form = controller.old_spellings(["--map", "m", "--mode=path"])
    assert controller.build_parser().parse_args(equals_form).control == "path"


def test_the_mappers_old_zenoh_mode_flag_still_works(capsys):
    from planner_service.service.zenoh_flags import renamed_flags

    argv = renamed_flags(REQUIRED["mapper"] + ["--zenoh-mode=peer"], "planner-mapper")
    assert mapper.build_parser().parse_args(argv).mode == "peer"
    assert "planner-mapper: --zenoh-mode is deprecated" in capsys.readouterr().err


def test_controller_settings_refuse_what_cannot_be_driven():
    with pytest.raises(ValueError, match="a goal is needed"):
        controller.ControllerSettings(map="door")
    with pytest.raises(ValueError, match="X Y or X Y YAW"):
        controller.ControllerSettings(map="door", goal=(1.0,))
    with pytest.raises(ValueError, match="control must be one of path, field"):
        controller.ControllerSettings(map="door", goal=(1.0, 2.0), control="wander")


@pytest.mark.parametrize("module, argv, words", [
    ("clients.sim", ["--map", "nowhere", "--pose", "0", "0", "0"], "planner-sim: unknown_map"),
    ("clients.sim", ["--map", "door", "--pose", "0", "0", "0"], "planner-sim: the start pose"),
    ("clients.controller", ["--map", "door", "--goal", "1"], "planner-controller: the goal takes X Y or X Y YAW"),
    ("clients.controller", ["--map", "door", "--goal", "5", "1.5", "--cfg", "oops"], "KEY:VALUE"),
    ("clients.mapper", ["--name", "m", "--size", "0", "6", "--origin", "0", "0"], "must be positive"),
    ("clients.slam.node", ["--name", "m", "--size", "6", "6", "--origin", "0", "0", "--ros2", "satellite"],
     "invalid choice"),
])
def test_a_program_with_a_bad_setting_says_why_in_one_line_and_exits_2(module, argv, words):
    out = subprocess.run([sys.executable, "-m", module, *argv], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2, out.stderr
    assert words in out.stderr and "Traceback" not in out.stderr
