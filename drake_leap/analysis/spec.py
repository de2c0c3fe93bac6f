"""The sweep spec: a base scenario and what varies, expanded into trials (``Scenario``s), before
anything runs and counted before anything is made (``MAX_TRIALS``). Its format is ``sweep``'s
docstring's; ``run_sweep`` runs the trials."""

import itertools
import math
from dataclasses import fields

import numpy as np
from pydrake.common.yaml import yaml_dump, yaml_load, yaml_load_typed

from drake_leap.scenario import Scenario
from drake_leap.typed_yaml import check_unique_keys, read_text_file

SPEC_KEYS = ("base", "grid", "sample")
DISTRIBUTIONS = ("uniform", "log_uniform", "integers", "choice")
# The most trials one sweep may have, counted before any is made: a week of trials on two cores at a
# few seconds each, and about 1 GB of scenarios in memory (docs/sweeps.md).
MAX_TRIALS = 200_000


def field_names():
    return [f.name for f in fields(Scenario)]


def _fail(where, message):
    raise ValueError(f"sweep spec: {where}: {message}")


def _typed(name, value, where):
    """``value`` as the Scenario field ``name`` holds it (Drake's typed YAML: the scenario files' rules)."""
    if name not in field_names():
        _fail(where, f"unknown scenario field '{name}'")
    try:
        return getattr(yaml_load_typed(schema=Scenario, data=yaml_dump({name: value}), defaults=Scenario()), name)
    except (RuntimeError, ValueError, TypeError) as e:
        _fail(where, str(e).splitlines()[0])


def _mapping(value, where, empty_ok=False):
    if not isinstance(value, dict):
        _fail(where, f"expected a mapping, got {value!r}")
    if not value and not empty_ok:
        _fail(where, "is empty")
    return value


def _grid_values(name, value, where):
    """One grid axis: its values, each typed as the field."""
    if name not in field_names():
        _fail(where, f"unknown scenario field '{name}'")
    if isinstance(value, dict):
        if len(value) != 1 or next(iter(value)) not in ("linspace", "logspace", "range"):
            _fail(where, "expected a list, or one of {linspace: [a, b, n]}, {logspace: [a, b, n]}, {range: [a, b]}")
        (kind, args), = value.items()
        count = 2 if kind == "range" else 3
        if not (isinstance(args, list) and len(args) == count and all(_is_number(a) for a in args)):
            _fail(where, f"{kind} needs {count} numbers, got {args!r}")
        size = int(args[1]) - int(args[0]) if kind == "range" else int(args[2])
        if not 1 <= size <= MAX_TRIALS:  # counted before anything is made
            _fail(where, f"{kind} gives {size:,} values: a sweep has 1 to {MAX_TRIALS:,} trials")
        if kind == "range":
            value = list(range(int(args[0]), int(args[1])))
        elif kind == "logspace" and not (args[0] > 0 and args[1] > 0):
            _fail(where, "logspace needs positive ends")
        else:
            space = np.linspace if kind == "linspace" else np.geomspace
            value = [float(v) for v in space(args[0], args[1], int(args[2]))]
        # One kind of number throughout: typed once, by its first (a YAML round trip per value made
        # the largest sweep's 200,000 values take 50 s to expand).
        as_field = type(_typed(name, value[0], f"{where}[0]"))
        return [as_field(v) for v in value]
    if not isinstance(value, list):
        _fail(where, f"expected a list of values, got {value!r}")
    if not value:
        _fail(where, "no values")
    return [_typed(name, v, f"{where}[{i}]") for i, v in enumerate(value)]


def _is_number(x):
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _grid_points(grid):
    """The grid (a mapping, or a list of mappings whose products are joined): a list of {field: value}."""
    grids = grid if isinstance(grid, list) else [grid]
    if not grids:
        _fail("grid", "is empty")
    points = []
    for g, one in enumerate(grids):
        where = "grid" if not isinstance(grid, list) else f"grid[{g}]"
        axes = {name: _grid_values(name, values, f"{where}.{name}") for name, values in _mapping(one, where).items()}
        count = math.prod(len(v) for v in axes.values())
        if len(points) + count > MAX_TRIALS:  # counted before the product is expanded
            _fail(where, f"gives {len(points) + count:,} trials: a sweep has at most {MAX_TRIALS:,}")
        points += [dict(zip(axes, combo)) for combo in itertools.product(*axes.values())]
    return points


def _draws(sample):
    """The sample's draws: a list of ``trials`` {field: value}, reproducible from its ``seed``."""
    sample = _mapping(sample, "sample")
    for key in sample:
        if key not in ("trials", "seed", *DISTRIBUTIONS):
            _fail("sample", f"unknown key '{key}' (expected trials, seed, {', '.join(DISTRIBUTIONS)})")
    trials, seed = sample.get("trials"), sample.get("seed", 0)
    if not (isinstance(trials, int) and not isinstance(trials, bool) and trials > 0):
        _fail("sample.trials", f"expected a positive integer, got {trials!r}")
    if trials > MAX_TRIALS:
        _fail("sample.trials", f"{trials:,} trials: a sweep has at most {MAX_TRIALS:,}")
    if not (isinstance(seed, int) and not isinstance(seed, bool) and seed >= 0):
        _fail("sample.seed", f"expected a non-negative integer, got {seed!r}")
    rng = np.random.default_rng(seed)
    columns, seen = {}, set()
    for kind in DISTRIBUTIONS:
        for name, args in _mapping(sample.get(kind, {}), f"sample.{kind}", empty_ok=True).items():
            where = f"sample.{kind}.{name}"
            if name in seen:
                _fail(where, "drawn twice")
            seen.add(name)
            columns[name] = _draw(kind, name, args, trials, rng, where)
    if not columns:
        _fail("sample", f"no distribution (give one of {', '.join(DISTRIBUTIONS)})")
    return [{name: values[i] for name, values in columns.items()} for i in range(trials)]


def _draw(kind, name, args, trials, rng, where):
    if kind == "choice":
        options = _grid_values(name, args, where)
        return [options[i] for i in rng.integers(0, len(options), trials)]
    if not (isinstance(args, list) and len(args) == 2 and all(_is_number(a) for a in args) and args[0] < args[1]):
        _fail(where, f"expected [low, high] with low < high, got {args!r}")
    low, high = args
    if kind == "integers":
        _typed(name, int(low), where)
        return [int(v) for v in rng.integers(int(low), int(high), trials)]
    _typed(name, float(low), where)
    if kind == "uniform":
        return [float(v) for v in rng.uniform(low, high, trials)]
    if low <= 0:
        _fail(where, "log_uniform needs a positive low end")
    return [float(v) for v in np.exp(rng.uniform(math.log(low), math.log(high), trials))]


def expand(spec, base: Scenario = None):
    """The trials of a spec (a dict as in the module docstring), in order: grid points, then draws.

    Args:
        spec: {"base": {...}, "grid": {...} or [...], "sample": {...}}; each key optional.
        base: the scenario the spec's ``base`` fields are applied to (default ``Scenario()``).

    Returns:
        list of Scenario.

    Raises:
        ValueError: one line naming the first problem (an unknown key or field, an empty grid, a value
            of the wrong type), before anything runs.
    """
    if not isinstance(spec, dict):
        raise ValueError(f"sweep spec: expected a mapping with {', '.join(SPEC_KEYS)}, got {spec!r}")
    for key in spec:
        if key not in SPEC_KEYS:
            _fail(key, f"unknown key (expected {', '.join(SPEC_KEYS)})")
    fixed = {name: _typed(name, v, f"base.{name}")
             for name, v in _mapping(spec.get("base", {}), "base", empty_ok=True).items()}
    points = _grid_points(spec["grid"]) if "grid" in spec else [{}]
    draws = _draws(spec["sample"]) if "sample" in spec else [{}]
    both = set().union(*points) & set().union(*draws)
    if both:
        _fail("sample", f"'{sorted(both)[0]}' is also in the grid")
    if len(points) * len(draws) > MAX_TRIALS:
        _fail("sample", f"the grid's {len(points):,} points times {len(draws):,} draws is {len(points) * len(draws):,} "
                        f"trials: a sweep has at most {MAX_TRIALS:,}")
    base = (base or Scenario()).with_changes(**fixed)
    return [base.with_changes(**point, **draw) for point in points for draw in draws]


def load_spec(path, base: Scenario = None):
    """The trials of a spec file (YAML); a bad file or spec raises ValueError with one line."""
    try:
        text = read_text_file(path, "sweep spec")
        check_unique_keys(text)
        spec = yaml_load(data=text)
    except OSError as e:
        raise ValueError(f"sweep spec {path}: {e.strerror}") from None
    except ValueError:  # read_text_file's, which names the file
        raise
    except Exception as e:  # PyYAML's parse errors, through Drake
        mark = getattr(e, "problem_mark", None)
        where = f", line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise ValueError(f"sweep spec {path}{where}: {getattr(e, 'problem', None) or str(e).splitlines()[0]}") from None
    return expand(spec, base)
