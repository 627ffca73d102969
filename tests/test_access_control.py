"""The shipped secure profile (docker/zenoh-secure*.json5), as shipped, with real zenoh sessions on
127.0.0.1: TLS, user/password authentication and access control. Certificates are made here."""

from __future__ import annotations

import datetime
import ipaddress
import json
import subprocess
import sys
import threading

import pytest
import zenoh
from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import NameOID

from planner_service.planning.maps import load_map, occupancy_grid
from planner_service.service.client import PlannerClient, PlannerError
from planner_service.service.zenoh_config import make_config
from planner_service.tools.processes import free_port, wait_until
from tests.conftest import CLASSIC, MAPS, REPO

# Its module-scoped fixtures start processes: the whole module runs on one pytest-xdist worker.
pytestmark = pytest.mark.xdist_group("test_access_control")

ROUTER_PROFILE, CLIENT_PROFILE = REPO / "docker" / "zenoh-secure.json5", REPO / "docker" / "zenoh-secure-client.json5"
PASSWORDS = {"service": "service-secret", "planner": "planner-secret", "mapper": "mapper-secret",
             "controller": "controller-secret", "robot": "robot-secret"}


def certificate(subject: str, key, issuer=None, issuer_key=None, ca: bool = False) -> x509.Certificate:
    now = datetime.datetime.now(datetime.UTC)
    builder = (x509.CertificateBuilder()
               .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, subject)]))
               .issuer_name(issuer.subject if issuer else x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, subject)]))
               .public_key(key.public_key()).serial_number(x509.random_serial_number())
               .not_valid_before(now - datetime.timedelta(minutes=5)).not_valid_after(now + datetime.timedelta(days=1))
               .add_extension(x509.BasicConstraints(ca=ca, path_length=None), critical=True))
    if not ca:
        builder = builder.add_extension(x509.SubjectAlternativeName(
            [x509.DNSName("localhost"), x509.IPAddress(ipaddress.ip_address("127.0.0.1"))]), critical=False)
    return builder.sign(issuer_key or key, hashes.SHA256())


@pytest.fixture(scope="module")
def secrets(tmp_path_factory):
    """A CA, the router's certificate signed by it, and the dictionary of users."""
    folder = tmp_path_factory.mktemp("secure")
    ca_key, router_key = ec.generate_private_key(ec.SECP256R1()), ec.generate_private_key(ec.SECP256R1())
    ca = certificate("planner-service test CA", ca_key, ca=True)
    router = certificate("localhost", router_key, issuer=ca, issuer_key=ca_key)
    (folder / "ca.pem").write_bytes(ca.public_bytes(serialization.Encoding.PEM))
    (folder / "router.pem").write_bytes(router.public_bytes(serialization.Encoding.PEM))
    (folder / "router.key").write_bytes(router_key.private_bytes(
        serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8, serialization.NoEncryption()))
    (folder / "credentials.txt").write_text("".join(f"{u}:{p}\n" for u, p in PASSWORDS.items()))
    return folder


def cfg(key: str, value) -> list[str]:
    return ["--cfg", f"{key}:{json.dumps(value)}"]


def client_settings(secrets, user: str | None, password: str | None = None) -> list[str]:
    settings = [f"transport/link/tls/root_ca_certificate:{json.dumps(str(secrets / 'ca.pem'))}"]
    if user:
        settings += [f"transport/auth/usrpwd/user:{json.dumps(user)}",
                     f"transport/auth/usrpwd/password:{json.dumps(password or PASSWORDS[user])}"]
    else:
        settings += ["transport/auth/usrpwd:{}"]
    return settings


def session(secrets, endpoint: str, user: str | None, password: str | None = None) -> zenoh.Session:
    config = make_config(mode="client", connect=[endpoint], config_file=str(CLIENT_PROFILE),
                         settings=client_settings(secrets, user, password) + ["connect/timeout_ms:2000"])
    return zenoh.open(config)


@pytest.fixture(scope="module")
def secured(secrets):
    """The router with the shipped profile on a TLS port, and a --protect-maps service as "service"."""
    from planner_service.tools.processes import Processes

    endpoint = f"tls/127.0.0.1:{free_port()}"
    router_flags = ["--config", str(ROUTER_PROFILE), "--listen", endpoint,
                    *cfg("transport/link/tls/listen_certificate", str(secrets / "router.pem")),
                    *cfg("transport/link/tls/listen_private_key", str(secrets / "router.key")),
                    *cfg("transport/auth/usrpwd/dictionary_file", str(secrets / "credentials.txt"))]
    with Processes() as group:
        group.start("router", *router_flags)
        group.start("serve", *program_flags(secrets, endpoint, "service"), "--workers", "1", "--protect-maps")
        yield endpoint


def program_flags(secrets, endpoint: str, user: str) -> list[str]:
    """How any of our programs joins the secured router as ``user``: the shipped client profile."""
    return ["--mode", "client", "--connect", endpoint, "--config", str(CLIENT_PROFILE),
            *[f for s in client_settings(secrets, user) for f in ("--cfg", s)]]


def client(secrets, endpoint: str, user: str) -> PlannerClient:
    c = PlannerClient(session=session(secrets, endpoint, user), timeout=10)
    c.wait_for_service()
    return c


def door_grid() -> dict:
    door = load_map(MAPS / "door.yaml")
    return occupancy_grid(door.occupancy, door.resolution, door.origin)


def test_a_planner_identity_plans_over_tls(secured, secrets):
    with client(secrets, secured, "planner") as planner:
        assert planner.plan(**{**CLASSIC, "planner": "rrt"}).status == "exact"
        assert "turtlebot3_world" in {m.name for m in planner.maps()}


@pytest.mark.parametrize("user, password", [(None, None), ("planner", "wrong"), ("intruder", "planner-secret")])
def test_without_the_right_credentials_there_is_no_session(secured, secrets, user, password):
    with pytest.raises(zenoh.ZError):
        session(secrets, secured, user, password)


def test_a_planner_identity_cannot_upload_and_the_map_is_unchanged(secured, secrets):
    with client(secrets, secured, "planner") as planner:
        with pytest.raises(PlannerError) as info:  # the router drops the query: nobody answers
            planner.upload_map("from_a_planner", occupancy_grid=door_grid(), timeout=3)
        assert info.value.code == "unavailable"
        assert "from_a_planner" not in {m.name for m in planner.maps()}


def test_the_mapper_uploads_and_planners_then_plan_on_it(secured, secrets):
    with client(secrets, secured, "mapper") as mapper, client(secrets, secured, "planner") as planner:
        assert mapper.upload_map("from_the_mapper", occupancy_grid=door_grid()).width == 120
        reply = planner.plan("from_the_mapper", start=(1.0, 1.5, 0.0), goal=(5.0, 1.5), planner="rrt")
        assert reply.status == "exact"


def test_protected_maps_cannot_be_replaced_even_by_the_mapper(secured, secrets):
    with client(secrets, secured, "mapper") as mapper:
        with pytest.raises(PlannerError) as info:
            mapper.upload_map("turtlebot3_world", occupancy_grid=door_grid())
        assert info.value.code == "invalid_map" and "protected" in info.value.message
        assert mapper.plan(**{**CLASSIC, "planner": "rrt"}).status == "exact", "the bundled map is untouched"


def test_plain_tcp_to_the_tls_port_gets_no_session(secured, secrets):
    plain = make_config(mode="client", connect=[secured.replace("tls/", "tcp/")],
                        settings=client_settings(secrets, "planner")[1:] + ["connect/timeout_ms:2000"])
    with pytest.raises(zenoh.ZError):
        zenoh.open(plain)


def test_the_whole_drive_runs_over_tls_each_program_with_its_own_user(secured, secrets, processes, tmp_path):
    """Router, service, simulator (robot), planner-slam (mapper) and planner-controller
    (controller), each joining as its own user: the controller plans on the service, drives on
    SLAM's pose, commands the robot; SLAM's map reaches the service."""
    processes.start("--map", "turtlebot3_world", "--pose", "-1.5", "-1.5", "0", "--lidar", "--odom-noise",
                    "--seed", "1", *program_flags(secrets, secured, "robot"), module="clients.sim")
    processes.start("--name", "secure_slam", "--size", "6", "6", "--origin", "-3", "-3",
                    *program_flags(secrets, secured, "mapper"), module="clients.slam.node")
    result = tmp_path / "drive.json"
    drive = subprocess.run([sys.executable, "-m", "clients.controller", "--map", "turtlebot3_world", "--goal", "-0.6",
                            "-1.5", "--pose-topic", "slam_pose", "--planner", "rrt", "--timeout", "40",
                            "--result", str(result), *program_flags(secrets, secured, "controller")],
                           capture_output=True, text=True, timeout=90)
    assert drive.returncode == 0, drive.stdout[-1000:] + drive.stderr[-1000:]
    assert json.loads(result.read_text())["summary"]["reached"]
    with client(secrets, secured, "planner") as planner:
        assert wait_until(lambda: "secure_slam" in {m.name for m in planner.maps()}, 20, "SLAM's map uploaded")


def test_only_the_controller_may_command_the_robot(secured, secrets):
    """A planner's cmd_vel is dropped by the router; the controller's, sent after it, arrives."""
    heard, arrived = [], threading.Event()

    def on_cmd(sample):
        heard.append(json.loads(sample.payload.to_bytes()))
        arrived.set()

    with session(secrets, secured, "robot") as robot, session(secrets, secured, "planner") as planner, \
            session(secrets, secured, "controller") as controller:
        robot.declare_subscriber("robot/acl/cmd_vel", on_cmd)
        commander = controller.declare_publisher("robot/acl/cmd_vel")
        intruder = planner.declare_publisher("robot/acl/cmd_vel")
        wait_until(lambda: commander.matching_status.matching, 10, "the robot's subscriber seen by the controller")
        intruder.put(json.dumps({"v": 9.0, "w": 0.0}))
        commander.put(json.dumps({"v": 0.1, "w": 0.0}))
        assert arrived.wait(10)
    assert heard == [{"v": 0.1, "w": 0.0}]


def test_uploads_replicate_between_instances_under_the_acl_and_nobody_else_can_replicate(secured, secrets,
                                                                                         processes):
    from planner_service.service.map_replication import encode_replica

    processes.start("serve", *program_flags(secrets, secured, "service"), "--workers", "1")
    with client(secrets, secured, "mapper") as mapper:
        ids = mapper.wait_for_service(2)
        with session(secrets, secured, "planner") as planner:  # a forged replica, as a planner
            forged = load_map(MAPS / "door.yaml")
            forged.name = "forged"
            planner.put("planner/replication/maps/forged", encode_replica(forged, "99999999999999999999/ff"))
        info = mapper.upload_map("replicated_door", occupancy_grid=door_grid())  # waits for both instances
        assert [mapper.map_info("replicated_door", i).version for i in ids] == [info.version] * 2
        assert "forged" not in {m.name for m in mapper.maps()}
