"""docs/equations.md maps every equation of the paper to functions that exist and cite it."""

import importlib
import os
import re

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _rows():
    with open(os.path.join(ROOT, "docs", "equations.md"), encoding="utf-8") as f:
        for line in f:
            cells = [c.strip() for c in re.split(r"(?<!\\)\|", line)[1:-1]]   # not at "\|"
            if len(cells) == 4 and cells[0] not in ("Eq.", "---"):
                yield cells


def _function(dotted):
    module, *path = dotted.split(".")
    obj = importlib.import_module(f"creeper_addon.{module}")
    for name in path:
        obj = getattr(obj, name)
    return obj


def _numbers(eq):
    low, _, high = eq.partition("–")
    return set(range(int(low), int(high or low) + 1)) if low.isdigit() else set()


def test_every_equation_of_the_paper_has_a_row():
    assert set().union(*(_numbers(eq) for eq, *_ in _rows())) == set(range(1, 21))


def test_every_function_named_exists_and_cites_its_equation():
    for eq, _, where, _ in _rows():
        if where == "not used":
            continue
        names = re.findall(r"`([a-z_]+(?:\.[A-Za-z_]+)+)`", where)
        assert names, eq
        cited = set()
        for name in names:
            for low, high in re.findall(r"[Ee]qs?\. (\d+)(?:\s*[-–]\s*(\d+))?",
                                        _function(name).__doc__ or ""):
                cited.update(range(int(low), int(high or low) + 1))
        assert _numbers(eq) <= cited, (eq, names)
