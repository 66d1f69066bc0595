"""Sweep files: a base scenario, the parameters to vary, the filters to run, the metrics to keep.

A sweep file is TOML, validated like a scenario (one-line :class:`InputError` naming the file, the
key, the value and what was expected)::

    name = "example"
    base = "rotating-150rpm-steering"   # built-in scenario name, or a TOML path (relative to this file)
    seed = 7                             # seed of the random draws (not the scenarios' seed)
    filters = ["raw", "rss-ukf"]
    metrics = ["inc_rms_deg", "azi_rms_deg", "tf_rms_deg"]   # default: the rms and p95 of each angle
    settle_s = 1.0                       # default: a third of the run, at most 60 s

    [scenario]                           # overrides of the base scenario, nested like a scenario file
    duration_s = 3.0

    [vary]                               # dotted scenario keys
    "drive.rpm" = [60.0, 120.0]                          # a list
    "hole.inc_deg" = { start = 10.0, stop = 70.0, num = 3 }   # a range (inclusive, like linspace)
    "bit.mesh_lateral" = { random = "uniform", low = 0.0, high = 0.1, n = 2 }   # random draws
    seed = [0, 1]

What the filters are given about the site and the tool (:mod:`rssbench.sweep.describe`; the flags
of ``rssbench sweep`` win over these keys)::

    metadata = "user"                     # "simulator" (default): the simulator's full metadata
    site = "36.1,-97.1,2026-12-01,2500"   # as --site, or a table [site] (latitude_deg, ...)
    tool = "mems-imu"                     # a built-in tool, or a tool TOML (relative to this file)

The runs are the cartesian product of the lists and ranges; random specs add one more axis of
``n`` draws (every random spec must give the same ``n``), and each run draws its own values from
one generator seeded by the sweep's ``seed``, in run order, so the expansion is reproducible.
Random distributions: ``uniform`` (``low``, ``high``), ``normal`` (``mean``, ``std``) and
``integers`` (``low``, ``high`` inclusive, for whole-number keys such as ``seed``).

A key must name a scenario field (not a table); each value's type is checked here, but its range
and the cross-field checks are the scenario's: a run whose scenario is invalid becomes a failed
run in the results (with the error), not a sweep-file error, since ranges and random draws may
legitimately reach outside the allowed domain for some combinations.

Each run has a stable id: a hash of everything that determines its rows (the resolved scenario,
the filters, the metrics, the settle time and, unless it is the default, the description the
filters get). A resumed sweep uses it to tell which runs are done.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
from dataclasses import dataclass, field, fields, is_dataclass
from pathlib import Path
from typing import Any, get_type_hints

import numpy as np

from rssbench.errors import InputError
from rssbench.sim.scenario import Scenario, load_scenario, scenario_from_dict, scenario_to_dict
from rssbench.sim.site import SiteDescription
from rssbench.sim.tomlfile import read_toml
from rssbench.sim.tool import ToolDescription
from rssbench.sweep.describe import KEYS as DESCRIPTION_KEYS
from rssbench.sweep.describe import (
    SweepDescription,
    check_tool,
    described_keys,
    parse_description,
    resolve_run,
    with_flags,
)

ANGLE_KEYS = ("inc", "azi", "tf")
STATS = ("rms", "p95", "max", "bias")
#: every metric a sweep may keep: ``{angle}_{stat}_deg`` of
#: :func:`rssbench.filter.metrics.truth.attitude_errors`
METRICS = tuple(f"{a}_{s}_deg" for a in ANGLE_KEYS for s in STATS)
DEFAULT_METRICS = tuple(f"{a}_{s}_deg" for a in ANGLE_KEYS for s in ("rms", "p95"))
TOP_KEYS = {
    "name",
    "description",
    "base",
    "seed",
    "filters",
    "metrics",
    "settle_s",
    "scenario",
    "vary",
    *DESCRIPTION_KEYS,
}
RANDOM_KINDS = {"uniform": ("low", "high"), "normal": ("mean", "std"), "integers": ("low", "high")}


@dataclass(frozen=True)
class Run:
    """One run of a sweep: what a worker needs (plain data, so that it pickles small).

    ``scenario`` is the world to simulate (the description applied, :func:`resolve_run`);
    ``metadata``, ``site`` and ``tool`` what its filters are given.
    """

    run_id: str
    index: int
    params: dict[str, Any]
    scenario: dict[str, Any]
    filters: tuple[str, ...]
    metrics: tuple[str, ...]
    settle_s: float | None
    metadata: str = "simulator"
    site: SiteDescription = field(default_factory=SiteDescription)
    tool: ToolDescription | None = None


@dataclass(frozen=True)
class Sweep:
    """A validated sweep file.

    Attributes
    ----------
    name, description
        Labels.
    base : dict
        The base scenario with the file's ``[scenario]`` overrides, as a nested dict.
    seed : int
        Seed of the random draws.
    filters, metrics : tuple of str
        Registered filter names; metric column names (see :data:`METRICS`).
    settle_s : float or None
        Seconds excluded from the errors (None: a third of the run, at most 60 s).
    grid : dict
        Dotted key -> list of values (lists and ranges), in file order.
    random : dict
        Dotted key -> random spec (``{"random": kind, ...}``), in file order.
    n_draws : int
        Draws per grid point (1 without random specs).
    param_types : dict
        Dotted key -> the scenario field's Python type.
    source : str
        Where the sweep came from (for messages).
    describe : SweepDescription
        What the filters are given (the file's keys with the flags over them).
    """

    name: str
    description: str
    base: dict[str, Any]
    seed: int
    filters: tuple[str, ...]
    metrics: tuple[str, ...]
    settle_s: float | None
    grid: dict[str, list[Any]]
    random: dict[str, dict[str, Any]]
    n_draws: int
    param_types: dict[str, type]
    source: str
    describe: SweepDescription = field(default_factory=SweepDescription)

    @property
    def keys(self) -> list[str]:
        """The varied dotted keys: the grid's, then the random ones."""
        return [*self.grid, *self.random]

    def __len__(self) -> int:
        return math.prod(len(v) for v in self.grid.values()) * self.n_draws

    def runs(self) -> list[Run]:
        """Every run, in a fixed order (grid in row-major file order, then draws)."""
        rng = np.random.default_rng(self.seed)
        out: list[Run] = []
        combos = itertools.product(*self.grid.values()) if self.grid else [()]
        for combo in combos:
            for _ in range(self.n_draws):
                params = dict(zip(self.grid, combo, strict=True))
                for key, spec in self.random.items():
                    params[key] = _draw(rng, spec, self.param_types[key])
                scenario = copy.deepcopy(self.base)
                for key, value in params.items():
                    _set_dotted(scenario, key, value)
                world, site = resolve_run(self.describe, scenario, f"{self.source}: run {len(out)}")
                rid = run_id(world, self.filters, self.metrics, self.settle_s, self.describe.key())
                out.append(
                    Run(
                        run_id=rid,
                        index=len(out),
                        params=params,
                        scenario=world,
                        filters=self.filters,
                        metrics=self.metrics,
                        settle_s=self.settle_s,
                        metadata=self.describe.metadata,
                        site=site,
                        tool=self.describe.tool,
                    )
                )
        return out


def run_id(
    scenario: dict[str, Any],
    filters: tuple[str, ...],
    metrics: tuple[str, ...],
    settle_s: float | None,
    description: dict[str, Any] | None = None,
) -> str:
    """A stable 16-hex-digit id of a run: SHA-256 of its canonical JSON.

    ``description`` is :meth:`SweepDescription.key`: None (the default description) leaves it
    out, so that the ids of sweeps without one are those they had before descriptions existed.
    """
    data = {"scenario": scenario, "filters": list(filters), "metrics": list(metrics), "settle_s": settle_s}
    if description is not None:
        data["description"] = description
    blob = json.dumps(
        data,
        sort_keys=True,
        separators=(",", ":"),
        default=str,
    )
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def _draw(rng: np.random.Generator, spec: dict[str, Any], kind: type) -> Any:
    if spec["random"] == "uniform":
        value = float(rng.uniform(spec["low"], spec["high"]))
    elif spec["random"] == "normal":
        value = float(rng.normal(spec["mean"], spec["std"]))
    else:
        value = int(rng.integers(spec["low"], spec["high"], endpoint=True))
    return kind(value) if kind in (int, float) else value


def _set_dotted(data: dict[str, Any], key: str, value: Any) -> None:
    *head, leaf = key.split(".")
    for part in head:
        data = data.setdefault(part, {})
    data[leaf] = value


def _field_type(key: str) -> type | None:
    """The Python type of the scenario field a dotted key names, or None when it names none."""
    cls: Any = Scenario
    parts = key.split(".")
    for i, part in enumerate(parts):
        hints = get_type_hints(cls)
        names = {f.name for f in fields(cls)}
        if part not in names or part == "noise":
            return None
        hint = hints[part]
        if is_dataclass(hint):
            if i == len(parts) - 1:
                return None  # a table, not a field
            cls = hint
        elif i == len(parts) - 1:
            return hint
        else:
            return None
    return None


def _merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    out = copy.deepcopy(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict) and key != "noise":
            out[key] = _merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _check_value_type(value: Any, kind: type, where: str, source: str) -> Any:
    if kind is bool:
        if not isinstance(value, bool):
            raise InputError(f"{source}: {where} = {value!r}, expected true or false")
        return value
    if kind is str:
        if not isinstance(value, str):
            raise InputError(f"{source}: {where} = {value!r}, expected a string")
        return value
    if not _is_number(value) or not math.isfinite(value):
        raise InputError(f"{source}: {where} = {value!r}, expected a finite number")
    if kind is int:
        if float(value) != int(value):
            raise InputError(f"{source}: {where} = {value!r}, expected a whole number")
        return int(value)
    return float(value)


def _grid_values(key: str, spec: Any, kind: type, source: str) -> list[Any]:
    where = f"vary.{key!r}"
    if isinstance(spec, list):
        if not spec:
            raise InputError(f"{source}: {where} = [], expected at least one value")
        return [_check_value_type(v, kind, f"{where}[{i}]", source) for i, v in enumerate(spec)]
    if set(spec) != {"start", "stop", "num"}:
        raise InputError(
            f"{source}: {where} = {spec!r}, expected a list, {{start, stop, num}} or "
            f"{{random = {sorted(RANDOM_KINDS)}, ...}}"
        )
    if kind not in (int, float):
        raise InputError(f"{source}: {where}: a range needs a numeric key, {key} is {kind.__name__}")
    num = spec["num"]
    if isinstance(num, bool) or not isinstance(num, int) or num < 1:
        raise InputError(f"{source}: {where}.num = {num!r}, expected a whole number >= 1")
    for end in ("start", "stop"):
        _check_value_type(spec[end], float, f"{where}.{end}", source)
    values = np.linspace(spec["start"], spec["stop"], num).tolist()
    return [_check_value_type(v, kind, f"{where} (value {v!r})", source) for v in values]


def _random_spec(key: str, spec: dict[str, Any], kind: type, source: str) -> dict[str, Any]:
    where = f"vary.{key!r}"
    dist = spec["random"]
    if dist not in RANDOM_KINDS:
        raise InputError(f"{source}: {where}.random = {dist!r}, expected one of {sorted(RANDOM_KINDS)}")
    need = {"random", "n", *RANDOM_KINDS[dist]}
    if set(spec) != need:
        raise InputError(f"{source}: {where} = {spec!r}, expected exactly the keys {sorted(need)}")
    if kind not in (int, float):
        raise InputError(f"{source}: {where}: random draws need a numeric key, {key} is {kind.__name__}")
    if dist == "integers" and kind is not int:
        raise InputError(f"{source}: {where}: 'integers' draws need a whole-number key, {key} is float")
    n = spec["n"]
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise InputError(f"{source}: {where}.n = {n!r}, expected a whole number >= 1")
    a, b = RANDOM_KINDS[dist]
    for name in (a, b):
        _check_value_type(spec[name], int if dist == "integers" else float, f"{where}.{name}", source)
    if dist == "normal" and spec["std"] < 0:
        raise InputError(f"{source}: {where}.std = {spec['std']!r}, expected >= 0")
    if dist != "normal" and spec[b] < spec[a]:
        raise InputError(f"{source}: {where}.high = {spec[b]!r}, expected >= low = {spec[a]!r}")
    return dict(spec)


def _str_list(data: dict[str, Any], key: str, allowed: Any, source: str) -> tuple[str, ...]:
    value = data[key]
    if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
        raise InputError(f"{source}: {key} = {value!r}, expected a non-empty list of names")
    for v in value:
        if v not in allowed:
            raise InputError(f"{source}: {key}: {v!r} is unknown, expected one of {sorted(allowed)}")
    if len(set(value)) != len(value):
        raise InputError(f"{source}: {key} = {value!r}, expected each name once")
    return tuple(value)


def sweep_from_dict(
    data: dict[str, Any],
    source: str = "sweep",
    folder: Path | None = None,
    metadata: str | None = None,
    site: SiteDescription | None = None,
    tool: ToolDescription | None = None,
) -> Sweep:
    """A validated :class:`Sweep` from a parsed sweep file.

    Parameters
    ----------
    data : dict
        The parsed file.
    source : str
        Its name, for messages.
    folder : Path, optional
        Resolves a relative ``base`` (and ``tool``) path.
    metadata, site, tool : optional
        The command line's ``--metadata``, site flags and ``--tool``: they win over the file's keys.
    """
    from rssbench.filter.registry import FILTERS

    for key in data:
        if key not in TOP_KEYS:
            raise InputError(f"{source}: unknown key {key!r}, expected one of {sorted(TOP_KEYS)}")
    for key in ("base", "filters", "vary"):
        if key not in data:
            raise InputError(f"{source}: missing key {key!r}")
    name = data.get("name", Path(source).stem)
    description = data.get("description", "")
    for key, value in (("name", name), ("description", description), ("base", data["base"])):
        if not isinstance(value, str):
            raise InputError(f"{source}: {key} = {value!r}, expected a string")
    seed = data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise InputError(f"{source}: seed = {seed!r}, expected a whole number >= 0")
    filters = _str_list(data, "filters", FILTERS, source)
    metrics = _str_list(data, "metrics", METRICS, source) if "metrics" in data else DEFAULT_METRICS
    settle_s = data.get("settle_s")
    if settle_s is not None and not (_is_number(settle_s) and math.isfinite(settle_s) and settle_s >= 0):
        raise InputError(f"{source}: settle_s = {settle_s!r}, expected a number of seconds >= 0")

    base_name = data["base"]
    base_path = Path(base_name)
    if base_path.suffix == ".toml" and folder is not None and not base_path.is_absolute():
        base_path = folder / base_path
        base_name = str(base_path)
    base = scenario_to_dict(load_scenario(base_name))
    over = data.get("scenario", {})
    if not isinstance(over, dict):
        raise InputError(f"{source}: scenario = {over!r}, expected a table of scenario overrides")
    base = scenario_to_dict(scenario_from_dict(_merge(base, over), f"{source}: [scenario]"))

    vary = data["vary"]
    if not isinstance(vary, dict) or not vary:
        raise InputError(f"{source}: vary = {vary!r}, expected a table of at least one dotted scenario key")
    grid: dict[str, list[Any]] = {}
    random: dict[str, dict[str, Any]] = {}
    types: dict[str, type] = {}
    for key, spec in vary.items():
        kind = _field_type(key)
        if kind is None:
            raise InputError(
                f"{source}: vary.{key!r}: not a scenario field, expected a dotted key such as 'drive.rpm', "
                "'hole.inc_deg', 'ribs.steering_ratio', 'bit.mesh_lateral' or 'seed'"
            )
        types[key] = kind
        if isinstance(spec, dict) and "random" in spec:
            random[key] = _random_spec(key, spec, kind, source)
        elif isinstance(spec, (list, dict)):
            grid[key] = _grid_values(key, spec, kind, source)
        else:
            raise InputError(
                f"{source}: vary.{key!r} = {spec!r}, expected a list, {{start, stop, num}} "
                "or {random = ...}"
            )
    draws = {spec["n"] for spec in random.values()}
    if len(draws) > 1:
        raise InputError(f"{source}: vary: random specs give n = {sorted(draws)}, expected one n for all")
    describe = with_flags(parse_description(data, source, folder), metadata, site, tool)
    _check_description(describe, base, list(vary), source)
    return Sweep(
        name=name,
        description=description,
        base=base,
        seed=seed,
        filters=filters,
        metrics=metrics,
        settle_s=None if settle_s is None else float(settle_s),
        grid=grid,
        random=random,
        n_draws=draws.pop() if draws else 1,
        param_types=types,
        source=source,
        describe=describe,
    )


def _check_description(
    describe: SweepDescription, base: dict[str, Any], keys: list[str], source: str
) -> None:
    """Refuse a varied key the description sets, a tool the simulator cannot be, and a described
    world the scenario cannot hold (the base scenario with the description applied)."""
    check_tool(describe, source)
    fixed = described_keys(describe)
    for key in keys:
        if key in fixed:
            raise InputError(
                f"{source}: vary.{key!r}: set by {fixed[key]} in every run "
                f"({describe.label()}), expected a key the description leaves free"
            )
    if describe.default:
        return
    world, _ = resolve_run(describe, base, f"{source}: base")
    scenario_from_dict(world, f"{source}: the base scenario as the site and tool describe it")


def load_sweep(
    path: str | Path,
    metadata: str | None = None,
    site: SiteDescription | None = None,
    tool: ToolDescription | None = None,
) -> Sweep:
    """Read and validate a sweep file (``metadata``, ``site``, ``tool``: the flags, over its keys)."""
    path = Path(path)
    return sweep_from_dict(read_toml(path, "sweep file"), str(path), path.parent, metadata, site, tool)
