"""Error types shared by all layers.

Every user mistake (a bad file, field or value) raises a subclass of :class:`JaxwheelError` whose
message names the file, field or value and what was expected. Command-line apps catch it, print one
line and exit non-zero (see :func:`jaxwheel.config.run_app`).
"""


class JaxwheelError(Exception):
    """Base class of the errors a user can cause and fix."""


class ConfigError(JaxwheelError, ValueError):
    """A configuration value is missing, of the wrong type or out of range."""


def require(condition: bool, field: str, message: str) -> None:
    """Raise :class:`ConfigError` naming ``field`` unless ``condition`` holds."""
    if not condition:
        raise ConfigError(f"{field}: {message}")


def interrupt_within(exc: BaseException) -> KeyboardInterrupt | None:
    """The Ctrl-C / SIGTERM (``jaxwheel.sim.episode_store.Interrupted``) an exception
    wraps, if any: a signal handler that raises inside a numba function (the RS-Helios, the
    cloud flattening, the ray caster) surfaces as "SystemError: CPUDispatcher(...) returned a
    result with an exception set", the interrupt as its cause; it is an interrupt, not an
    error episode."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return exc
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return None


def exit_on_interrupt(entry, message: str) -> None:
    """Run a console script's ``entry``; a Ctrl-C ends it with ``message`` on stderr and status
    130 (what a shell reports for SIGINT), not a traceback."""
    import sys

    try:
        entry()
    except KeyboardInterrupt:
        print(f"interrupted: {message}", file=sys.stderr, flush=True)
        sys.exit(130)
