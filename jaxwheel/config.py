"""Hydra plumbing shared by every app: schema registration, validation and a clean CLI exit.

Each module owns the dataclass schema of its config group and exposes it in a module-level
``CONFIG_SCHEMAS = {group: DataclassType}``. :func:`register_configs` stores each as
``<group>/base_<group>`` in Hydra's ConfigStore. A group whose options need different schemas
(controllers: the MPC and each baseline) uses keys ``"<group>/<option>"``, stored as
``<group>/base_<option>``. A YAML file in ``configs/<group>/`` starts with

    defaults:
      - base_<group>
      - _self_

and Hydra rejects wrong types at composition. Range checks live in each schema's
``__post_init__`` (raising :class:`~jaxwheel.errors.ConfigError` naming the field) and run when
:func:`to_object` turns a config node into its dataclass.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import importlib
import os
import sys
import types
import typing
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from omegaconf import DictConfig, ListConfig, OmegaConf
from omegaconf.errors import MissingMandatoryValue, OmegaConfBaseException

from jaxwheel.errors import ConfigError, JaxwheelError, interrupt_within
from jaxwheel.run_dir import register_run_id_resolver

# ${jaxwheel.run_id:} names every app's run directory; every app imports this module before
# Hydra composes its config.
register_run_id_resolver()

# Modules that own config groups. Each must define CONFIG_SCHEMAS.
SCHEMA_MODULES = (
    "jaxwheel.robot.params",
    "jaxwheel.maps.config",
    "jaxwheel.planning.config",
    "jaxwheel.control.config",
    "jaxwheel.control.ipopt_config",
    "jaxwheel.sim.config",
)
OPTIONAL_SCHEMA_MODULES = ("jaxwheel.control.baselines.config",)

CONFIG_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "configs")  # package data


@functools.cache
def schemas() -> dict[str, type]:
    out: dict[str, type] = {}
    for name in SCHEMA_MODULES:
        out.update(importlib.import_module(name).CONFIG_SCHEMAS)
    for name in OPTIONAL_SCHEMA_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name is not None and name.startswith(exc.name):
                continue  # the optional package is not installed
            raise
        out.update(module.CONFIG_SCHEMAS)
    return out


@functools.cache
def register_configs() -> None:
    from hydra.core.config_store import ConfigStore

    cs = ConfigStore.instance()
    for key, schema in schemas().items():
        group, _, option = key.partition("/")
        node = OmegaConf.structured(schema)
        if getattr(schema, "MOVED_KEYS", None):
            # Hydra would refuse a moved key (controller.n_iters=10) while composing, with its
            # own "not in struct" message; admitted at the top of this node, the key reaches
            # check_known_keys (to_object), which names where it moved. (Its sections stay
            # struct; any other unknown key is refused there too, with the valid keys.)
            OmegaConf.set_struct(node, False)
        cs.store(group=group, name=f"base_{option or group}", node=node)


def to_object(node: Any, group: str) -> Any:
    """Validate a config node against a schema and return the dataclass instance.

    ``group`` is a key of :func:`schemas`: a group name, or ``"<group>/<option>"``.
    """
    if group not in schemas():
        raise ConfigError(f"{group}: no such config schema; known: {sorted(schemas())}")
    schema = schemas()[group]
    if isinstance(node, schema):
        return node
    check_known_keys(node, schema, _node_key(node, group.partition("/")[0]))
    merged = None
    try:
        if isinstance(node, DictConfig) and node._get_parent() is not None:
            # Interpolations into other groups (planner.passages.min_margin_m reads the
            # controller's) resolve in the composed config, before the node leaves it.
            node = OmegaConf.create(OmegaConf.to_container(node, resolve=True))
        merged = OmegaConf.merge(OmegaConf.structured(schema), node)
        return OmegaConf.to_object(merged)
    except OmegaConfBaseException as exc:
        raise ConfigError(f"{group}: {exc.msg if hasattr(exc, 'msg') else exc}") from None
    except ConfigError as exc:
        where = "" if merged is None else _failing_section(merged, str(exc))
        raise ConfigError(f"{group}.{where}{exc}") from None


def _node_key(node: Any, fallback: str) -> str:
    """The dotted key of ``node`` in the composed config (``controller``), else ``fallback`` (a
    node loaded on its own, e.g. the bridge's controller YAML)."""
    if isinstance(node, DictConfig):
        key = node._get_full_key(None)
        if key:
            return str(key)
    return fallback


def check_known_keys(node: Any, schema: type, where: str) -> None:
    """ConfigError naming the first key of ``node`` (nested sections, lists and dicts of them
    included) that ``schema`` has no field for; a key the schema lists in its ``MOVED_KEYS``
    (a ClassVar: old key -> dotted key now) is named with where it moved.

    Why: Hydra's ``+key=value`` adds a key even under a structured (dataclass) node, and
    OmegaConf.to_object then sets it as a stray attribute that no code reads, so a typo
    (``+controller.weights.gama=1``) would run with the key silently unused.
    """
    if not isinstance(node, Mapping | DictConfig):
        return
    names = [f.name for f in dataclasses.fields(schema)]
    hints = typing.get_type_hints(schema)
    moved = getattr(schema, "MOVED_KEYS", {})  # old key -> its dotted key now, e.g. solver.n_iters
    for key in node.keys():
        key = str(key)
        if key not in names and key in moved:
            raise ConfigError(f"{where}.{key}: moved to {where}.{moved[key]}")
        if key not in names:
            raise ConfigError(unknown_key_message(f"{where}.{key}", key, names))
        try:
            child = node[key]
        except OmegaConfBaseException:  # a missing (???) or unresolvable value: not a section
            continue
        _check_value(child, hints.get(key), f"{where}.{key}")


def _check_value(value: Any, hint: Any, where: str) -> None:
    """Descend into ``value`` where its type ``hint`` holds dataclasses (X, X | None, list[X],
    dict[str, X]); any other value has no keys to check."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        for arg in args:
            if arg is not type(None):
                _check_value(value, arg, where)
        return
    if dataclasses.is_dataclass(hint):
        check_known_keys(value, hint, where)
    elif origin is list and args and isinstance(value, ListConfig | list):
        for i, item in enumerate(value):
            _check_value(item, args[0], f"{where}[{i}]")
    elif origin is dict and len(args) == 2 and isinstance(value, DictConfig | Mapping):
        for key in value.keys():
            _check_value(value[key], args[1], f"{where}.{key}")


def unknown_key_message(full_key: str, key: str, valid: Sequence[str]) -> str:
    """``controller.weights.gama: unknown key; did you mean gamma? valid keys: gamma, ...``
    (the near matches first, then the others in declaration order)."""
    near = difflib.get_close_matches(key, valid, n=3, cutoff=0.6)
    ordered = near + [name for name in valid if name not in near]
    hint = f" did you mean {' or '.join(near)}?" if near else ""
    return f"{full_key}: unknown key;{hint} valid keys: {', '.join(ordered)}"


def _failing_section(node: Any, message: str) -> str:
    """The dotted path (with a trailing dot) of the innermost nested section of a structured
    config whose own validation fails, or "": a nested dataclass's check names only its own
    field (``backend``), the caller adds the sections (``lidar.``). A section whose check
    already names itself (``weights.gamma``) is not named twice."""
    from omegaconf import DictConfig

    chain, current = [], node
    while True:
        for key in current:
            try:
                child = current[key]
            except OmegaConfBaseException:  # a missing or unresolvable value: not a section
                continue
            if isinstance(child, DictConfig) and OmegaConf.get_type(child) not in (dict, None):
                try:
                    OmegaConf.to_object(child)
                except ConfigError:
                    chain.append(str(key))
                    current = child
                    break
                except OmegaConfBaseException:
                    continue
        else:
            break
    if chain and message.startswith(f"{chain[-1]}."):
        chain.pop()
    return "".join(f"{key}." for key in chain)


def set_thread_env(threads: int = 1) -> None:
    """Limit XLA/BLAS thread pools (call before importing jax when running parallel jobs)."""
    flags = os.environ.get("XLA_FLAGS", "")
    if "intra_op_parallelism_threads" not in flags:
        os.environ["XLA_FLAGS"] = (
            flags + f" --xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads={threads}"
        ).strip()
    # XLA:CPU sizes its runtime thread pool (the tf_XLAEigen threads that run every program,
    # whatever the flags above say) from NPROC. Two threads on this MPC's small programs took
    # twice the CPU time of one for the same wall time (measured): one per job by default.
    for var in ("NPROC", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, str(threads))


# What to pass for a mandatory (???) value, by key; other keys get a generic hint.
MISSING_HINTS = {
    "suite": "a suite name (suite=public) or a suite JSON file",
    "start": "start=[x,y,theta] or a scenario",
    "goal": "goal=[x,y,theta], goals=[[x,y,theta],...] or a scenario",
    "map.path": "map.path=<a ROS map YAML file> or a scenario",
}

# Integer values a user types at the top level of an app's config: key -> (minimum, may be null).
APP_INTEGERS = {
    "seed": (0, False), "base_seed": (0, False), "seeds": (1, False), "limit": (1, True),
    "trials": (1, False), "n_problems": (1, False), "repeats": (1, False),
}


def missing_message(key: str) -> str:
    """One line naming a missing mandatory value and what to pass."""
    what = MISSING_HINTS.get(key, f"{key}=<value> on the command line, or set it in a config file")
    return f"{key}: missing mandatory value (??? in the config); give {what}"


def config_int(cfg: Any, key: str, minimum: int | None = None, optional: bool = False) -> int | None:
    """``cfg[key]`` as an int, or ConfigError naming the key, the value and what was expected
    (``seed=abc``, ``seeds=2.5``, ``limit=0``). ``optional``: null is allowed (returns None)."""
    if OmegaConf.is_config(cfg) and OmegaConf.is_missing(cfg, key):
        raise ConfigError(missing_message(key))
    value = cfg[key]
    if value is None and optional:
        return None
    bound = "" if minimum is None else f" >= {minimum}"
    expected = f"an integer{bound}" + (" or null" if optional else "")
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(f"{key}: must be {expected}, got {value!r}")
    if minimum is not None and value < minimum:
        raise ConfigError(f"{key}: must be {expected}, got {value}")
    return value


def check_app_values(cfg: Any) -> None:
    """Validate the top-level values a user types on the command line (seeds, poses) before an
    app runs, so that ``seed=abc`` or ``goals=5`` give one clear line, not a traceback deep in
    the app. Keys an app's config does not have, or leaves ??? (a scenario sets it), are skipped;
    the app itself reports a missing value it needs."""
    from jaxwheel.sim.suite import parse_goals, parse_pose

    def given(key: str) -> bool:
        return key in cfg and not OmegaConf.is_missing(cfg, key) and cfg[key] is not None

    for key, (minimum, optional) in APP_INTEGERS.items():
        if key in cfg and not OmegaConf.is_missing(cfg, key):
            config_int(cfg, key, minimum, optional)
    if given("start"):
        parse_pose(_plain(cfg.start), "start")
    if given("goal"):
        parse_pose(_plain(cfg.goal), "goal")
    if given("goals") and _plain(cfg.goals) != []:  # [] = "the single goal"
        parse_goals(None, _plain(cfg.goals), "")


def _plain(value: Any) -> Any:
    return OmegaConf.to_container(value, resolve=True) if OmegaConf.is_config(value) else value


def run_app(main: Callable[[DictConfig], Any]) -> Callable[[DictConfig], Any]:
    """Wrap a Hydra task function: user mistakes print one line and exit with status 2.

    User mistakes are JaxwheelErrors (bad values, files), the top-level values
    :func:`check_app_values` rejects, and a mandatory value (``???``) left unset
    (OmegaConf's MissingMandatoryValue, raised wherever the app first reads it).
    """

    @functools.wraps(main)
    def wrapper(cfg: DictConfig) -> Any:
        try:
            check_app_values(cfg)
            return main(cfg)
        except JaxwheelError as exc:
            _exit_with(str(exc))
        except MissingMandatoryValue as exc:
            key = getattr(exc, "full_key", None)
            _exit_with(missing_message(str(key)) if key else str(exc).splitlines()[0])
        except Exception as exc:
            interrupt = interrupt_within(exc)  # a Ctrl-C that landed inside a numba function
            if interrupt is None:
                raise
            raise interrupt from None

    return wrapper


class AppExit(SystemExit):
    """Status 2 after a user mistake's one line; ``message`` is that line (a sweep job records
    it for the sweep's summary, jaxwheel.sweeps)."""

    def __init__(self, message: str):
        super().__init__(2)
        self.message = message


def _exit_with(message: str) -> None:
    print(f"error: {message}", file=sys.stderr)
    raise AppExit(message)
