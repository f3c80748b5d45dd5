"""The lifecycle manager's sequencing, as Nav2's lifecycle_manager does it (no ROS import).

Startup brings each node, in the given order, from its current state up to active (configure, then
activate), checking each transition's answer and the state the node reports after it. When one fails,
every node already brought up is taken back down in reverse order (deactivate, cleanup), so nothing is
left half up, and :class:`LifecycleError` names the node and the transition. Stopping deactivates in
reverse order (the controller first: its deactivate commands zero velocity); shutdown also cleans up.

The ROS side (``lifecycle_manager.py``) is a :class:`LifecycleClient`: the lifecycle_msgs ChangeState
and GetState services of each node.
"""
from __future__ import annotations

from typing import Callable, Protocol

from croprow_msgs_py.errors import LifecycleError

UNCONFIGURED, INACTIVE, ACTIVE, FINALIZED = "unconfigured", "inactive", "active", "finalized"
RANK = {UNCONFIGURED: 0, INACTIVE: 1, ACTIVE: 2}
# state → (transition, the state it leads to), going up and going down
UP = {UNCONFIGURED: ("configure", INACTIVE), INACTIVE: ("activate", ACTIVE)}
DOWN = {ACTIVE: ("deactivate", INACTIVE), INACTIVE: ("cleanup", UNCONFIGURED)}
AFTER = {transition: state for ways in (UP, DOWN) for transition, state in ways.values()}  # its end state
DONE = {"configure": "configured", "activate": "active", "deactivate": "deactivated", "cleanup": "cleaned up"}
# the wait for a node not seen before on the way down: one that has not come up yet was not started by us
DOWN_WAIT_S = 1.0


class LifecycleClient(Protocol):
    """The lifecycle services of the managed nodes (lifecycle_msgs ChangeState and GetState)."""

    def wait(self, node: str, timeout_s: float) -> bool:
        """True once ``node``'s lifecycle services are there, False after ``timeout_s``."""

    def state(self, node: str, timeout_s: float) -> str | None:
        """The label of ``node``'s current state ("inactive"), None when it did not answer in time."""

    def change(self, node: str, transition: str, timeout_s: float) -> bool | None:
        """Ask ``node`` for ``transition`` ("configure"); its success, None when it did not answer in time."""


class LifecycleSequence:
    """Brings an ordered list of managed nodes up and down through ``client``.

    ``interrupted()`` true (a signal) ends a startup between two steps, with LifecycleError and without
    rollback: the caller's stop follows."""

    def __init__(self, nodes: list[str], client: LifecycleClient, transition_timeout_s: float = 60.0,
                 service_timeout_s: float = 60.0, interrupted: Callable[[], bool] | None = None) -> None:
        if not nodes:
            raise ValueError("no nodes to manage")
        self.nodes = list(nodes)
        self.client = client
        self.transition_timeout_s = transition_timeout_s
        self.service_timeout_s = service_timeout_s
        self.interrupted = interrupted or (lambda: False)
        self._seen: set[str] = set()
        self._steps: dict[str, list[str]] = {}  # node → what its transitions did in this run

    # --- one node --------------------------------------------------------------------------
    def _wait(self, node: str, timeout_s: float) -> bool:
        if node not in self._seen and self.client.wait(node, timeout_s):
            self._seen.add(node)
        return node in self._seen

    def _state(self, node: str) -> str:
        state = self.client.state(node, self.transition_timeout_s)
        if state is None:
            raise LifecycleError(f"{node} did not answer get_state within {self.transition_timeout_s:g} s", node,
                                 "get_state")
        return state

    def _step(self, node: str, state: str, ways: dict) -> str:
        """One transition from ``state`` along ``ways``; the state after it (LifecycleError when refused)."""
        transition, expected = ways[state]
        ok = self.client.change(node, transition, self.transition_timeout_s)
        if ok is None:
            raise LifecycleError(f"{node} {transition} not answered within {self.transition_timeout_s:g} s", node,
                                 transition)
        after = self._state(node)
        if not ok or after != expected:
            raise LifecycleError(f"{node} {transition} failed (it is {after})", node, transition)
        self._steps.setdefault(node, []).append(DONE[transition])
        return after

    def _bring(self, node: str, target: str, wait_s: float) -> None:
        """``node`` from its state to ``target`` (up or down); LifecycleError when a step fails."""
        if not self._wait(node, wait_s):
            raise LifecycleError(f"{node}: no lifecycle services (/{node}/change_state) within {wait_s:g} s; is it "
                                 "running with managed:=true?", node, "configure")
        state = self._state(node)
        if state not in RANK:
            raise LifecycleError(f"{node} is {state}: restart it", node, "configure")
        while RANK[state] != RANK[target]:
            up = RANK[state] < RANK[target]
            if up and self.interrupted():  # a signal: no more going up (going down goes on)
                raise LifecycleError(f"interrupted before {node} was {target}", node, "")
            state = self._step(node, state, UP if up else DOWN)

    def _summary(self, nodes: list[str]) -> str:
        return "; ".join(f"{n} {', '.join(self._steps[n])}" for n in nodes if self._steps.get(n))

    # --- the list -------------------------------------------------------------------------
    def startup(self) -> str:
        """Configure and activate each node in order; the summary ("croprow_perception configured, active; …").

        On a failure the nodes started so far (the failing one too) go back to unconfigured in reverse
        order, and LifecycleError says which node and transition failed and what was brought back down."""
        self._steps = {}
        done: list[str] = []
        try:
            for node in self.nodes:
                done.append(node)
                self._bring(node, ACTIVE, self.service_timeout_s)
        except LifecycleError as exc:
            if self.interrupted():
                raise
            self._steps = {}
            problems = self._down(list(reversed(done)), UNCONFIGURED)
            undone = self._summary(list(reversed(done)))
            rollback = f"brought back down: {undone}" if undone else "no node was left up"
            message = f"{exc}; {rollback}" + (f"; {'; '.join(problems)}" if problems else "")
            raise LifecycleError(message, exc.node, exc.transition) from None
        return self._summary(self.nodes) or f"{', '.join(self.nodes)} already active"

    def _down(self, nodes: list[str], target: str) -> list[str]:
        """Each of ``nodes`` (in that order) down to ``target``; the problems (it goes on past one)."""
        problems = []
        for node in nodes:
            if not self._wait(node, min(DOWN_WAIT_S, self.service_timeout_s)):
                continue  # never came up: nothing of it to take down
            try:
                if RANK.get(self._state(node), -1) > RANK[target]:
                    self._bring(node, target, 0.0)
            except LifecycleError as exc:
                problems.append(str(exc))
        return problems

    def stop(self, target: str = INACTIVE) -> tuple[str, list[str]]:
        """Every node down to ``target`` in reverse order (INACTIVE: deactivate; UNCONFIGURED: and cleanup);
        (summary, problems)."""
        self._steps = {}
        problems = self._down(list(reversed(self.nodes)), target)
        return self._summary(list(reversed(self.nodes))) or f"no node was above {target}", problems
