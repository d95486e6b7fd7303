"""The one exception a run stops with (coupling's run loop, steppers, observers, dead load)."""


class RunStopped(RuntimeError):
    """A blow-up or an energy-balance failure; the message says where and why."""
