"""The entry of every executable of the suite: Ctrl-C at any moment, during the imports of
a start-up as much as in a long computation, ends the command with one line and exit code
130 (the shell's 128 + SIGINT), never a KeyboardInterrupt traceback, and never a misleading
result (a solver interrupted is "interrupted", not "did not converge").

Each package's ``entry`` module names its executables' ``main`` functions by their module
path; the console scripts point at those (light) functions, so the heavy imports happen
inside the guard.
"""

from __future__ import annotations

import _thread
import importlib
import os
import signal
import sys
import threading
import time
from pathlib import Path

INTERRUPTED = 130  # exit code: 128 + SIGINT
_SIGINTS: list[int] = []  # the SIGINTs this process received under the guard


def interrupted() -> bool:
    """Whether this command was interrupted (a library that caught the KeyboardInterrupt, a
    solver, can ask)."""
    return bool(_SIGINTS)


def run_main(target: str, prog: str) -> int:
    """Import ``module:function`` and run it under the guard; its return value or 130."""
    interrupted = _SIGINTS

    def on_sigint(signum, frame):
        if not interrupted:  # a library that swallows the interrupt (a solver) still ends
            threading.Thread(target=_backstop, args=(prog,), daemon=True).start()
        interrupted.append(signum)
        raise KeyboardInterrupt

    # Until the command installs a handler of its own (the nodes' clean shutdown, the
    # bringup's stop), a SIGINT is recorded and raised here.
    signal.signal(signal.SIGINT, on_sigint)
    default_unraisable = sys.unraisablehook

    def on_unraisable(u):
        # A KeyboardInterrupt raised inside a callback the interpreter cannot propagate from
        # (a weakref's during an import) is swallowed with a traceback: raise it again in the
        # main thread instead, where the guard takes it.
        if u.exc_type is not None and issubclass(u.exc_type, KeyboardInterrupt):
            _thread.interrupt_main()
            return
        default_unraisable(u)

    sys.unraisablehook = on_unraisable
    module, _, func = target.partition(":")
    try:
        # A supervisor starts its children with SIGINT blocked (the interpreter's own start-up
        # cannot take one cleanly): a SIGINT that came meanwhile is delivered here.
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
        code = getattr(importlib.import_module(module), func)()
    except KeyboardInterrupt:
        code = INTERRUPTED
        interrupted.append(signal.SIGINT)
    except SystemExit as e:
        if not interrupted:
            raise
        code = e.code
    if interrupted:
        print(f"{prog}: interrupted", file=sys.stderr, flush=True)
        # What the libraries clean up at exit (a Dask cluster interrupted while starting)
        # may complain about the interrupted state: the one line above says it all.
        sys.stderr = open(os.devnull, "w")
        return INTERRUPTED
    return 0 if code is None else code


BACKSTOP = 5.0  # [s] after a Ctrl-C that the command did not end on


def _backstop(prog: str) -> None:
    time.sleep(BACKSTOP)
    sys.__stderr__.write(f"{prog}: interrupted (ended {BACKSTOP:g} s after Ctrl-C)\n")
    sys.__stderr__.flush()
    os._exit(INTERRUPTED)


def entry_points(targets: dict[str, str]) -> dict:
    """name -> a ``main()`` for the console script ``name`` that runs ``targets[name]``."""

    def make(name: str, target: str):
        def main() -> int:
            prog = Path(sys.argv[0]).name if sys.argv and sys.argv[0] else name
            return run_main(target, prog)

        main.__name__ = name
        main.__doc__ = f"The ``{name}`` executable: {target} under the Ctrl-C guard."
        return main

    return {name: make(name, target) for name, target in targets.items()}
