"""The lifecycle both rig device nodes share (tension_controller, jr3_node).

A subclass provides ``_configure()`` (open the device; raise to refuse), ``_release()`` (motors
safe, device closed; idempotent) and may extend ``_became(label)`` (told every new state).
A refused configure keeps its error in ``configure_error`` and leaves the node unconfigured;
cleanup, shutdown and error all release the device first.
"""

from __future__ import annotations

from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn


class ManagedDeviceNode(LifecycleNode):
    """A lifecycle node that owns one device (see the module docstring)."""

    lifecycle = "unconfigured"
    configure_error: Exception | None = None
    _autostarting = False

    def _configure(self) -> None:
        raise NotImplementedError

    def _release(self) -> None:
        raise NotImplementedError

    def _became(self, label: str) -> None:
        self.lifecycle = label

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.configure_error = None
        try:
            self._configure()
        except Exception as err:  # kept, and raised by whoever configures (autostart)
            self._release()
            self.configure_error = err
            if not self._autostarting:  # else the caller raises it, and the process says it
                self.get_logger().error(f"configure failed: {err}")
            return TransitionCallbackReturn.FAILURE
        self._became("inactive")
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._release()
        self._became("unconfigured")
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """From any state: the device made safe first, then closed."""
        self._release()
        self._became("finalized")
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._release()
        self._became("unconfigured")
        return TransitionCallbackReturn.SUCCESS
