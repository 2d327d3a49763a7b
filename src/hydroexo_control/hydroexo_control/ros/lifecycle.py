"""Managed (lifecycle) controller nodes, ros2_control style, and the client that drives them.

A controller node is created *unconfigured*: it declares its parameters (``describe_parameters``
answers at once) and publishes nothing. The standard lifecycle services (``<node>/change_state``,
``get_state``, ...) then move it:

* **configure**: read and validate the parameters, build the controller and its publishers;
  nothing is published yet. A refusal leaves the node unconfigured, with the reason logged and
  kept in :attr:`ManagedNode.refusal`.
* **activate**: subscribe (first time) and answer samples. Activation after a deactivation starts
  the controller again from the measured state, as after a cleared fault.
* **deactivate**: answer every sample with the safe command (valves closed), keep the state.
* **cleanup**: drop the controller, back to unconfigured. **shutdown**: finalized; the node's
  process may end.

The launcher drives the transitions (:func:`change_state`); a node started on its own with the
parameter ``autostart: true`` configures and activates itself.
"""
from __future__ import annotations

import time
from typing import Any

from lifecycle_msgs.msg import State, Transition, TransitionDescription
from lifecycle_msgs.srv import ChangeState, GetAvailableStates, GetAvailableTransitions, GetState
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn

from hydroexo_sim.config import ConfigError, Field

__all__ = ["ManagedNode", "MANAGED", "change_state", "get_state", "TRANSITIONS"]

#: parameters every managed node takes besides its own
MANAGED = {"autostart": Field("bool", "configure and activate at start, without a lifecycle manager (a node "
                                       "started on its own); the launcher leaves it false and drives the "
                                       "transitions itself", default=False)}

#: transition label -> lifecycle_msgs/Transition id
TRANSITIONS = {"configure": Transition.TRANSITION_CONFIGURE, "activate": Transition.TRANSITION_ACTIVATE,
               "deactivate": Transition.TRANSITION_DEACTIVATE, "cleanup": Transition.TRANSITION_CLEANUP,
               "shutdown": Transition.TRANSITION_UNCONFIGURED_SHUTDOWN}

_OK, _FAIL = TransitionCallbackReturn.SUCCESS, TransitionCallbackReturn.FAILURE
_STATE_IDS = {"unconfigured": State.PRIMARY_STATE_UNCONFIGURED, "inactive": State.PRIMARY_STATE_INACTIVE,
              "active": State.PRIMARY_STATE_ACTIVE, "finalized": State.PRIMARY_STATE_FINALIZED}
#: state -> {transition id: (label, goal state)}: the standard lifecycle graph's primary transitions
_ALLOWED = {
    "unconfigured": {Transition.TRANSITION_CONFIGURE: ("configure", "inactive"),
                     Transition.TRANSITION_UNCONFIGURED_SHUTDOWN: ("shutdown", "finalized")},
    "inactive": {Transition.TRANSITION_ACTIVATE: ("activate", "active"),
                 Transition.TRANSITION_CLEANUP: ("cleanup", "unconfigured"),
                 Transition.TRANSITION_INACTIVE_SHUTDOWN: ("shutdown", "finalized")},
    "active": {Transition.TRANSITION_DEACTIVATE: ("deactivate", "inactive"),
               Transition.TRANSITION_ACTIVE_SHUTDOWN: ("shutdown", "finalized")},
    "finalized": {},
}


class ManagedNode(LifecycleNode):
    """A lifecycle node whose subclass implements :meth:`configure`, :meth:`activate`,
    :meth:`deactivate` and :meth:`cleanup` (each returns None, or the reason it refuses).

    :attr:`state` is the node's lifecycle state label (``unconfigured``, ``inactive``, ``active``,
    ``finalized``); :attr:`answering` is True while it answers samples for real.
    """

    def __init__(self, name: str) -> None:
        # The standard lifecycle services, answered here: rclpy's own change_state raises inside
        # its service callback on a transition that is not allowed from the current state (e.g.
        # activate while unconfigured), which ends the node's process; a node refuses it instead.
        super().__init__(name, enable_communication_interface=False,
                         automatically_declare_parameters_from_overrides=True)
        self.state = "unconfigured"
        self.refusal = ""
        self.finished, self.exit_code = False, 0
        self.create_service(ChangeState, "~/change_state", self._on_change_state)
        self.create_service(GetState, "~/get_state", self._on_get_state)
        self.create_service(GetAvailableStates, "~/get_available_states", self._on_get_available_states)
        self.create_service(GetAvailableTransitions, "~/get_available_transitions", self._on_get_available_transitions)

    @property
    def answering(self) -> bool:
        return self.state == "active"

    def start_if_asked(self, autostart: bool) -> None:
        """With ``autostart``: configure and activate now (no lifecycle manager); a refusal ends
        the node's process with exit code 2 (its reason is logged)."""
        if not autostart:
            return
        if self.request_transition(Transition.TRANSITION_CONFIGURE):
            self.request_transition(Transition.TRANSITION_ACTIVATE)
        if self.state != "active":
            from ..exit_codes import ExitCode

            self.finished, self.exit_code = True, int(ExitCode.CONFIG)

    def request_transition(self, transition_id: int, label: str = "") -> bool:
        """Make a lifecycle transition if the current state allows it (by id, or by label when one
        is given); True if it was made. Anything else is refused, with a warning."""
        allowed = _ALLOWED[self.state]
        if label:
            transition_id = next((t for t, (lab, _) in allowed.items() if lab == label), -1)
        if transition_id not in allowed:
            self.get_logger().warning(f"refused lifecycle transition {label or transition_id}: not allowed from "
                                      f"{self.state} (allowed: {', '.join(lab for lab, _ in allowed.values()) or 'none'})")
            return False
        trigger = {"configure": self.trigger_configure, "activate": self.trigger_activate,
                   "deactivate": self.trigger_deactivate, "cleanup": self.trigger_cleanup,
                   "shutdown": self.trigger_shutdown}[allowed[transition_id][0]]
        return trigger() == TransitionCallbackReturn.SUCCESS

    def _on_change_state(self, request: Any, response: Any) -> Any:
        response.success = self.request_transition(request.transition.id, request.transition.label)
        return response

    def _on_get_state(self, _request: Any, response: Any) -> Any:
        response.current_state = State(id=_STATE_IDS[self.state], label=self.state)
        return response

    def _on_get_available_states(self, _request: Any, response: Any) -> Any:
        response.available_states = [State(id=i, label=name) for name, i in _STATE_IDS.items()]
        return response

    def _on_get_available_transitions(self, _request: Any, response: Any) -> Any:
        start = State(id=_STATE_IDS[self.state], label=self.state)
        response.available_transitions = [
            TransitionDescription(transition=Transition(id=t, label=lab), start_state=start,
                                  goal_state=State(id=_STATE_IDS[goal], label=goal))
            for t, (lab, goal) in _ALLOWED[self.state].items()]
        return response

    # hooks ------------------------------------------------------------------------------------
    def configure(self) -> str | None:
        return None

    def activate(self) -> str | None:
        return None

    def deactivate(self) -> str | None:
        return None

    def cleanup(self) -> str | None:
        return None

    # lifecycle callbacks -------------------------------------------------------------------------
    def _transition(self, what: str, hook: Any, target: str) -> TransitionCallbackReturn:
        try:
            reason = hook()
        except (ConfigError, ValueError) as exc:
            reason = str(exc)
        except Exception as exc:  # noqa: BLE001 - a transition that fails for any reason is refused, and says why
            reason = f"{type(exc).__name__}: {exc}"
        if reason:
            self.refusal = f"{what} refused: {reason}"
            self.get_logger().error(self.refusal)
            return _FAIL
        self.refusal = ""
        self.state = target
        self.get_logger().info(f"{what}: now {target}")
        return _OK

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self._transition("configure", self.configure, "inactive")

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self._transition("activate", self.activate, "active")

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self._transition("deactivate", self.deactivate, "inactive")

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self._transition("cleanup", self.cleanup, "unconfigured")

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        if self.state == "active":
            self.deactivate()
        self.state = "finalized"
        self.finished = True
        return _OK


def _call(node: Any, srv_type: Any, service: str, request: Any, timeout: float, spin: Any) -> Any:
    client = node.create_client(srv_type, service)
    try:
        if not client.wait_for_service(timeout_sec=timeout):
            raise TimeoutError(f"no service {service} within {timeout:g} s")
        future = client.call_async(request)
        deadline = time.monotonic() + timeout
        while not future.done():
            if time.monotonic() > deadline:
                raise TimeoutError(f"{service} did not answer within {timeout:g} s")
            spin(0.05)
        return future.result()
    finally:
        node.destroy_client(client)


def change_state(node: Any, target: str, transition: str, spin: Any, timeout: float = 10.0) -> bool:
    """Ask node ``target`` (its name) for a lifecycle ``transition`` (a :data:`TRANSITIONS` label)
    through its standard ``change_state`` service, from the client ``node``; ``spin(timeout_s)``
    lets the client's executor run. Returns whether the node made the transition."""
    req = ChangeState.Request()
    req.transition.id = TRANSITIONS[transition]
    return bool(_call(node, ChangeState, f"/{target}/change_state", req, timeout, spin).success)


def get_state(node: Any, target: str, spin: Any, timeout: float = 10.0) -> str:
    """The lifecycle state label of node ``target`` (its standard ``get_state`` service)."""
    return str(_call(node, GetState, f"/{target}/get_state", GetState.Request(), timeout, spin).current_state.label)
