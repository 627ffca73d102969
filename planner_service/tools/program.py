"""What every command-line program does at its edges: a library error becomes one line and an
exit code, and the program leaves without the noise of interpreter teardown.

Library code raises ``PlanningError`` (a contract code) or ``ValueError`` (a bad setting, a file
that cannot be read); only a program's ``main`` turns them into an exit code, through
:func:`run_program`.
"""

from __future__ import annotations

import atexit
import os
import sys
import traceback
from collections.abc import Callable
from typing import NoReturn

import zenoh

from planner_service.protocol.errors import ErrorCode, PlanningError

EXIT_OK, EXIT_FAILED, EXIT_ERROR, EXIT_INTERRUPTED = 0, 1, 2, 130


class ProgramError(Exception):
    """What a program reports in one line and stops on: a part it started that failed, a
    benchmark that could not run."""


def exit_code(prog: str, body: Callable[[], int]) -> int:
    """Run ``body``; its exit code, or, for an error it raises, the error's after saying it on
    stderr in one line: 1 for ``no_solution``, 2 for any other."""
    try:
        return body()
    except PlanningError as e:
        print(f"{prog}: {e.code.value}: {e.message}", file=sys.stderr)
        return EXIT_FAILED if e.code is ErrorCode.NO_SOLUTION else EXIT_ERROR
    except (ProgramError, ValueError) as e:  # a bad setting: the message says what
        print(f"{prog}: {one_line(e)}", file=sys.stderr)
        return EXIT_ERROR
    except (OSError, zenoh.ZError) as e:  # a file that cannot be read or written, no network
        print(f"{prog}: error: {type(e).__name__}: {one_line(e)}", file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED


def one_line(e: BaseException) -> str:
    return " ".join(str(e).split())[:500]


def run_program(prog: str, body: Callable[[], int]) -> NoReturn:
    """A program's whole run: :func:`exit_code`, then :func:`leave`. Also after a bug (its
    traceback printed): a normal interpreter exit would wait for ever on zenoh's callback threads
    of whatever the bug left declared."""
    try:
        code = exit_code(prog, body)
    except BaseException:  # noqa: BLE001 - a bug: say it, and still leave
        traceback.print_exc()
        code = EXIT_ERROR
    leave(code)


def leave(code: int) -> NoReturn:
    """Exit after the exit handlers (multiprocessing removes its /tmp/pymp-* folders in one),
    without interpreter teardown: there OMPL's bindings would print a "leaked ..." report."""
    atexit._run_exitfuncs()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
