"""`benchmarks/physics_bench.py --combine`: runs over other tasks, or over one task's other
start conditions, merge into one result; a repeated entry is refused."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[2] / "benchmarks" / "physics_bench.py"


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("physics_bench_under_test", BENCH)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up there
    try:
        spec.loader.exec_module(module)
        yield module
    finally:
        sys.modules.pop(spec.name, None)


def _run(bench, tmp_path, name, placement, conditions, grasp=None, records=1):
    out = {
        "format": bench.FORMAT,
        "version": bench.VERSION,
        "placement": placement,
        "placement_rndf": placement,
        "grasp": grasp or {},
        "config": {"seed": 3, "trials": 2, "judge": "both", "conditions": conditions},
        "seconds": 10.0,
        "records": [{"run": name}] * records,
    }
    path = tmp_path / f"{name}.json"
    path.write_text(json.dumps(out))
    return path


def test_conditions_of_one_task_and_other_tasks_merge(bench, tmp_path):
    up = _run(bench, tmp_path, "up", {"mug_on_tree": {"trials": 2, "upright": 0.5}}, ["upright"])
    arb = _run(
        bench, tmp_path, "arb", {"mug_on_tree": {"trials": 2, "arbitrary": 1.0}}, ["arbitrary"]
    )
    rest = _run(
        bench,
        tmp_path,
        "rest",
        {"bowl_on_mug": {"trials": 2, "upright": 1.0, "arbitrary": 0.5}},
        ["upright", "arbitrary"],
        grasp={"mug": {"rate": 1.0, "trials": 2}},
    )
    out = bench.combine([up, arb, rest])
    assert out["placement"]["mug_on_tree"] == {"trials": 2, "upright": 0.5, "arbitrary": 1.0}
    assert out["placement_rndf"]["bowl_on_mug"]["arbitrary"] == 0.5
    assert out["grasp"] == {"mug": {"rate": 1.0, "trials": 2}}
    assert out["config"]["conditions"] == ["upright", "arbitrary"]
    assert len(out["records"]) == 3 and out["seconds"] == 10.0


def test_a_repeated_condition_or_grasp_is_refused(bench, tmp_path):
    a = _run(bench, tmp_path, "a", {"mug_on_tree": {"trials": 2, "upright": 0.5}}, ["upright"])
    b = _run(bench, tmp_path, "b", {"mug_on_tree": {"trials": 2, "upright": 1.0}}, ["upright"])
    with pytest.raises(SystemExit, match="repeats placement 'mug_on_tree'"):
        bench.combine([a, b])
    g1 = _run(bench, tmp_path, "g1", {}, ["upright"], grasp={"mug": {"rate": 1.0, "trials": 2}})
    g2 = _run(bench, tmp_path, "g2", {}, ["upright"], grasp={"mug": {"rate": 0.5, "trials": 2}})
    with pytest.raises(SystemExit, match="repeats grasp 'mug'"):
        bench.combine([g1, g2])
