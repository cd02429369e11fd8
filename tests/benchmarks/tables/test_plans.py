"""The study tables' plans and paired renders by hand: Tables III-VI and the operating-point
sweep."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from benchmarks.tables.plans import SCALES, plan_table3
from benchmarks.tables.store import cell_key


def _load_row(policy: str, load: str, seed: int, mpt: float, **metrics: object) -> dict:
    config = {"table": "5", "kind": "simulate", "map": "small", "seed": seed, "run": 0}
    config.update(policy=policy, load=load)
    if policy == "hybrid-km":
        config.update(predictor="historical-average", horizon=10)
    elif policy in ("oracle-km", "clairvoyant-km"):
        config["horizon"] = 10
    values = {"mpt_min": mpt, "err_pickup": mpt / 10, "mtr": 0.01, "utilisation": 0.75}
    values.update(metrics)  # type: ignore[arg-type]
    return {"key": cell_key(config), "config": config, "metrics": values}


def test_table5__reductions_are_paired_per_scenario_by_hand() -> None:
    from benchmarks.tables.headroom import reductions, render_table5

    rows = [
        _load_row("classic-km", "moderate", 0, 0.8, utilisation=0.74),
        _load_row("classic-km", "moderate", 1, 0.8, utilisation=0.76),
        _load_row("null-km", "moderate", 0, 1.0),
        _load_row("null-km", "moderate", 1, 0.5),
        _load_row("oracle-km", "moderate", 0, 0.6),  # 40 % below its own null-km
        _load_row("oracle-km", "moderate", 1, 0.4),  # 20 % below
        _load_row("hybrid-km", "moderate", 0, 0.9, mtr=0.02),
        _load_row("hybrid-km", "moderate", 1, 0.45, mtr=0.02),
        _load_row("dwell-km", "moderate", 0, 0.8),  # hybrid 12.5 % below it, then 10 % above
        _load_row("dwell-km", "moderate", 1, 0.5),
    ]
    entry = reductions(rows)[("small", "moderate")]
    vs_dwell = entry["policies"]["hybrid-km (historical-average)"]["vs_dwell"]
    # 1 - 0.9 / 0.8 = -12.5 %, 1 - 0.45 / 0.5 = +10 %: mean -1.25, d = 22.5 -> 6.353 d = 142.9.
    assert vs_dwell[0] == pytest.approx(-1.25) and vs_dwell[1] == pytest.approx(142.94, rel=1e-3)
    assert entry["policies"]["dwell-km"]["vs_dwell"] is None
    assert entry["policies"]["dwell-km"]["mpt_min"][0] == pytest.approx(10.0)  # 20 % and 0 %
    mean, ci, n = entry["policies"]["oracle-km"]["mpt_min"]
    # Paired 40 and 20 %: mean 30 (not 1 - 0.5 / 0.75 = 33 % of the pooled means), half-width
    # t(0.975, 1) * sd / sqrt 2 = 12.706 * 14.142 / 1.414 = 127.06.
    assert (mean, n) == (pytest.approx(30.0), 2) and ci == pytest.approx(127.06, rel=1e-3)
    assert entry["policies"]["hybrid-km (historical-average)"]["mpt_min"][0] == pytest.approx(10.0)
    assert entry["utilisation"][0] == pytest.approx(75.0)
    assert entry["null_mpt"][0] == pytest.approx(0.75)
    header, body, records = render_table5(rows, ["small"], ["moderate", "saturated"])
    assert header[5:7] == ["MPT reduction (%)", "MPT vs dwell-km (%)"]
    assert [r[4] for r in body] == ["dwell-km", "hybrid-km (historical-average)", "oracle-km"]
    assert body[2][5].text == "30.0 ± 127.1"
    assert [body[0][6].text, body[1][6].text] == [
        "-",
        "-1.3 ± 142.9",
    ]  # -1.25 rounds away from zero in float
    assert records[2]["mtr_pct"]["mean"] == pytest.approx(1.0)
    assert records[1]["mpt_vs_dwell_pct"]["mean"] == pytest.approx(-1.25)


def test_table5_and_6__plans_cover_every_load_policy_and_variant() -> None:
    from benchmarks.tables.ablation import CHANGES, DWELL_VARIANT, plan_table6, variants
    from benchmarks.tables.plans import plan_table5

    scale = dataclasses.replace(SCALES["smoke"], maps=("small",), scenarios=2)
    trains, cells = plan_table5(scale, "historical-average")
    assert not trains  # a statistical predictor needs no training cell
    assert {c["load"] for c in cells} == {"light", "moderate", "heavy", "saturated"}
    assert len(cells) == 4 * 2 * 6  # classic, null, dwell, oracle, clairvoyant, hybrid (HA)
    assert sum(c["policy"] == "dwell-km" for c in cells) == 4 * 2
    learned_trains, learned_cells = plan_table5(scale, "stgcn")
    assert len(learned_trains) == 4 * 2 and len(learned_cells) == 4 * 2 * 7
    assert all("-moderate-" in c["checkpoint"] or c.get("load") != "moderate"
               for c in learned_cells if c.get("checkpoint"))  # fmt: skip
    table6 = plan_table6(["small"], [0], "moderate", "historical-average", 7.0)
    assert len(variants()) == 2 + 2 * len(CHANGES)
    # null-km and dwell-km once, then both policies per slot variant and the default.
    assert len(table6) == 2 + 2 * (len(variants()) + 1)
    default = [c for c in table6 if c.get("variant") == DWELL_VARIANT]
    # hybrid-km as it ships (the dwell floor), and oracle-km on the same floor.
    assert [c["options"] for c in default] == [{}, {"floor": "dwell"}]
    v0 = next(
        c for c in table6 if c.get("variant", "").startswith("v0 (") and c["policy"] == "oracle-km"
    )
    assert v0["options"]["sector_lock"] is True and v0["options"]["hold_s"] is None
    full = next(c for c in table6 if c.get("variant") == "full redesign")
    assert full["options"] == {"floor": "none"}  # the paper's slots, whose changes it measures


def test_table6__renders_paired_reductions_by_hand() -> None:
    from benchmarks.tables.ablation import DWELL_VARIANT, render_table6

    def row(policy: str, seed: int, mpt: float, variant: str | None = None) -> dict:
        config = {"table": "6", "kind": "simulate", "map": "small", "seed": seed, "run": 0}
        config.update(policy=policy, load="moderate")
        if variant:
            config.update(variant=variant, horizon=10, options={})
        if policy == "hybrid-km":
            config["predictor"] = "historical-average"
        return {"config": config, "metrics": {"mpt_min": mpt, "mtr": 0.01}}

    rows = [row("null-km", 0, 1.0), row("oracle-km", 0, 0.7, "full redesign")]
    rows += [row("dwell-km", 0, 0.8), row("hybrid-km", 0, 0.6, DWELL_VARIANT)]
    header, body, records = render_table6(rows, ["small"])
    first = next(i for i, r in enumerate(body) if r[0] == "full redesign")
    assert [c.text for c in body[first][2:]] == ["-", "-", "-", "-"]  # no hybrid-km row there
    line = body[first + 1]
    # 0.7 against null-km's 1.0: 30 %; against dwell-km's 0.8: 1 - 0.7 / 0.8 = 12.5 %.
    assert line[1] == "oracle-km" and [c.text for c in line[2:]] == ["0.70", "30.0", "12.5", "1.00"]
    assert header[2:] == [
        "small MPT (min)", "small vs null-km (%)", "small vs dwell-km (%)", "small MTR (%)"
    ]  # fmt: skip
    assert body[0][:2] == ["-", "dwell-km"] and [c.text for c in body[0][2:]] == [
        "0.80", "20.0", "-", "1.00"
    ]  # fmt: skip
    default = next(r for r in body if r[0] == DWELL_VARIANT)
    assert [c.text for c in default[2:5]] == ["0.60", "40.0", "25.0"]  # 1 - 0.6 / 0.8
    assert records[0]["small"]["vs_dwell_pct"] is None


def test_plan_table3__train_loss_mse_enters_the_training_key_checkpoint_and_row_name() -> None:
    from benchmarks.labels import policy_label
    from benchmarks.tables.cells import checkpoint_path

    smoke = dataclasses.replace(SCALES["smoke"], maps=("small",), scenarios=1)
    assert smoke.train_loss == "mse"  # the default: pre-scheduling acts on the mean
    mae = dataclasses.replace(smoke, train_loss="mae")
    trains_mae, sims_mae = plan_table3(mae, "tdtgcn", horizons=(10,))
    assert "loss" not in trains_mae[0]  # MAE keeps the keys of earlier stores
    trains, sims = plan_table3(smoke, "tdtgcn", horizons=(10,))
    assert trains[0]["loss"] == "mse" and cell_key(trains[0]) != cell_key(trains_mae[0])
    assert checkpoint_path(Path("."), trains[0]).name.endswith("-e2-w1000-d7-mse.pt")
    hybrid = next(c for c in sims if c["policy"] == "hybrid-km")
    assert hybrid["train_loss"] == "mse" and hybrid["checkpoint"].endswith("-mse.pt")
    assert policy_label(hybrid) == "hybrid-km (tdtgcn, mse loss)"
    plain = next(c for c in sims_mae if c["policy"] == "hybrid-km")
    assert policy_label(plain) == "hybrid-km (tdtgcn)"
    null_keys = {cell_key(c) for c in sims if c["policy"] == "null-km"}
    assert null_keys == {cell_key(c) for c in sims_mae if c["policy"] == "null-km"}  # reused
    with pytest.raises(ValueError, match="train_loss must be one of mae, mse, poisson, got 'l2'"):
        dataclasses.replace(smoke, train_loss="l2")


def test_plan_table4__holds_out_its_scenario_with_first_seed_and_runs_dwell_km() -> None:
    from benchmarks.tables.plans import plan_table4

    default = plan_table4(SCALES["smoke"], "historical-average")[1]
    assert {c["seed"] for c in default} == {0}  # the stores made before stay valid
    held_out = dataclasses.replace(SCALES["smoke"], first_seed=10)
    trains, cells = plan_table4(held_out, "stgcn")
    assert {c["seed"] for c in cells} == {10} and trains[0]["seed"] == 10
    assert "dwell-km" in {c["policy"] for c in cells}


def test_operating_point__plans_and_renders_a_knob_sweep_by_hand() -> None:
    from benchmarks.studies.operating_point import plan, render

    cells = plan("misguide_weight", [1.0, 6.0], ["small"], [10, 11], "moderate", "zero")
    assert len(cells) == 2 * (2 + 2)  # null-km, dwell-km and the two values per scenario
    assert {c["options"]["misguide_weight"] for c in cells if c["policy"] == "hybrid-km"} == {
        1.0,
        6.0,
    }

    def row(cell: dict, mpt: float, mtr: float = 0.0) -> dict:
        return {"config": cell, "metrics": {"mpt_min": mpt, "mtr": mtr}}

    null = {c["seed"]: c for c in cells if c["policy"] == "null-km"}
    hybrid = {(c["seed"], c["options"]["misguide_weight"]): c for c in cells if "options" in c}
    rows = [row(null[10], 1.0), row(null[11], 0.5)]
    rows += [row(hybrid[(10, 1.0)], 0.8, 0.02), row(hybrid[(11, 1.0)], 0.4, 0.04)]
    header, body, records = render(rows, "misguide_weight", [1.0, 6.0], ["small"])
    assert header == ["misguide_weight", "small MPT (min)", "small vs null-km (%)", "small MTR (%)"]
    # Paired: 20 % and 20 % below null-km -> 20 (a zero interval is not printed, as in Table
    # VI); MTR 2 and 4 % -> 3 %.
    assert [c.text for c in body[0][1:]] == ["0.60 ± 2.54", "20.0", "3.00 ± 12.71"]
    assert [c.text for c in body[1][1:]] == ["-", "-", "-"]  # not run yet
    assert records[0]["small"]["vs_null_pct"][0] == pytest.approx(20.0)


def test_operating_point__on_the_dwell_floor_runs_dwell_km_and_pairs_against_it() -> None:
    from benchmarks.studies.operating_point import plan, render

    cells = plan("share_margin", [0.5], ["small"], [10], "moderate", "zero", floor="dwell")
    assert [c["policy"] for c in cells] == ["null-km", "dwell-km", "hybrid-km"]
    assert cells[2]["options"] == {"share_margin": 0.5}  # no floor key: the default, dwell
    assert cells[2]["train_loss"] == "mse"  # a learned predictor fits the mean, as it ships
    assert {c["flow"] for c in cells} == {"wave"}  # the default flow, said in the key
    legacy = plan("alpha", [0.1], ["small"], [10], "moderate", "zero", flow="poisson")
    assert all("flow" not in c for c in legacy)  # the keys of the stores made before
    assert "train_loss" not in plan("alpha", [0.1], ["small"], [10], "moderate", "zero")[2]
    with pytest.raises(ValueError, match="floor must be"):
        plan("share_margin", [0.5], ["small"], [10], "moderate", "zero", floor="slots")
    rows = [
        {"config": cells[0], "metrics": {"mpt_min": 1.0, "mtr": 0.0}},
        {"config": cells[1], "metrics": {"mpt_min": 0.8, "mtr": 0.01}},
        {"config": cells[2], "metrics": {"mpt_min": 0.7, "mtr": 0.02}},
    ]
    header, body, records = render(rows, "share_margin", [0.5], ["small"])
    assert header[1:] == [
        "small MPT (min)", "small vs null-km (%)", "small vs dwell-km (%)", "small MTR (%)"
    ]  # fmt: skip
    # 1 - 0.7 / 1.0 = 30 % against null-km, 1 - 0.7 / 0.8 = 12.5 % against dwell-km.
    assert [c.text for c in body[0][1:]] == ["0.70", "30.0", "12.5", "2.00"]
    assert records[0]["small"]["vs_dwell_pct"][0] == pytest.approx(12.5)


def test_operating_point__epochs_other_than_one_are_said_in_the_hybrid_cells_only() -> None:
    from benchmarks.studies.operating_point import plan

    longer = plan("fleet_share", [0.4], ["small"], [0], "moderate", "zero", floor="dwell", epochs=8)
    assert [c.get("train_epochs") for c in longer] == [None, None, 8]
    # one epoch, the budget of every sweep stored before the option: the keys stay as they were
    default = plan("fleet_share", [0.4], ["small"], [0], "moderate", "zero", floor="dwell")
    assert all("train_epochs" not in c for c in default)
    assert longer[0] == default[0] and longer[1] == default[1]  # the controls are shared


def test_operating_point__train_loss_defaults_to_how_each_floor_ships() -> None:
    from benchmarks.studies.operating_point import plan

    slots = plan("alpha", [0.1], ["small"], [0], "moderate", "zero")
    assert "train_loss" not in slots[2]  # MAE, as stored before the option
    slots_mse = plan("alpha", [0.1], ["small"], [0], "moderate", "zero", train_loss="mse")
    assert slots_mse[2]["train_loss"] == "mse"
    floor = plan("fleet_share", [0.4], ["small"], [0], "moderate", "zero", floor="dwell")
    assert floor[2]["train_loss"] == "mse"
    with pytest.raises(ValueError, match="train_loss must be"):
        plan("alpha", [0.1], ["small"], [0], "moderate", "zero", train_loss="huber")


def test_plan_sweeps__names_each_tables_sweeps_and_completes_their_cells() -> None:
    """Every table's sweeps, in the order ``tables`` runs them, hold the table's own plan with
    the command's flow, traffic and map-file fields added (so the keys a sweep stores are the
    planners' keys with exactly those fields)."""
    from benchmarks.tables.ablation import plan_table6
    from benchmarks.tables.plans import (
        TABLES,
        plan_sweeps,
        plan_table2,
        plan_table4,
        plan_table5,
    )

    scale = dataclasses.replace(SCALES["smoke"], maps=("small", "warehouse_large"), scenarios=1)
    planned = plan_sweeps(
        scale,
        TABLES,
        predictors=["last-value", "stgcn"],
        predictor="stgcn",
        policies=[],
        horizons=(5,),
        ablation_predictor="historical-average",
        traffic="pibt",
        map_robots=40,
    )
    trains3, cells3 = plan_table3(scale, "stgcn", (), (5,))
    trains4, cells4 = plan_table4(scale, "stgcn", ())
    trains5, cells5 = plan_table5(scale, "stgcn")
    cells6 = plan_table6(
        scale.maps, scale.seeds, scale.load, "historical-average", scale.history_days
    )
    expected = {
        "2": [("table II", plan_table2(scale, ["last-value", "stgcn"]))],
        "3": [("table III predictors", trains3), ("table III", cells3)],
        "4": [("table IV predictor", trains4), ("table IV", cells4)],
        "5": [("table V predictors", trains5), ("table V", cells5)],
        "6": [("table VI", cells6)],
    }
    assert list(planned) == list(TABLES)
    for table, sweeps in expected.items():
        assert [name for name, _ in planned[table]] == [name for name, _ in sweeps]
        for (_, got), (_, plain) in zip(planned[table], sweeps, strict=True):
            assert got, f"table {table}: an empty sweep tests nothing"
            assert len(got) == len(plain)
            for cell, bare in zip(got, plain, strict=True):
                added = {k: v for k, v in cell.items() if k not in bare}
                assert {k: cell[k] for k in bare} == bare  # the planner's fields, unchanged
                want = {"flow": "wave"}  # the smoke scale's flow, on every cell
                if cell["kind"] in ("simulate", "lifelong"):
                    want["traffic"] = "pibt"
                if cell.get("map") == "warehouse_large":
                    want["robots"] = 40  # a map file's fleet (and its tasks)
                assert {k: cell.get(k) for k in want} == want
                assert set(added) - set(want) <= {"tasks"}
                if cell.get("map") == "warehouse_large":
                    assert "tasks" in added
    some = plan_sweeps(
        scale,
        ("2",),
        predictors=None,
        predictor="stgcn",
        policies=[],
        horizons=(5,),
        ablation_predictor="historical-average",
        traffic="none",
        map_robots=None,
    )
    assert list(some) == ["2"]  # only the tables asked; None: the default predictors
    assert {c["predictor"] for c in some["2"][0][1]} >= {"tdtgcn", "last-value"}
