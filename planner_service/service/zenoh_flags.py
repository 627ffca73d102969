"""The zenoh session flags every program takes, spelled one way (after zenoh-python's examples):

    --mode {peer,client,router}   --listen ENDPOINT   --connect ENDPOINT
    --config FILE.json5           --cfg KEY:VALUE     --scouting

``add_session_flags`` adds them to a parser; ``session_settings`` turns the parsed flags into the
:class:`~planner_service.service.zenoh_config.SessionSettings` a program opens its session with.
``renamed_flags`` keeps spellings of an older release working for one more, with a warning.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Mapping, Sequence

from planner_service.service.zenoh_config import DEFAULT_ENDPOINT, MODES, SessionSettings

# The flags of an older release that a program still takes, and what each is now.
OLD_SPELLINGS = {"--zenoh-mode": "--mode"}


def add_session_flags(p: argparse.ArgumentParser, default_mode: str = "client", *, modes: Sequence[str] = MODES,
                      listen: bool = True, serves: bool = False) -> None:
    """``serves``: the program listens on the default endpoint unless told otherwise (serve,
    router); ``modes``: the modes it may run in (none: it always runs in ``default_mode``)."""
    g = p.add_argument_group("zenoh session")
    if modes:
        g.add_argument("--mode", choices=modes, help=f"zenoh mode (default: the --config file's, else {default_mode})")
    else:
        p.set_defaults(mode=None)
    if listen:
        where = f"default: {DEFAULT_ENDPOINT} unless a client" if serves else "default: none"
        g.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                       help=f"an endpoint to listen on, repeatable ({where})")
    else:
        p.set_defaults(listen=[])
    g.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help=f"an endpoint to connect to, repeatable (a client's default: {DEFAULT_ENDPOINT})")
    g.add_argument("--config", metavar="FILE.json5", help="a zenoh configuration file (the flags override it), "
                                                          "e.g. docker/zenoh-secure-client.json5")
    g.add_argument("--cfg", action="append", default=[], metavar="KEY:VALUE",
                   help='a zenoh setting, VALUE in JSON5, repeatable (applied last), e.g. '
                        'transport/auth/usrpwd/user:"planner"')
    g.add_argument("--scouting", action="store_true", help="turn on multicast scouting (off by default)")
    p.set_defaults(zenoh_default_mode=default_mode, zenoh_serves=serves)


def session_settings(args: argparse.Namespace) -> SessionSettings:
    return SessionSettings(mode=args.mode, listen=tuple(args.listen), connect=tuple(args.connect),
                           config_file=args.config, overrides=tuple(args.cfg), multicast_scouting=args.scouting,
                           default_mode=args.zenoh_default_mode, serves=args.zenoh_serves)


def renamed_flags(argv: Sequence[str], prog: str, renames: Mapping[str, str] = OLD_SPELLINGS) -> list[str]:
    """``argv`` with each old flag (``--old`` or ``--old=VALUE``) written the new way, saying so
    on stderr once per flag."""
    out, warned = [], set()
    for arg in argv:
        flag, eq, value = arg.partition("=")
        if flag in renames:
            if flag not in warned:
                print(f"{prog}: {flag} is deprecated and will go in the next release: use {renames[flag]}",
                      file=sys.stderr)
                warned.add(flag)
            arg = renames[flag] + eq + value
        out.append(arg)
    return out
