"""The supervisor of a graph's processes: start in order, drive lifecycle nodes, notice a
process that ended early, stop in the safe order, collect exit codes.

Stop order: lifecycle nodes are deactivated first (the bridge disables the motor), then every
node gets SIGINT; the board goes after the bridge has disabled it, the recorder last, after
the nodes stopped publishing (its bag then holds everything they sent).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import rclpy
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState

from hopper_ros.node_util import FORCED_EXIT, TEARDOWN_ALARM

from .graph import NodeSpec

FORCED_EXITS = (FORCED_EXIT, TEARDOWN_ALARM)  # ended by a backstop after the run: reported
CLEAN_EXITS = (0, -signal.SIGINT, *FORCED_EXITS)
ESSENTIAL = ("robot", "recorder", "board")  # their end decides the robot's state and the bag


class StartError(RuntimeError):
    pass


def spawn(command: list[str], **kw) -> subprocess.Popen:
    """A child started with SIGINT blocked (inherited through exec): a stop that comes while
    its interpreter starts stays pending until the child's Ctrl-C guard
    (:func:`hopper_description.console.run_main`) takes it, instead of a KeyboardInterrupt
    traceback from the middle of Python's own start-up."""
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        return subprocess.Popen(command, **kw)
    finally:
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


class Supervisor:
    def __init__(self, specs: list[NodeSpec], env: dict, node=None, log=print):
        self.specs = specs
        self.env = env
        self.node = node  # an rclpy node for lifecycle services
        self.log = log
        self.procs: dict[str, subprocess.Popen] = {}
        self.codes: dict[str, int | str] = {}
        self.recorder_output = ""
        self.started_at: dict[str, float] = {}
        self.cpu_share: dict[str, float] = {}  # CPU time / wall time of each process

    def start(self):
        for s in self.specs:
            recorder = s.role == "recorder"
            out = subprocess.PIPE if recorder else None
            p = spawn(s.command(), env=self.env, stdout=out, text=recorder)
            self.procs[s.role] = p
            self.started_at[s.role] = time.monotonic()
            if recorder:  # wait for its subscriptions: the first messages are then kept
                line = p.stdout.readline()
                if not line.startswith("record: writing"):
                    raise StartError(f"recorder failed to start: {line.strip()}")
                time.sleep(1.0)

    def change_state(
        self, spec: NodeSpec, transition: int, timeout=10.0, start_limit: float | None = None
    ) -> bool:
        """One lifecycle transition. ``start_limit`` [s]: the node may still be starting (a
        loaded machine, numba's cache): wait for its service while its process lives, up to
        that long, then raise StartError naming what was missing."""
        name = f"{spec.node_name}/change_state"
        cli = self.node.create_client(ChangeState, name)
        try:
            if start_limit is not None:
                self._wait_for_service(cli, spec, name, start_limit)
            elif not cli.wait_for_service(timeout_sec=timeout):
                return False
            fut = cli.call_async(ChangeState.Request(transition=Transition(id=transition)))
            rclpy.spin_until_future_complete(self.node, fut, timeout_sec=timeout)
            return bool(fut.done() and fut.result() and fut.result().success)
        finally:
            self.node.destroy_client(cli)

    def _wait_for_service(self, cli, spec: NodeSpec, name: str, limit: float):
        t0 = time.monotonic()
        while not cli.wait_for_service(timeout_sec=0.5):
            p = self.procs.get(spec.role)
            if p is not None and p.poll() is not None:
                raise StartError(
                    f"{spec.role} exited with code {p.returncode} before its service {name} "
                    "appeared"
                )
            if time.monotonic() - t0 > limit:
                raise StartError(
                    f"{spec.role}: no service {name} within {limit:.0f} s of asking (its "
                    "process is alive but not on the graph: still starting, or another "
                    "ROS_DOMAIN_ID?)"
                )

    def activate(self, ready=lambda: True, wait: float = 30.0, start_limit=120.0) -> bool:
        """Configure the lifecycle nodes, wait until ``ready()`` (for example the estimator
        publishing), then activate them."""
        ok = True
        for s in (s for s in self.specs if s.lifecycle):
            configured = self.change_state(
                s, Transition.TRANSITION_CONFIGURE, timeout=30.0, start_limit=start_limit
            )
            t0 = time.monotonic()
            while configured and not ready() and time.monotonic() - t0 < wait:
                rclpy.spin_once(self.node, timeout_sec=0.05)
            if configured and not ready():
                self.log(f"{s.role}: configured, but no hop_state within {wait:.0f} s")
            time.sleep(0.5)  # the controller's first hop_state too
            active = configured and self.change_state(s, Transition.TRANSITION_ACTIVATE)
            self.log(f"{s.role}: configured {configured}, ready {ready()}, active {active}")
            ok &= active
        return ok

    def dead(self) -> dict[str, int]:
        return {r: p.returncode for r, p in self.procs.items() if p.poll() is not None}

    def measure_cpu(self):
        """CPU share of each running process so far (user + system time over wall time)."""
        tick = os.sysconf("SC_CLK_TCK")
        for r, p in self.procs.items():
            try:
                fields = Path(f"/proc/{p.pid}/stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            cpu = (int(fields[11]) + int(fields[12])) / tick
            self.cpu_share[r] = round(cpu / max(time.monotonic() - self.started_at[r], 1e-9), 3)

    def stop(self) -> dict[str, int | str]:
        self.measure_cpu()
        for s in self.specs:
            if s.lifecycle and self.procs[s.role].poll() is None:
                self.change_state(s, Transition.TRANSITION_DEACTIVATE)  # motor off
        last = ("board", "recorder")
        nodes = {r: p for r, p in self.procs.items() if r not in last}
        for p in nodes.values():
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for r, p in nodes.items():
            self.codes[r] = self._wait(p)
        for r in last:
            p = self.procs.get(r)
            if p is None:
                continue
            if r == "recorder":
                time.sleep(0.5)
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
            self.codes[r] = self._wait(p, 20.0)
            if r == "recorder" and p.stdout is not None:
                self.recorder_output = p.stdout.read()
        return self.codes

    @staticmethod
    def _wait(p: subprocess.Popen, timeout: float = 10.0):
        try:
            return p.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            p.send_signal(signal.SIGUSR1)  # the nodes print their threads' stacks on it
            time.sleep(0.5)
            p.kill()
            return "killed"

    def failed(self) -> dict:
        """Exit codes that are not a clean end (0, SIGINT, or a forced exit after the run). A
        node other than the robot interface and the recorder that had to be killed after the
        run (its stacks printed first) counts as forced: its work was done, the bag and the
        robot's safe state do not depend on it."""
        return {
            r: c
            for r, c in self.codes.items()
            if c not in CLEAN_EXITS and not (c == "killed" and r not in ESSENTIAL)
        }

    def forced(self) -> list[str]:
        forced = sorted(
            r
            for r, c in self.codes.items()
            if c in FORCED_EXITS or (c == "killed" and r not in ESSENTIAL)
        )
        if forced:
            print(f"warning: forced exit at shutdown: {forced}", file=sys.stderr)
        return forced
