"""``ManagedPolicyNode``: the lifecycle shared by reasoner_node and planner_node, each serving one policy
checkpoint through one :class:`~deder_ros_common.lane.InferenceLane`.

configure loads and verifies the checkpoint and declares the decoding parameters (the first time only),
activate subscribes and serves, deactivate stops serving, cleanup drops the model, shutdown does both;
with ``autostart`` true the node configures and activates itself at start-up. A subclass says what its
policy, decoding parameters, publishers and subscriptions are (the hooks below) and how it serves an
input (``infer``). docs/ros.md, "Managed (lifecycle) nodes".
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from deder_msgs_py.hashing import sha256_file
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn

from deder_ros_common.entry import StartupError
from deder_ros_common.health import NodeHealth
from deder_ros_common.lane import InferenceLane, drain_lane
from deder_ros_common.lifecycle import (
    CHECKPOINT_LOAD_LOCK,
    autostart,
    log_transition,
    refuse_unavailable_transitions,
    report_lifecycle,
    transition_failed,
)
from deder_ros_common.local_handoff import HANDOFF, HandedTags
from deder_ros_common.param_spec import ParamSpec, boolean, device_name, positive_float, positive_int
from deder_ros_common.parameters import declare_once, declare_parameters
from deder_ros_common.serving_params import load_serving, startup_line
from deder_ros_common.slots import LatestSlot


def policy_parameters(checkpoint_description: str) -> dict[str, ParamSpec]:
    """The static parameters of a policy node, declared at construction (the checkpoint itself is checked
    by configure)."""
    return {
        "checkpoint": ParamSpec("", lambda v: None if isinstance(v, str) else "expected a checkpoint directory",
                                checkpoint_description, read_only=True),
        "device": ParamSpec("cpu", device_name, "torch device", read_only=True),
        "torch_threads": ParamSpec(1, positive_int, "intra-op CPU threads for torch", read_only=True),
        "diagnostics_period_s": ParamSpec(1.0, positive_float, "period of /diagnostics reports"),
        "autostart": ParamSpec(True, boolean, "configure and activate at start-up (false: wait for a lifecycle manager)",
                               read_only=True),
    }


class ManagedPolicyNode(LifecycleNode):
    """A lifecycle node that loads a policy at configure and serves its newest input while active.

    The subclass constructor calls ``super().__init__``, sets up its own state, then :meth:`start`.
    """

    checkpoint_kind = "policy"  # names the checkpoint in a configure error: "<kind> checkpoint '<dir>': ..."

    def __init__(self, node_name: str, parameters: dict[str, ParamSpec], **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self.params = declare_parameters(self, parameters)
        self.health = NodeHealth(self, "", self.params["diagnostics_period_s"], MutuallyExclusiveCallbackGroup())
        self.configure_error = ""  # why the last configure failed ("" when it did not)
        report_lifecycle(self, self.health, lambda: self.configure_error)
        refuse_unavailable_transitions(self)
        self.policy: Any = None
        self.serving: list = []  # the subscriptions of the active state
        self.served: Any = None  # the policy folder's Serving (deder_msgs_py.serving), read at configure
        self.serving_line = ""  # what it serves, logged once active
        self.slot = LatestSlot()
        self.lane = InferenceLane(self, self.infer, lambda: self.slot.pending())
        self.health.add_source(self.lane.counts)
        self.handed: dict[str, HandedTags] = {}  # topic -> the tags handed over in this process (single-process stack)
        self._receivers: list = []
        self.health.add_source(lambda: [("handed_over", str(sum(t.count for t in self.handed.values())))])

    def start(self) -> None:
        """Configure and activate now when ``autostart`` is true (the end of a subclass constructor).

        Raises:
            StartupError: a transition failed (the process then exits 1 with the reason).
        """
        if self.params["autostart"]:
            autostart(self)

    # What a subclass provides.
    def policy_class(self) -> type:
        """The policy class, with ``from_pretrained(dir)`` and ``to(device)``."""
        raise NotImplementedError

    def decoding_parameters(self, policy: Any) -> dict[str, ParamSpec]:
        """Runtime decoding knobs, declared after loading so their defaults are the checkpoint's own."""
        raise NotImplementedError

    def create_outputs(self) -> None:
        """Create the (inactive) lifecycle publishers, at configure."""
        raise NotImplementedError

    def subscribe(self) -> None:
        """Create the subscriptions of the active state, at activate."""
        raise NotImplementedError

    def withdraw_outputs(self) -> None:
        """At deactivate, once serving has stopped: take back what readers should no longer get."""

    def release_outputs(self) -> None:
        """Destroy the publishers and drop per-run state, at cleanup and shutdown."""
        raise NotImplementedError

    def infer(self) -> None:
        """Serve the newest parked input (the lane's callback)."""
        raise NotImplementedError

    def take_handoff(self, topic: str, accept: Any) -> None:
        """In the single-process stack, also take ``topic``'s payloads straight from the node in this process
        that publishes them (``deder_ros_common.local_handoff``): ``accept(payload, True)``. Called from
        :meth:`subscribe`; undone when serving stops."""
        tags = self.handed.setdefault(topic, HandedTags())

        def receive(payload: Any) -> None:
            if tags.claim(payload.episode, payload.step, True):
                accept(payload, True)

        if HANDOFF.connect(topic, receive):
            self._receivers.append(receive)

    def handed_copy(self, topic: str, msg: Any) -> bool:
        """Whether ``msg`` is the DDS copy of a payload this node took from the handoff (dropped unserved)."""
        tags = self.handed.get(topic)
        return tags is not None and not tags.claim(msg.episode, msg.step, False)

    # The lifecycle.
    def load_policy(self) -> tuple[Any, str]:
        """The policy from its save_pretrained directory (verified against its manifest) and its identity.

        Raises:
            StartupError: no checkpoint given.
            CheckpointError: missing, corrupt or mismatched checkpoint (``deder_pretrained.checkpoint``, a
                RuntimeError).
        """
        import torch  # the policy nodes' own dependency, as their modeling modules are

        policy_class = self.policy_class()
        checkpoint = self.params["checkpoint"]
        if not checkpoint:
            raise StartupError("parameter 'checkpoint': expected a checkpoint directory")
        torch.set_num_threads(self.params["torch_threads"])
        policy = policy_class.from_pretrained(checkpoint).to(self.params["device"])
        digest = sha256_file(Path(checkpoint) / "manifest.json")[:12]
        return policy, f"{Path(checkpoint).resolve()}@{digest}"

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Load and verify the policy, declare the decoding parameters, create the (inactive) publishers."""
        self.configure_error = ""
        try:
            with CHECKPOINT_LOAD_LOCK:
                self.policy, identity = self.load_policy()
            # The policy folder's serving.json (beside the part's checkpoint) gives the serving defaults.
            self.served, source = load_serving(Path(self.params["checkpoint"]).parent)
            declare_once(self, self.decoding_parameters(self.policy), self.params)
        except StartupError as err:  # an empty checkpoint or a bad decoding parameter: already named
            return self._configure_failed(err)
        except (OSError, ValueError, RuntimeError, KeyError, AssertionError) as err:  # CheckpointError is a RuntimeError
            checkpoint = self.params["checkpoint"]
            return self._configure_failed(StartupError(f"{self.checkpoint_kind} checkpoint {checkpoint!r}: {err}"))
        except Exception as err:  # noqa: BLE001 - anything else also leaves the node unconfigured, with its reason
            return self._configure_failed(err)
        self.health.checkpoint = identity
        self.create_outputs()
        log_transition(self, f"configured: {identity} (inactive until activated)")
        self.serving_line = startup_line(self.get_name(), source, self.served, self.params)
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Enable the publishers, then subscribe: from here on every input is served."""
        super().on_activate(state)  # the lifecycle publishers
        before = set(self.subscriptions)
        self.subscribe()
        self.serving = [sub for sub in self.subscriptions if sub not in before]
        self.get_logger().info(f"ready: {self.health.checkpoint}")  # the first line under autostart
        self.get_logger().info(self.serving_line)  # what it serves (the policy's serving.json, overrides)
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop serving: publishers off, subscriptions gone, the parked input dropped, inference finished."""
        super().on_deactivate(state)
        self._stop_serving()
        self.withdraw_outputs()
        log_transition(self, "deactivated: not serving")
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Drop the model and the publishers (back to unconfigured; a configure loads them again)."""
        self._release()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop serving and release everything, from whichever state the node was in."""
        super().on_shutdown(state)
        self._stop_serving()
        self._release()
        return TransitionCallbackReturn.SUCCESS

    def _configure_failed(self, err: BaseException) -> TransitionCallbackReturn:
        self.policy = None
        return transition_failed(self, "configure", err)

    def _stop_serving(self) -> None:
        for sub in self.serving:
            self.destroy_subscription(sub)
        self.serving = []
        for receiver in self._receivers:
            HANDOFF.disconnect(receiver)
        self._receivers = []
        if not drain_lane(self.lane, self.slot.take):
            self.get_logger().warning("an inference was still running when serving stopped; its result is dropped")

    def _release(self) -> None:
        self.release_outputs()
        self.policy = None
        self.slot = LatestSlot()  # a later episode numbering (a restarted kg_node) starts afresh
        self.health.checkpoint = ""
