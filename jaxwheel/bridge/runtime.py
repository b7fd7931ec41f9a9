"""``jaxwheel-bridge``: the exported controller driving a WHILL chair at control rate.

This module is the process's start-up; the threads and the control loop are
:class:`jaxwheel.bridge.node.Bridge`. Start-up runs in parallel: the manifest is verified first
(no JAX), then the planner process is spawned and the serial, scan, goal and planner-feeder
threads start, all while the main thread imports JAX and loads and warms the artifact's
programs; the control loop starts when the controller is warm and sends the first command at
the first tick that has a plan.

Priorities (:mod:`jaxwheel.bridge.priorities`) are applied here, step by step: ``main()``
raises the start-up priority before its first heavy import (this module imports only the
standard library and two standard-library bridge modules at its top, so importing it changes
nothing), then applies the configured ``startup_nice``; the loop restores the originals.

Signals (``STOP_SIGNALS``): SIGINT, SIGTERM, SIGHUP (a dropped SSH session) and SIGQUIT all
end the loop through :meth:`~jaxwheel.bridge.node.Bridge.stop_from_signal` (the wait for the
next tick is cut short): zero velocity, release host control (SET_JOYSTICK with the user-control
flag), stop the data stream, close the bag, write the stats JSON, exit 0. SIGKILL and crashes
are the guardian's (:mod:`jaxwheel.bridge.guardian`, spawned here before the serial link
opens).

Nothing is written before the start-up checks (manifest, goal port, artifact load) have passed:
then :meth:`~jaxwheel.bridge.node.Bridge.open_logs` creates the bag and the stats file under
fresh names (an existing path is never written over).
"""

from __future__ import annotations

import argparse
import os
import signal
import sys

from jaxwheel.bridge.diagnostics import log, process_start
from jaxwheel.bridge.priorities import DEFAULT_STARTUP_NICE, StartupPriority

# The signals that stop the bridge through its one stop path.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT)


def start_planner(cfg, robot_node: dict | None):
    """The planner child process, with the artifact's robot parameters (from its verified
    manifest). Nothing here imports JAX: the child starts at once."""
    from jaxwheel.bridge.planner_worker import PlannerProcess
    from jaxwheel.errors import JaxwheelError

    planner_node = None
    if cfg.planner_yaml:
        from omegaconf import OmegaConf

        if not os.path.isfile(cfg.planner_yaml):
            raise JaxwheelError(f"planner_yaml {cfg.planner_yaml}: file not found")
        node = OmegaConf.load(cfg.planner_yaml)
        node.pop("defaults", None)
        planner_node = OmegaConf.to_container(node)
    geometry = (cfg.map.resolution, tuple(cfg.map.origin), cfg.map_shape)
    return PlannerProcess(geometry, cfg.map.prior_map_yaml, robot_node, planner_node,
                          cfg.xla_threads, cfg.planner_nice, cfg.blocked_check_m,
                          cfg.moved_goal_clearance_m,
                          None if cfg.localization.mode == "odometry"
                          else cfg.localization.localizer_fields())


def install_stop_signals(bridge) -> None:
    """From here on a signal ends in a stopped chair (the loop's way out)."""
    def stop(signum, frame):
        name = signal.Signals(signum).name
        try:
            log(f"signal {name}: stopping")
        except (OSError, ValueError):
            pass  # SIGHUP: the terminal may be gone
        bridge.stop_from_signal(name)

    for signum in STOP_SIGNALS:
        signal.signal(signum, stop)


def _read_config(argv: list[str] | None):
    from jaxwheel.bridge.config import BridgeConfig, default_config_path, load_config
    from jaxwheel.errors import JaxwheelError

    ap = argparse.ArgumentParser(prog="jaxwheel-bridge",
                                 description="Run the exported controller on a WHILL chair.")
    ap.add_argument("--config", default=default_config_path("bridge"))
    ap.add_argument("overrides", nargs="*", help="key=value config overrides, e.g. port=/dev/ttyUSB0")
    args = ap.parse_args(argv)
    cfg = load_config(BridgeConfig, args.config, args.overrides)
    if not cfg.port and not (cfg.ros2.enabled and cfg.ros2.cmd_vel_out):
        raise JaxwheelError("port: give the serial device or the simulator's pty (port=...), "
                            "or let a ROS WHILL driver own it (ros2.enabled=true "
                            "ros2.cmd_vel_out=true)")
    return cfg


def _start(cfg, startup: StartupPriority, started: list):
    """Config to a bridge with its I/O running and the artifact attached (appended to
    ``started`` as soon as it exists, for the error path's shutdown)."""
    from jaxwheel.bridge.manifest import ChairGeometry, check_expectations, read_manifest
    from jaxwheel.bridge.node import Bridge
    from jaxwheel.config import set_thread_env
    from jaxwheel.errors import JaxwheelError

    set_thread_env(cfg.xla_threads)  # before JAX starts its CPU client
    problem = startup.configure(cfg.startup_nice)
    if problem:
        log(problem)
    # Verified before anything starts; JAX is not imported yet.
    manifest = read_manifest(cfg.artifact)
    check_expectations(manifest, cfg.artifact, cfg.control_rate_hz, cfg.map_shape)
    chair = ChairGeometry.from_manifest(manifest, cfg.artifact)
    planner = start_planner(cfg, manifest.get("robot"))  # imports while the artifact loads
    bridge = Bridge(cfg, chair, planner, startup=startup)
    started.append(bridge)
    if cfg.guardian.enabled and cfg.port:  # (cmd_vel_out: the driver's cmd_vel timeout)
        from jaxwheel.bridge.guardian import Guardian

        g = cfg.guardian
        bridge.guardian = Guardian(cfg.port, g.heartbeat_timeout_s, g.retry_s, g.dying_check_s)
        bridge.mark("guardian_spawned")
    bridge.mark("planner_spawned")
    install_stop_signals(bridge)
    bridge.start_io()
    import jax

    jax.config.update("jax_cpu_enable_async_dispatch", cfg.cpu_async_dispatch)
    bridge.mark("jax_imported")
    from jaxwheel.bridge.export import load_artifact

    artifact = load_artifact(cfg.artifact, control_rate_hz=cfg.control_rate_hz,
                             sdf_shape=cfg.map_shape, warm_up=True, manifest=manifest)
    log(f"artifact {cfg.artifact} loaded and warm in {artifact.load_s:.2f} s")
    bridge.attach(artifact)
    if bridge.planner_problem:
        raise JaxwheelError(f"planner process: {bridge.planner_problem}")
    bridge.open_logs()  # every check passed: from here on the run writes its logs
    return bridge


def main(argv: list[str] | None = None) -> int:
    process_start()  # t = 0 of the log lines and the start-up events
    startup = StartupPriority()
    try:  # before the heavy imports; the configured value follows once the config is read
        startup.raise_to(DEFAULT_STARTUP_NICE)
    except OSError:
        pass  # reported when the configured value is applied
    from jaxwheel.errors import JaxwheelError

    started: list = []
    try:
        cfg = _read_config(argv)
        bridge = _start(cfg, startup, started)
    except JaxwheelError as exc:
        print(f"error: {exc}", file=sys.stderr)
        if started:
            started[0].shutdown()
        return 2
    stats = bridge.run()
    if bridge.stats_path:
        from jaxwheel.bridge.bag import write_json_atomic

        write_json_atomic(bridge.stats_path, stats)
    bridge.emit({"event": "exit", "stats": bridge.stats_path,
                 "bag": bridge.bag.path if bridge.bag is not None else ""})
    if bridge.planner_problem:
        print(f"error: planner process: {bridge.planner_problem}", file=sys.stderr)
        return 2
    return 1 if bridge.record.startup_failed else 0


if __name__ == "__main__":
    sys.exit(main())
