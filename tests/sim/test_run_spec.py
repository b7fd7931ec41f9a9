"""run_spec: a signal that lands inside a numba function is an interrupt, not an error episode."""

from __future__ import annotations

import signal
from types import SimpleNamespace

import pytest

from jaxwheel.sim import app
from jaxwheel.sim.episode_store import Interrupted


def _numba_wrapped(interrupt: BaseException) -> SystemError:
    # What CPython raises when a signal handler raised inside a numba-compiled call.
    try:
        raise interrupt
    except BaseException as inner:
        try:
            raise SystemError("CPUDispatcher(<function _classify>) returned a result with an "
                              "exception set") from inner
        except SystemError as outer:
            return outer


@pytest.mark.parametrize("keep_going", [True, False])
def test_an_interrupt_inside_numba_is_raised_as_the_interrupt(monkeypatch, keep_going):
    interrupt = Interrupted(signal.SIGINT)
    monkeypatch.setattr(app, "simulate_spec", lambda *a: (_ for _ in ()).throw(
        _numba_wrapped(interrupt)))
    nav, spec = SimpleNamespace(controller_name="x"), SimpleNamespace(name="e", map_path=None)
    with pytest.raises(Interrupted) as info:
        app.run_spec(nav, spec, 0, keep_going=keep_going)
    assert info.value is interrupt and info.value.exit_code == 130


def test_another_system_error_is_still_an_error_episode(monkeypatch):
    monkeypatch.setattr(app, "simulate_spec", lambda *a: (_ for _ in ()).throw(
        _numba_wrapped(ValueError("bad"))))
    nav, spec = SimpleNamespace(controller_name="x"), SimpleNamespace(name="e", map_path=None)
    result = app.run_spec(nav, spec, 0, keep_going=True)
    assert result.summary.outcome == "error" and "SystemError" in result.summary.message


def test_apps_see_the_interrupt_inside_numba_as_an_interrupt(monkeypatch):
    """run_app (every console script) re-raises it, so the app's Ctrl-C line and status apply."""
    from omegaconf import OmegaConf

    from jaxwheel import config

    monkeypatch.setattr(config, "check_app_values", lambda cfg: None)
    interrupt = Interrupted(signal.SIGINT)

    @config.run_app
    def app_main(cfg):
        raise _numba_wrapped(interrupt)

    with pytest.raises(Interrupted) as info:
        app_main(OmegaConf.create({}))
    assert info.value is interrupt
