"""Studies without the pools: the schema and its errors, variants, the table, success, plots.

The runs here are in this process (an inline executor) and short; the process pool and Ray are
tested in test_sweep_run.py.
"""

from __future__ import annotations

import math
import textwrap
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from wbc.config import load_scenario
from wbc.errors import ConfigError
from wbc.sweep import bundled_studies, load_study, make_variants, read_table, run_study
from wbc.sweep.engine import succeeded, table_columns
from wbc.sweep.plots import plot_study, success_fractions
from wbc.sweep.runner import Task, collect, run_variant
from wbc.sweep.store import ResultStore, format_cell, parse_cell

AOB = "{type: aob, t_s: 0.23, K_v: 100.0, q: [0.0, 0.0, 0.03]}"


def write(tmp_path: Path, text: str, name: str = "study.yaml") -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def small_study(tmp_path: Path, *, duration: float = 0.2, extra: str = "") -> Path:
    return write(
        tmp_path,
        f"""\
        schema_version: 1
        name: small
        scenario: puma560_two_contacts
        overrides: {{duration: {duration}}}
        parameters:
          - {{name: stiffness_ratio, field: plant.stiffness_scale, values: [1.0, 3.0]}}
          - name: controller
            field: contacts.*.force_controller
            values: {{AOB: {AOB}, PI: {{type: pi}}}}
        seeds: [1, 2]
        metrics: [rms_error_N, settling_time_max_s]
        success: {{rms_error_N: 3.0}}
        {extra}
        """,
    )


class Inline:
    """Runs the variants one after the other in this process (the engine's logic, no pool)."""

    workers = 1

    def __init__(self, fn: Any = run_variant) -> None:
        self.fn = fn
        self.ran: list[int] = []

    def run(self, tasks: Iterable[Task], on_row: Any) -> None:
        for task in tasks:
            self.ran.append(task.index)
            on_row(task, self.fn(task))

    def close(self) -> None:
        pass


# --------------------------------------------------------------------------- schema errors
@pytest.mark.parametrize(
    ("body", "line", "field", "words"),
    [
        (
            "parameters:\n  - {name: k, feld: plant.stiffness_scale, values: [1]}\n",
            5,
            "parameters.0.feld",
            "allowed keys: name, field, values, range",
        ),
        (
            "parameters:\n  - {name: k, field: plant.stiffness_scale}\n",
            5,
            "parameters.0",
            "exactly one of 'values' or 'range'",
        ),
        (
            "metrics: [rms_error_N, settle]\n",
            4,
            "metrics",
            "unknown metric 'settle'; metrics: settling_time_max_s",
        ),
        (
            "parameters:\n  - {name: k, field: 'plant..x', values: [1]}\n",
            5,
            "parameters.0.field",
            "must be a dotted scenario field",
        ),
        (
            "parameters:\n  - {name: k, field: plant.stiffness_scale, range: {low: 1, high: 2}}\n",
            5,
            "parameters.0.range",
            "needs 'steps'",
        ),
        (
            "parameters:\n  - {name: k, field: plant.stiffness_scale,"
            " range: {low: 2, high: 1, steps: 3}}\n",
            5,
            "parameters.0.range",
            "high (1) must be ≥ low (2)",
        ),
        ("plots: {x: stiffness}\n", 4, "plots.x", "unknown axis 'stiffness'; axes: scenario, seed"),
        ("sampling: {type: random}\n", 4, "sampling", "needs 'samples'"),
        (
            "parameters:\n  - {name: seed, field: plant.seed, values: [1]}\n",
            4,
            "parameters",
            "'seed' is a column of its own",
        ),
    ],
)
def test_a_bad_study_names_its_file_line_and_field(tmp_path, body, line, field, words):
    path = write(tmp_path, f"schema_version: 1\nname: s\nscenario: puma560_two_contacts\n{body}")
    with pytest.raises(ConfigError) as err:
        load_study(path)
    assert err.value.file == str(path)
    assert err.value.line == line
    assert err.value.field == field
    assert words in str(err.value)


@pytest.mark.parametrize(
    ("param", "line", "field", "words"),
    [
        # a value the scenario's own schema refuses: the scenario's range, at the value's line
        (
            "{name: k, field: plant.stiffness_scale, values: [1.0, -2.0]}",
            5,
            "parameters.0.values.1",
            "must be a finite number in [0.01, 100]",
        ),
        (
            "{name: k, field: plant.stiffness_scale, range: {low: 0.001, high: 1, steps: 2}}",
            5,
            "parameters.0.range",
            "[0.01, 100]",
        ),
        # a mistyped scenario field: the schema's own suggestion
        (
            "{name: k, field: plant.stifness_scale, values: [1.0]}",
            5,
            "parameters.0.values.0",
            "did you mean 'stiffness_scale'?",
        ),
        # a path through something that is not there
        (
            "{name: k, field: plants.noise.variance, values: [1.0]}",
            5,
            "parameters.0.field",
            "the scenario has no field 'plants'",
        ),
        (
            "{name: k, field: contacts.7.stiffness, values: [1.0]}",
            5,
            "parameters.0.field",
            "contacts is a list of 2 items: use an index 0 to 1 or '*'",
        ),
        (
            "{name: c, field: contacts.*.force_controller, values: {X: {type: pid}}}",
            5,
            "parameters.0.values.X",
            "unknown type 'pid'",
        ),
    ],
)
def test_a_value_the_scenario_refuses_is_an_error_at_its_line(tmp_path, param, line, field, words):
    path = write(
        tmp_path,
        f"schema_version: 1\nname: s\nscenario: puma560_two_contacts\nparameters:\n  - {param}\n",
    )
    study = load_study(path)
    with pytest.raises(ConfigError) as err:
        make_variants(study)
    assert (err.value.file, err.value.line, err.value.field) == (str(path), line, field)
    assert words in str(err.value)


def test_an_unknown_scenario_or_override_is_an_error_of_the_study(tmp_path):
    path = write(tmp_path, "schema_version: 1\nname: s\nscenario: puma560_nothing\n")
    with pytest.raises(ConfigError, match="field 'scenario': unknown scenario 'puma560_nothing'"):
        make_variants(load_study(path))
    path = write(
        tmp_path,
        "schema_version: 1\nname: s\nscenario: puma560_two_contacts\n"
        "overrides:\n  duration: -1.0\n",
    )
    with pytest.raises(ConfigError) as err:
        make_variants(load_study(path))
    assert (err.value.line, err.value.field) == (5, "overrides.duration")


def test_every_bundled_study_makes_its_variants():
    assert {"stiffness_mismatch", "seeds", "talos_wall_stiffness"} <= set(bundled_studies())
    counts = {name: len(make_variants(load_study(name))) for name in bundled_studies()}
    assert counts["stiffness_mismatch"] == 7 * 3 * 3 * 3
    assert counts["seeds"] == 2 * 50
    assert counts["talos_wall_stiffness"] == 4 * 2 * 2


# --------------------------------------------------------------------------- variants
def test_grid_variants_set_the_fields_and_have_stable_distinct_keys(tmp_path):
    study = load_study(small_study(tmp_path))
    vs = make_variants(study)
    assert len(vs) == 2 * 2 * 2  # stiffness × controller × seeds, seeds innermost
    assert [v.index for v in vs] == list(range(8))
    assert [(v.labels["stiffness_ratio"], v.labels["controller"], v.seed) for v in vs[:4]] == [
        (1.0, "AOB", 1),
        (1.0, "AOB", 2),
        (1.0, "PI", 1),
        (1.0, "PI", 2),
    ]
    for v in vs:
        assert v.data["plant"]["stiffness_scale"] == v.labels["stiffness_ratio"]
        assert v.data["plant"]["seed"] == v.seed
        assert v.data["duration"] == 0.2
        types = {c["force_controller"]["type"] for c in v.data["contacts"]}
        assert types == {"aob" if v.labels["controller"] == "AOB" else "pi"}
        # everything else is the scenario as written
        base = load_scenario("puma560_two_contacts").spec.model_dump(mode="json")
        assert v.data["environment"] == base["environment"]
        assert v.data["motion"] == base["motion"]
    keys = [v.key for v in vs]
    assert len(set(keys)) == len(keys)
    assert keys == [v.key for v in make_variants(study)]  # the same study, the same keys
    other = make_variants(study, metrics_id=("rms_error_N",))
    assert not set(keys) & {v.key for v in other}  # other metrics: other results


def test_random_variants_are_seeded_draws_within_their_ranges(tmp_path):
    text = """\
        schema_version: 1
        name: r
        scenario: puma560_two_contacts
        parameters:
          - {name: k, field: plant.stiffness_scale, range: {low: 0.25, high: 5.0, scale: log}}
          - {name: m, field: plant.mass_scale, range: {low: 0.7, high: 1.3}}
          - {name: c, field: controller.type, values: [analytic, hqp]}
        sampling: {type: random, samples: 200, seed: SEED}
        """
    a = make_variants(load_study(write(tmp_path, text.replace("SEED", "3"))))
    b = make_variants(load_study(write(tmp_path, text.replace("SEED", "3"))))
    c = make_variants(load_study(write(tmp_path, text.replace("SEED", "4"))))
    draws = np.array([[v.labels["k"], v.labels["m"]] for v in a])
    assert len(a) == 200
    assert [v.labels for v in a] == [v.labels for v in b]
    assert [v.labels for v in a] != [v.labels for v in c]
    assert draws[:, 0].min() >= 0.25
    assert draws[:, 0].max() <= 5.0
    assert draws[:, 1].min() >= 0.7
    assert draws[:, 1].max() <= 1.3
    # log-uniform: the log of the draws is uniform, its mean the middle of the log interval
    mid = 0.5 * (math.log(0.25) + math.log(5.0))
    assert abs(np.mean(np.log(draws[:, 0])) - mid) < 0.2
    assert abs(np.mean(draws[:, 1]) - 1.0) < 0.04
    assert {v.labels["c"] for v in a} == {"analytic", "hqp"}
    assert all(v.data["controller"]["type"] == v.labels["c"] for v in a)


def test_a_combination_the_scenario_refuses_is_an_invalid_row(tmp_path):
    # each rate is fine alone; control 1000 Hz with physics 7500 Hz is not a whole multiple
    path = write(
        tmp_path,
        """\
        schema_version: 1
        name: rates
        scenario: puma560_two_contacts
        overrides: {duration: 0.05}
        parameters:
          - {name: control, field: control_rate, values: [500.0, 1000.0]}
          - {name: physics, field: plant.physics_rate, values: [5000.0, 7500.0]}
        metrics: [rms_error_N]
        """,
    )
    inline = Inline()
    run = run_study(path, tmp_path / "out", executor=inline, plots=False)
    by = {(r["control"], r["physics"]): r for r in run.rows}
    bad = by[1000.0, 7500.0]
    assert bad["status"] == "invalid"
    assert "field plant.physics_rate" in bad["reason"]
    assert "whole multiple" in bad["reason"]
    assert bad["success"] is False
    assert bad["index"] not in inline.ran  # never sent to a worker
    assert all(r["status"] == "ok" for k, r in by.items() if k != (1000.0, 7500.0))


# --------------------------------------------------------------------------- one variant
def test_a_variant_is_the_run_wbc_run_makes(tmp_path):
    """The same build, loop and metrics as `wbc run`: the metrics of the row are its metrics."""
    from wbc.report import compute_metrics
    from wbc.scenario import build_scenario
    from wbc.simulation import Simulation

    study = load_study(small_study(tmp_path, duration=0.7))  # past the 0.5 s of the transient
    v = make_variants(study)[5]
    metrics = ("rms_error_N", "peak_coupling_N", "saturated_ticks")
    row = run_variant(Task(v.index, v.key, v.data, v.source, metrics, ("table", "board")))
    loaded = load_scenario("puma560_two_contacts")
    spec = loaded.spec.model_validate(v.data)
    report = compute_metrics(Simulation(build_scenario(type(loaded)(spec, None, {}))).run())
    assert row["status"] == "ok"
    assert row["reason"] is None
    for ch in ("table", "board"):
        assert row[f"{ch}.rms_error_N"] == report["channels"][ch]["rms_error_N"]
        assert row[f"{ch}.peak_coupling_N"] == report["channels"][ch]["peak_coupling_N"]
    assert row["worst.rms_error_N"] == max(
        report["channels"][c]["rms_error_N"] for c in report["channels"]
    )
    assert row["saturated_ticks"] == report["saturated_ticks"]


def test_settling_is_inf_when_a_step_never_settles_and_none_without_steps():
    task = Task(0, "k", {}, None, ("settling_time_max_s",), ("a", "b", "c"))
    report = {
        "channels": {
            "a": {"steps": [{"settling_time_s": 0.2}, {"settling_time_s": 0.3}]},
            "b": {"steps": [{"settling_time_s": 0.1}, {"settling_time_s": None}]},
            "c": {"steps": []},
        }
    }
    cells = collect(report, task)
    assert cells["a.settling_time_max_s"] == 0.3
    assert cells["b.settling_time_max_s"] == math.inf
    assert cells["c.settling_time_max_s"] is None
    assert cells["worst.settling_time_max_s"] == math.inf


def test_an_aborted_run_and_an_exception_are_rows_with_their_reason(tmp_path, monkeypatch):
    study = load_study(small_study(tmp_path))
    v = make_variants(study)[0]
    data = {**v.data, "plant": {**v.data["plant"], "torque_noise": 1e4}}  # the plant diverges
    row = run_variant(Task(0, "k", data, None, ("ticks",), ("table", "board")))
    assert row["status"] == "aborted"
    assert row["reason"].startswith("UnstableSimulation at t = ")
    assert 0 < row["ticks"] < 100  # the partial run is still measured (0.2 s is 100 ticks)

    import wbc.simulation

    def boom(*args: Any, **kwargs: Any) -> None:
        raise RuntimeError("a bug")

    monkeypatch.setattr(wbc.simulation.Simulation, "run", boom)
    row = run_variant(Task(0, "k", v.data, None, ("rms_error_N",), ("table", "board")))
    assert row["status"] == "error"
    assert row["reason"] == "unexpected RuntimeError: a bug"
    assert row["wall_time_s"] >= 0.0


def test_success_needs_a_complete_run_meeting_every_bound():
    ok = {"status": "ok", "worst.settling_time_max_s": 0.3, "worst.rms_error_N": 1.0}
    assert succeeded(ok, {"settling_time_max_s": 0.5, "rms_error_N": 1.0})
    assert not succeeded(ok, {"settling_time_max_s": 0.25})
    assert not succeeded({**ok, "worst.settling_time_max_s": math.inf}, {"settling_time_max_s": 9})
    assert succeeded({**ok, "worst.settling_time_max_s": None}, {"settling_time_max_s": 0.5})
    assert not succeeded({**ok, "status": "aborted"}, {})


# --------------------------------------------------------------------------- the table
def test_cells_round_trip_exactly():
    for v in (None, True, False, 3, -7, 0.1 + 0.2, 1e-300, math.inf, "PI", "4x paper"):
        assert parse_cell(format_cell(v)) == v
    assert format_cell(math.inf) == "inf"


def test_a_resumed_study_runs_only_what_is_missing(tmp_path):
    path = small_study(tmp_path)
    first = Inline()
    run = run_study(path, tmp_path / "out", executor=first, plots=False)
    assert run.ran == 8
    assert run.reused == 0
    table = (tmp_path / "out" / "results.csv").read_text()
    # lose the last three rows, the last of them cut in the middle (a kill while writing)
    lines = table.splitlines(keepends=True)
    (tmp_path / "out" / "results.csv").write_text("".join(lines[:-3]) + lines[-3][:17])
    again = Inline()
    run = run_study(path, tmp_path / "out", executor=again, plots=False)
    assert again.ran == [5, 6, 7]
    assert (run.reused, run.ran, run.total) == (5, 3, 8)
    rerun = read_table(tmp_path / "out" / "results.csv")
    before = {r["index"]: r for r in read_table_from_text(table)}
    for r in rerun:  # the first five rows are the old ones, untouched (same wall times)
        if r["index"] < 5:
            assert r == before[r["index"]]
        else:
            assert r["wall_time_s"] != before[r["index"]]["wall_time_s"]
    assert [r["index"] for r in rerun] == list(range(8))
    nothing = Inline()
    run = run_study(path, tmp_path / "out", executor=nothing, plots=False)
    assert nothing.ran == []
    assert run.reused == 8


def read_table_from_text(text: str) -> list[dict[str, Any]]:
    import tempfile

    with tempfile.NamedTemporaryFile("w", suffix=".csv", delete=False) as fh:
        fh.write(text)
    return read_table(fh.name)


def test_a_folder_of_another_study_or_other_files_is_refused(tmp_path):
    run_study(small_study(tmp_path), tmp_path / "out", executor=Inline(), plots=False)
    changed = small_study(tmp_path, duration=0.25)  # the same columns, other runs
    with pytest.raises(ConfigError, match=r"holds 8 row\(s\) of variants that are not in"):
        run_study(changed, tmp_path / "out", executor=Inline(), plots=False)
    other = small_study(tmp_path, extra="plots: {x: controller}").read_text()
    other = other.replace("metrics: [rms_error_N, settling_time_max_s]", "metrics: [rms_error_N]")
    with pytest.raises(ConfigError, match="is the table of another study"):
        run_study(write(tmp_path, other, "o.yaml"), tmp_path / "out", executor=Inline())
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("keep me")
    with pytest.raises(ConfigError, match=r"holds files that are not a study's \(notes.txt\)"):
        run_study(small_study(tmp_path), tmp_path / "mine", executor=Inline())


def test_the_store_keeps_every_row_synced(tmp_path):
    store = ResultStore(tmp_path, ["index", "key", "x"], {"a": 0, "b": 1})
    store.add({"index": 1, "key": "b", "x": 0.5})
    # on disk at once, before close
    assert read_table(tmp_path / "results.csv") == [{"index": 1, "key": "b", "x": 0.5}]
    store.add({"index": 0, "key": "a", "x": None})
    assert [r["index"] for r in store.finish()] == [0, 1]
    assert [r["key"] for r in read_table(tmp_path / "results.csv")] == ["a", "b"]


# --------------------------------------------------------------------------- plots
def test_the_success_map_counts_each_cell(tmp_path):
    study = load_study(small_study(tmp_path, extra="plots: {x: stiffness_ratio, y: seed}"))
    spec = study.spec
    rows = []
    for i, (k, c, seed, status, success) in enumerate(
        [
            (1.0, "AOB", 1, "ok", True),
            (1.0, "AOB", 1, "ok", False),
            (3.0, "AOB", 1, "aborted", False),
            (3.0, "PI", 2, "ok", True),
        ]
    ):
        rows.append(
            {"index": i, "stiffness_ratio": k, "controller": c, "seed": seed, "status": status}
            | {"success": success, "worst.settling_time_max_s": 0.2}
        )
    maps = success_fractions(rows, spec)
    assert list(maps) == ["AOB", "PI"]  # one panel per controller, the third axis
    xs, ys, frac, counts = maps["AOB"]
    assert (xs, ys) == ([1.0, 3.0], [1, 2])
    assert frac[0, 0] == 0.5
    assert counts[0][0] == (1, 2, 0)
    assert frac[0, 1] == 0.0
    assert counts[0][1] == (0, 1, 1)
    assert np.isnan(frac[1, 0])
    assert counts[1][0] is None
    written = plot_study(rows, spec, tmp_path)
    assert set(written) == {"success_map", "settling"}
    assert all(p.stat().st_size > 10_000 for p in written.values())


def test_table_columns_name_every_channel_and_the_worst():
    study = load_study("stiffness_mismatch")
    cols = table_columns(study.spec, ["table", "board"])
    assert cols[:6] == ["index", "key", "scenario", "stiffness_ratio", "noise", "controller"]
    assert "table.settling_time_max_s" in cols
    assert "board.rms_error_N" in cols
    assert "worst.peak_coupling_percent_of_step" in cols
    assert cols[-2:] == ["wall_time_s", "worker"]


def test_the_readme_study_is_a_valid_study(tmp_path):
    readme = (Path(__file__).resolve().parent.parent / "README.md").read_text()
    section = readme.split("## Robustness studies", 1)[1]
    example = section.split("```yaml\n", 1)[1].split("```", 1)[0]
    vs = make_variants(load_study(write(tmp_path, example)))
    assert len(vs) == 7 * 2 * 3 * 5 * 3
    assert {v.data["plant"]["mass_scale"] for v in vs} == {0.7, 0.85, 1.0, 1.15, 1.3}
    assert all(v.invalid is None for v in vs)
