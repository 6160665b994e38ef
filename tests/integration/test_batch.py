"""Batch runs, Monte Carlo and sweeps: numbers, determinism, replay, error rows, resume, Ctrl-C, limits."""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from ehservo.analysis.claims import RECOVERY_MAX, SS_LIMIT
from ehservo.analysis.metrics import METRICS
from ehservo.cli import main
from ehservo.errors import ConfigError
from ehservo.plant.symmetric import Symmetric, SymmetricParams
from ehservo.scenario import Scenario, load_scenario
from ehservo.sim import integrators
from ehservo.sim.stability import max_stable_step
from ehservo.study import variants as variants_module
from ehservo.study.distributions import Choice, LogNormal, Normal, Uniform, parse_distribution, parse_vary
from ehservo.study.execution import ChunkStore, ChunkTask
from ehservo.study.montecarlo import (
    COEFFICIENTS,
    CoefficientFactors,
    MonteCarloConfig,
    realise_coefficients,
    replay,
    run_montecarlo,
)
from ehservo.study.rows import MAX_ROWS, RunOptions, output_columns
from ehservo.study.runner import BaseSpec, check_keys, run_batch
from ehservo.study.summary import summarise, wilson_interval
from ehservo.study.sweep import GridAxis, parse_grid, run_sweep
from ehservo.study.table import BatchTable
from ehservo.study.variants import metric_row, replay_variant, run_variant

# A short version of the paper's disturbance scenario keeps every run ~5 ms: the step
# load at 0.7 s and a rest window after it are still inside 1.2 s.
SHORT = ("sim.t_end=1.2",)
METRICS_AND_FLAGS = [c.name for c in output_columns() if c.name not in ("status", "message")]
REALISED_KEYS = ("plant.k", "plant.beta_e", "plant.C_tp", "plant.k_v")


@pytest.fixture(scope="module")
def base() -> Scenario:
    return load_scenario("paper-disturbance", SHORT)


@pytest.fixture(scope="module")
def mc_config() -> MonteCarloConfig:
    return MonteCarloConfig("paper-disturbance", n=12, seed=20240607, sets=SHORT)


@pytest.fixture(scope="module")
def mc_table(mc_config: MonteCarloConfig) -> BatchTable:
    return run_montecarlo(mc_config, workers=1, chunk_size=5)


def _same(a: float, b: float) -> bool:
    return a == b or (math.isnan(a) and math.isnan(b))


# ----------------------------------------------------------------------------- columns
def test_metric_columns_come_from_the_registry(mc_table: BatchTable) -> None:
    names = mc_table.names
    for name, m in METRICS.items():  # every registered metric, with its unit
        assert name in names and mc_table.units[name] == m.unit
    for flag in ("pass_in_layer", "pass_steady_state", "pass_recovery", "pass"):
        assert flag in names
    assert "limit_cycle_freq" in names and "end_stop_time" in names  # the diagnostic columns
    assert mc_table.meta["design_rule"].startswith("plant.* = simulated plant")


# ----------------------------------------------------------------------------- coefficients
@pytest.mark.parametrize("seed", range(5))
def test_realised_plant_has_drawn_coefficients(seed: int) -> None:
    nominal = SymmetricParams.default()
    rng = np.random.default_rng(seed)
    f = CoefficientFactors(*rng.uniform(0.5, 1.5, 4))
    plant = nominal.with_overrides(realise_coefficients(nominal, f))
    d_nom = Symmetric.design_model(nominal)
    d_new = Symmetric.design_model(plant)
    for name, factor in zip(COEFFICIENTS[:3], (f.f_a1, f.f_a2, f.f_a3)):
        assert getattr(d_new, name) == pytest.approx(factor * getattr(d_nom, name), rel=1e-12, abs=0.0), name
    # b keeps its P_L dependence: the factor holds at every load pressure and valve direction
    for P_L in (-6e6, -1e6, 0.0, 2e6, 8e6):
        for sgn in (-1.0, 1.0):
            b_nom = float(d_nom.b(P_L, sgn))
            assert float(d_new.b(P_L, sgn)) == pytest.approx(f.f_b * b_nom, rel=1e-12, abs=0.0)
    assert plant["m"] == nominal["m"]  # f_m = 1: the mass is known


def test_unrealisable_factors_are_refused() -> None:
    nominal = SymmetricParams.default()
    with pytest.raises(ConfigError, match="beta_e"):
        realise_coefficients(nominal, CoefficientFactors(300.0, 0.001, 1.0, 1.0))
    with pytest.raises(ConfigError, match="uncertainty"):
        MonteCarloConfig("paper-disturbance", n=2, seed=1, uncertainty=1.0).base()


def test_monte_carlo_rows_realise_their_factors_and_keep_the_design_nominal(
    mc_config: MonteCarloConfig, mc_table: BatchTable
) -> None:
    nominal = mc_config.base()
    d_nom = Symmetric.design_model(nominal.plant)
    for i in range(len(mc_table)):
        row = mc_table.row(i)
        sc = nominal.with_overrides({k: row[k] for k in REALISED_KEYS})
        d = Symmetric.design_model(sc.plant)
        for c in ("a1", "a2", "a3"):
            assert getattr(d, c) == pytest.approx(row[f"f_{c}"] * getattr(d_nom, c), rel=1e-12, abs=0.0)
        assert float(d.b(0.0, 1.0)) == pytest.approx(row["f_b"] * float(d_nom.b(0.0, 1.0)), rel=1e-12, abs=0.0)
        # the controller keeps the nominal model: plant.* means the simulated plant only
        assert sc.design == nominal.design
        assert sc.design_model_numbers() == nominal.design_model_numbers()
        assert 0.5 <= row["f_a1"] < 1.5 and 0.5 <= row["f_b"] < 1.5


# ----------------------------------------------------------------------------- determinism
def test_same_seed_same_table_for_any_workers_and_chunking(mc_config: MonteCarloConfig, mc_table: BatchTable) -> None:
    two = run_montecarlo(mc_config, workers=2, chunk_size=3)
    assert two.equals(mc_table)
    other_chunks = run_montecarlo(mc_config, workers=1, chunk_size=12)
    assert other_chunks.equals(mc_table)
    assert list(mc_table["index"]) == list(range(mc_config.n))


def test_spawned_workers_give_the_same_table(base: Scenario) -> None:
    variants = [{"controller.smc.K": 3000.0 + 250.0 * i} for i in range(4)]
    forked = run_batch(base, variants, workers=1)
    spawned = run_batch(base, variants, workers=2, chunk_size=2, start_method="spawn")
    assert spawned.equals(forked)


def test_row_draws_do_not_depend_on_n(mc_config: MonteCarloConfig) -> None:
    nominal = mc_config.base()
    small = [mc_config.draw(i, nominal) for i in range(5)]
    bigger = MonteCarloConfig("paper-disturbance", n=1000, seed=mc_config.seed, sets=SHORT)
    assert [bigger.draw(i, nominal) for i in range(5)] == small
    # the row's generator is SeedSequence(seed).spawn(N)[i]
    child = np.random.SeedSequence(mc_config.seed).spawn(5)[3]
    assert np.random.default_rng(child).uniform(0.5, 1.5) == small[3][0]["f_a1"]


def test_different_seeds_differ(mc_config: MonteCarloConfig, mc_table: BatchTable) -> None:
    nominal = mc_config.base()
    other = MonteCarloConfig("paper-disturbance", n=12, seed=mc_config.seed + 1, sets=SHORT)
    assert other.draw(0, nominal) != mc_config.draw(0, nominal)


# ----------------------------------------------------------------------------- replay
def test_replay_reproduces_the_row_exactly(mc_table: BatchTable, mc_config: MonteCarloConfig) -> None:
    completed = np.nonzero(mc_table["status"] == "completed")[0]
    assert completed.size >= 3
    for i in completed[:3]:
        row = mc_table.row(int(i))
        result = replay(mc_table, int(i))
        assert result.ok
        metrics = metric_row(result, mc_config.options.criteria)
        for k, v in metrics.items():
            assert _same(v, row[k]), k
        # the full signals are there, on the step the batch used
        assert result.t[-1] == pytest.approx(1.2)
        assert result.meta["config"]["sim"]["h"] == row["h"]


def test_replay_detects_a_foreign_table(mc_table: BatchTable) -> None:
    meta = dict(mc_table.meta)
    meta["montecarlo"] = {**meta["montecarlo"], "seed": 1}
    forged = BatchTable(mc_table.columns, mc_table.units, meta)
    with pytest.raises(ConfigError, match="differs"):
        replay(forged, 0)


# ----------------------------------------------------------------------------- rows
def test_bad_variants_are_error_rows_not_crashes(base: Scenario) -> None:
    variants = [
        {"plant.k_v": -1.0},  # out of range
        {"controller.Ts": 1.5e-4},  # not a multiple of h = 1e-4
        {"plant.kv": 4e-5},  # misspelt
        {"controller.smc.K": 3000.0},  # fine
        {  # runs away without spring and stops: the engine stops it
            "controller.type": "open-loop", "controller.open-loop.signal": "step", "controller.open-loop.amp": 10.0,
            "plant.k": 0.0, "plant.k_stop": 0.0, "plant.c_stop": 0.0,
        },
        {"sim.h": 5e-4},  # integrator unstable on the orifice mode
    ]
    table = run_batch(base, variants, workers=1)
    status = list(table["status"])
    assert status == ["error", "error", "error", "completed", "diverged", "error"]
    msg = list(table["message"])
    assert msg[0].startswith("plant.k_v:")
    assert msg[1].startswith("controller.Ts:") and "nearest valid" in msg[1]
    assert "did you mean 'plant.k_v'" in msg[2]
    assert msg[4].startswith("diverged at t =")
    assert msg[5].startswith("sim.h:")
    assert np.isnan(table["rms_e1"][0]) and table["pass"][4] == 0.0 and np.isnan(table["pass"][0])
    assert table["controller.smc.K"][3] == 3000.0 and np.isnan(table["controller.smc.K"][0])
    assert table["controller.type"][4] == "open-loop" and table["controller.type"][0] == ""
    # the good row equals a single run of the same variant
    single = run_variant(base, {"controller.smc.K": 3000.0})
    assert all(_same(single[k], table[k][3]) for k in METRICS_AND_FLAGS)


def test_auto_step_reduces_h_only_where_needed(base: Scenario) -> None:
    stiff = {"plant.beta_e": 2.5e9}  # orifice mode ×2.5: RK4 at 1e-4 s is unstable
    fixed = run_variant(base, stiff, RunOptions())
    auto = run_variant(base, stiff, RunOptions(auto_step=True))
    assert fixed["status"] == "error" and fixed["message"].startswith("sim.h:")
    assert auto["status"] == "completed" and "sim.h reduced" in auto["message"]
    plant = SymmetricParams.default().with_overrides({"beta_e": 2.5e9})
    h_max, _ = max_stable_step(Symmetric, plant.vector(), integrators.get("rk4"))
    n = math.ceil(1e-3 / h_max)  # the largest stable Ts/n
    assert n > 10 and auto["h"] == pytest.approx(1e-3 / n) and auto["Ts"] == 1e-3
    nominal = run_variant(base, {}, RunOptions(auto_step=True))
    assert nominal["h"] == 1e-4 and nominal["message"] == "completed"


def test_snap_ts(base: Scenario) -> None:
    row = run_variant(base, {"controller.Ts": 1.04e-3}, RunOptions(snap_ts=True))
    assert row["status"] == "completed" and row["Ts"] == pytest.approx(1e-3)
    assert "snapped from 0.00104 to 0.001" in row["message"]


def test_metrics_match_the_paper_claims_on_the_nominal_run(base: Scenario) -> None:
    row = run_variant(base, {})
    assert row["status"] == "completed"
    assert row["pass_in_layer"] == 1.0 and row["max_abs_S_pre"] <= 3.5  # claim 3 before the load step
    assert 0.1 < row["recovery_time"] < RECOVERY_MAX and row["pass_recovery"] == 1.0  # claim 4
    assert row["ss_max_abs_e1"] < 1e-5 and row["pass"] == 1.0  # claim 1: far below SMC alone's 0.13 mm
    smc = run_variant(base, {"controller.type": "smc"})
    assert smc["ss_max_abs_e1"] > 4 * row["ss_max_abs_e1"] and smc["pass_steady_state"] == 0.0
    assert smc["peak_abs_e1_dist"] > 1e-2  # SMC alone cannot hold against 1 kN (tens of mm)
    # a run already far off before the step does not "recover": half the valve gain the
    # controller assumes (the design keeps the nominal k_v) leaves mm errors at rest; its
    # recovery time is "not settled" (NaN), never a passing 0 s
    weak = run_variant(base, {"plant.k_v": 2.5e-5})
    assert weak["status"] == "completed" and math.isnan(weak["recovery_time"]) and weak["ss_max_abs_e1"] > 1e-3
    assert weak["ss_max_abs_e1"] > SS_LIMIT and weak["pass_recovery"] == 0.0 and weak["pass"] == 0.0


def test_variants_equal_rebuilding_the_scenario(base: Scenario) -> None:
    variants = [
        {"plant.k_v": 4e-5, "controller.smc.K": 3000.0},
        {"design.k_v": 6e-5},
        {"plant.beta_e": 8e8, "design.beta_e": 1e9, "sim.t_end": 1.0},
        {"controller.type": "smc", "controller.smc.lambda": 80.0},
        {"sim.h": 5e-5, "plant.F_s": 300.0},
    ]
    spec = BaseSpec.from_scenario(base)
    assert spec.scenario().resolved_config() == base.resolved_config()  # what workers build
    for ov in variants:
        fast = base.with_overrides(ov)
        table = json.loads(json.dumps(base.table))
        for key, value in ov.items():
            top, name = key.split(".", 1)
            node = table.setdefault(top, {})
            for part in name.split(".")[:-1]:
                node = node.setdefault(part, {})
            node[name.split(".")[-1]] = value
        slow = Scenario.from_table(table, base.source)
        assert fast.resolved_config() == slow.resolved_config(), ov
        assert fast.plant == slow.plant and fast.design == slow.design


def test_one_meaning_per_key(base: Scenario) -> None:
    sc = base.with_overrides({"plant.k_v": 4e-5})
    assert sc.plant["k_v"] == 4e-5 and sc.design["k_v"] == 5e-5  # plant.* is the simulated plant only
    assert base.with_overrides({"design.k_v": 6e-5, "plant.k_v": 4e-5}).design["k_v"] == 6e-5
    follows = base.with_overrides({"design.follows_plant": True, "plant.k_v": 4e-5})
    assert follows.design["k_v"] == 4e-5  # re-designed for the simulated plant when asked
    # and the batch runs exactly that scenario
    row = run_variant(base, {"plant.k_v": 4e-5})
    assert _same(row["rms_e1"], metric_row(sc.run())["rms_e1"])


def test_check_keys(base: Scenario) -> None:
    check_keys(base, {"plant.k_v": 4e-5, "controller.Ts": 1e-3, "controller.fuzzy-pi.N_e1": 1000.0,
                      "sim.h": 1e-4, "disturbance.F": 500.0})
    check_keys(base, {"plant.k_v": -1.0})  # a bad value of a good key is an error row, not a usage error
    with pytest.raises(ConfigError, match=r"did you mean 'plant\.omega_v'"):
        check_keys(base, {"plant.omegav": 1.0})
    with pytest.raises(ConfigError, match="controler"):
        check_keys(base, {"controler.K": 1.0})
    with pytest.raises(ConfigError, match=r"controller\.smc\.K"):  # the old key points to the law's table
        check_keys(base, {"controller.K": 3000.0})


# ----------------------------------------------------------------------------- relative paths
def _user_scenario(tmp_path: Path) -> Path:
    """A scenario in its own directory that replays an open-loop voltage from u.csv next to it."""
    d = tmp_path / "rig"
    d.mkdir()
    t = np.arange(0, 0.301, 0.001)
    u = 0.5 * np.sin(2 * np.pi * 5 * t)
    (d / "u.csv").write_text("t,u\n" + "".join(f"{float(a)!r},{float(b)!r}\n" for a, b in zip(t, u)))
    (d / "scn.toml").write_text(
        '[scenario]\nname = "rig"\n[sim]\nt_end = 0.3\nh = 1e-5\n'
        '[controller]\ntype = "open-loop"\nTs = 1e-3\n'
        '[controller.open-loop]\nsignal = "csv"\nfile = "u.csv"\n'
    )
    return d / "scn.toml"


def test_relative_data_files_run_the_same_in_run_and_in_a_batch(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = _user_scenario(tmp_path)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(tmp_path)
    rel = "rig/scn.toml"  # as a user types it, relative to the working directory
    single = load_scenario(rel).run()  # what `ehservo run rig/scn.toml` runs
    assert single.ok
    expected = metric_row(single)
    spec = BaseSpec.load(rel)
    assert Path(spec.source).is_absolute()
    monkeypatch.chdir(elsewhere)  # a worker started elsewhere (a Dask worker) finds u.csv all the same
    assert Scenario.from_table(spec.table, spec.source).run().signals["u"].tolist() == single["u"].tolist()
    monkeypatch.chdir(tmp_path)
    variants = [{}, {"plant.k_v": 4e-5}]
    for workers, method in ((1, None), (2, "spawn")):
        table = run_batch(rel, variants, workers=workers, chunk_size=1, start_method=method)
        assert list(table["status"]) == ["completed", "completed"], list(table["message"])
        assert all(_same(table[k][0], v) for k, v in expected.items())
    assert not path.with_name("chunks").exists()
    # and `ehservo run` itself
    out = tmp_path / "run_out"
    assert main(["run", rel, "--out", str(out)]) == 0
    saved = json.loads((out / "run.json").read_text())["metrics"]
    # an open-loop run (u from u.csv): no tracking metrics, and the others equal the batch's
    assert "rms_e1" not in saved and math.isnan(expected["rms_e1"])
    assert saved["u_rms"] == expected["u_rms"] and all(saved[k] == expected[k] for k in saved)


# ----------------------------------------------------------------------------- Ctrl-C
def test_an_interrupt_is_never_a_row(base: Scenario, monkeypatch: pytest.MonkeyPatch) -> None:
    def interrupted(sc: Scenario) -> None:
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt:
            raise RuntimeError("cleanup failed while stopping") from None  # no __cause__, still __context__

    monkeypatch.setattr(variants_module, "prepare", interrupted)  # where a row's run is prepared
    with pytest.raises(KeyboardInterrupt):
        run_variant(base, {})
    with pytest.raises(KeyboardInterrupt):
        run_batch(base, [{}, {}], workers=1)


def test_chunk_store_refuses_incomplete_chunks(tmp_path: Path) -> None:
    store = ChunkStore(tmp_path)
    task = ChunkTask(0, (0, 1, 2), "d" * 64, None)
    with pytest.raises(ValueError, match="incomplete"):
        store.save(task, BatchTable({"index": np.arange(2)}))
    assert not list(tmp_path.iterdir())


def _cli(args: list[str]) -> list[str]:
    return [sys.executable, "-c", "import sys; from ehservo.cli import main; sys.exit(main(sys.argv[1:]))", *args]


@pytest.mark.parametrize("workers", [1, 2])
def test_ctrl_c_stops_at_once_and_keeps_only_complete_chunks(tmp_path: Path, workers: int) -> None:
    out = tmp_path / "mc"
    args = ["montecarlo", "paper-disturbance", "--n", "60", "--seed", "3", "--workers", str(workers),
            "--chunk-size", "2", "--out", str(out), "--set", "sim.t_end=1.2", "--set", "sim.h=1e-5", "--no-progress"]
    proc = subprocess.Popen(_cli(args), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    chunks = out / "chunks"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None and not list(chunks.glob("chunk_*.csv")):
        time.sleep(0.05)
    assert proc.poll() is None, proc.communicate()
    t_sig = time.monotonic()
    os.killpg(proc.pid, signal.SIGINT)  # what a terminal sends to the whole foreground group
    _, err = proc.communicate(timeout=30)
    stopped_in = time.monotonic() - t_sig
    assert proc.returncode == 130, err
    assert stopped_in < 10.0  # running chunks are not waited for
    assert "interrupted" in err and "Traceback" not in err
    assert not (out / "table.csv").exists() and not (out / "summary.json").exists()
    # no worker survives its parent
    deadline = time.monotonic() + 10
    alive = True
    while alive and time.monotonic() < deadline:
        try:
            os.killpg(proc.pid, 0)
            time.sleep(0.1)
        except ProcessLookupError:
            alive = False
    assert not alive, "worker processes outlived the interrupted study"
    stored = sorted(chunks.glob("chunk_*.csv"))
    assert 1 <= len(stored) < 30
    for p in stored:  # every stored chunk is complete and holds real results only
        table = BatchTable.from_csv(p, kinds={"message": "str", "status": "str"})
        assert len(table) == 2 and set(table["status"]) <= {"completed", "diverged", "error"}
    assert not list(chunks.glob(".*.tmp"))
    # the next run resumes from them
    done = subprocess.run(_cli(args), capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert f"{len(stored)} reused" in done.stdout


# ----------------------------------------------------------------------------- table
def test_table_csv_round_trip_is_exact(tmp_path: Path) -> None:
    t = BatchTable(
        {
            "index": np.arange(4),
            "x": np.array([0.1, math.nan, math.inf, 1e-300]),
            "flag": np.array([1.0, 0.0, math.nan, 1.0]),
            "message": ["ok", "a, b", 'quote "q"', ""],
        },
        {"x": "m"},
    )
    t.to_csv(tmp_path / "t.csv")
    back = BatchTable.from_csv(tmp_path / "t.csv", kinds={"message": "str"})
    assert back.equals(t)
    assert t.to_records()[1]["message"] == "a, b"
    with pytest.raises(ValueError):
        t["x"][0] = 2.0  # frozen


def test_parquet(tmp_path: Path, mc_table: BatchTable) -> None:
    pq = pytest.importorskip("pyarrow.parquet")
    mc_table.to_parquet(tmp_path / "t.parquet")
    back = pq.read_table(tmp_path / "t.parquet")
    data = back.to_pydict()
    assert data["rms_e1"] == mc_table["rms_e1"].tolist() or np.array_equal(
        data["rms_e1"], mc_table["rms_e1"], equal_nan=True
    )
    assert data["status"] == mc_table["status"].tolist()
    assert json.loads(back.schema.metadata[b"ehservo.units"])["rms_e1"] == "m"


# ----------------------------------------------------------------------------- resume
def test_resume_skips_finished_chunks(tmp_path: Path, base: Scenario) -> None:
    variants = [{"controller.smc.K": 3000.0 + 100.0 * i} for i in range(8)]
    first = run_batch(base, variants, workers=1, chunk_size=2, out_dir=tmp_path)
    assert first.meta["stats"]["computed"] == 4 and first.meta["stats"]["reused"] == 0
    chunks = sorted((tmp_path / "chunks").glob("chunk_*.csv"))
    assert [p.name for p in chunks] == [f"chunk_0000{i}.csv" for i in range(4)]
    again = run_batch(base, variants, workers=1, chunk_size=2, out_dir=tmp_path)
    assert again.meta["stats"]["computed"] == 0 and again.equals(first)
    # an interrupted run: chunk 1 never written, chunk 3 from another configuration
    chunks[1].unlink()
    text = chunks[3].read_text().splitlines(keepends=True)
    text[0] = text[0][:-5] + "beef\n"
    chunks[3].write_text("".join(text))
    resumed = run_batch(base, variants, workers=1, chunk_size=2, out_dir=tmp_path)
    assert resumed.meta["stats"]["computed"] == 2 and resumed.meta["stats"]["reused"] == 2
    assert resumed.equals(first)
    # a changed variant invalidates only its own chunk
    changed = [*variants[:-1], {"controller.smc.K": 9999.0}]
    partial = run_batch(base, changed, workers=1, chunk_size=2, out_dir=tmp_path)
    assert partial.meta["stats"]["computed"] == 1
    assert partial["controller.smc.K"][-1] == 9999.0
    assert not list((tmp_path / "chunks").glob(".*.tmp"))  # no temporary files left
    # a smaller study in the same directory removes the chunks of the earlier one
    run_batch(base, variants[:2], workers=1, chunk_size=2, out_dir=tmp_path)
    assert [p.name for p in sorted((tmp_path / "chunks").glob("chunk_*.csv"))] == ["chunk_00000.csv"]


# ----------------------------------------------------------------------------- distributions
def test_parse_distributions() -> None:
    assert parse_distribution("plant.k_v", "uniform:2.5e-5:1e-4") == Uniform(2.5e-5, 1e-4)
    assert parse_distribution("plant.k", "normal:16010:1000") == Normal(16010.0, 1000.0)
    assert parse_distribution("plant.m", "lognormal:24:0.1") == LogNormal(24.0, 0.1)
    assert parse_distribution("controller.smc.switching", "choice:tanh,sat") == Choice(("tanh", "sat"))
    assert parse_distribution("controller.smc.K", "choice:3000,3500") == Choice((3000, 3500))
    assert parse_vary("plant.k_v=uniform:1:2") == ("plant.k_v", Uniform(1.0, 2.0))
    rng = np.random.default_rng(0)
    assert all(1.0 <= Uniform(1.0, 2.0).draw(rng) < 2.0 for _ in range(100))
    assert LogNormal(24.0, 0.1).draw(rng) > 0


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("uniform:2:1", "LO < HI"),
        ("uniform:1", "takes 2 numbers"),
        ("uniform:a:b", "not a number"),
        ("normal:1:0", "STD > 0"),
        ("lognormal:-1:0.1", "MEDIAN > 0"),
        ("choice:", "one or more"),
        ("gauss:1:2", "unknown distribution 'gauss'"),
        ("5e-5", "not a distribution"),
        ("uniform:1:inf", "not finite"),
    ],
)
def test_bad_distributions_name_key_and_forms(text: str, fragment: str) -> None:
    with pytest.raises(ConfigError) as err:
        parse_distribution("plant.k_v", text)
    assert err.value.key == "plant.k_v"
    assert fragment in str(err.value)
    if "unknown" in fragment or "not a" in fragment:
        assert "uniform:LO:HI" in str(err.value)


def test_vary_mode_keeps_the_design_nominal_and_records_values() -> None:
    cfg = MonteCarloConfig(
        "paper-disturbance", n=4, seed=7, sets=SHORT,
        vary=(("plant.k_v", Uniform(2.5e-5, 1e-4)), ("controller.smc.switching", Choice(("tanh", "sat")))),
    )
    table = run_montecarlo(cfg, workers=1)
    assert set(table["controller.smc.switching"]) <= {"tanh", "sat"}
    assert np.all((table["plant.k_v"] >= 2.5e-5) & (table["plant.k_v"] < 1e-4))
    base = cfg.base()
    assert base.design["k_v"] == 5e-5
    assert base.with_overrides({"plant.k_v": 3e-5}).design["k_v"] == 5e-5
    with pytest.raises(ConfigError, match=r"did you mean 'plant\.k_v'"):
        MonteCarloConfig("paper-disturbance", n=2, seed=1, vary=(("plant.kv", Uniform(1, 2)),)).base()


def test_summary_numbers(mc_table: BatchTable) -> None:
    s = summarise(mc_table)
    n = len(mc_table)
    failed = int(np.sum(~((mc_table["status"] == "completed") & (mc_table["pass"] == 1.0))))
    assert s["failure_rate"] == failed / n
    lo, hi = s["failure_rate_ci95"]
    assert lo <= failed / n <= hi
    q = s["quantiles"]["rms_e1"]
    done = mc_table["rms_e1"][mc_table["status"] == "completed"]
    assert q["q0"] == done.min() and q["q1"] == done.max()
    assert wilson_interval(0, 10)[0] == 0.0 and wilson_interval(10, 10)[1] == 1.0


# ----------------------------------------------------------------------------- sweeps
def test_parse_grid() -> None:
    axis = parse_grid("controller.Ts=2.5e-4:2e-3:4", ["controller.Ts"])
    assert axis.values().tolist() == [2.5e-4, 5e-4, 1e-3, 2e-3]  # rounding noise removed
    assert parse_grid("plant.omega_v=1:3:3").values().tolist() == [1.0, 2.0, 3.0]
    for bad, fragment in (("plant.k_v=1:2", "START:STOP:NUM"), ("plant.k_v=1:2:x", "NUM"), ("k=1:2:0", "NUM >= 1")):
        with pytest.raises(ConfigError, match=fragment):
            parse_grid(bad)
    with pytest.raises(ConfigError, match="START > 0"):
        parse_grid("plant.k=0:1:3", ["plant.k"])


def test_sweep_2d_with_invalid_ts_points(base: Scenario) -> None:
    axes = [GridAxis("controller.smc.K", 3000.0, 3500.0, 2), GridAxis("controller.Ts", 1e-3, 1.46e-3, 3)]
    table = run_sweep(base, axes, workers=1)
    assert len(table) == 6
    assert table["controller.smc.K"].tolist() == [3000.0] * 3 + [3500.0] * 3
    assert table["controller.Ts"].tolist() == [1e-3, 1.23e-3, 1.46e-3] * 2
    # 1.23 and 1.46 ms are not multiples of h = 0.1 ms: error rows naming controller.Ts
    status = table["status"].reshape(2, 3)
    assert (status[:, 1:] == "error").all() and (status[:, 0] == "completed").all()
    assert table["message"][1].startswith("controller.Ts:") and "nearest valid: 0.0012 s" in table["message"][1]
    snapped = run_sweep(base, axes, workers=1, options=RunOptions(snap_ts=True))
    assert (snapped["status"] == "completed").all()
    assert snapped["Ts"][:3] == pytest.approx([1e-3, 1.2e-3, 1.5e-3], rel=1e-12)
    assert "snapped from 0.00123 to 0.0012 s" in snapped["message"][1]
    assert snapped["message"][0] == "completed"
    with pytest.raises(ConfigError, match=r"controller\.smc\.K"):
        run_sweep(base, [GridAxis("controller.K", 3000.0, 3500.0, 2)], workers=1)


# ----------------------------------------------------------------------------- CLI
def test_cli_montecarlo_replay_and_sweep(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "mc"
    out.mkdir()
    (out / "sweep.png").write_bytes(b"a plot of an earlier study")
    args = ["montecarlo", "paper-disturbance", "--n", "6", "--seed", "11", "--workers", "1", "--out", str(out),
            "--set", "sim.t_end=1.2", "--no-progress"]
    assert main(args) == 0
    printed = capsys.readouterr().out
    assert printed.count("plant.* = simulated plant") == 1  # the design rule, once, at the start
    for name in ("table.csv", "summary.json", "rms_e1.png", "recovery_time.png", "failure_rate.png"):
        assert (out / name).is_file(), name
    assert not (out / "sweep.png").exists()  # stale output of another study removed
    summary = json.loads((out / "summary.json").read_text())
    assert summary["seed"] == 11 and summary["n"] == 6
    assert summary["configuration"]["montecarlo"]["mode"] == "coefficients"
    assert sum(summary["status_counts"].values()) == 6
    table = BatchTable.from_csv(out / "table.csv")
    assert len(table) == 6 and table["seed"].tolist() == [11] * 6
    # replay a row with the configuration read back from summary.json
    assert main(["montecarlo", "paper-disturbance", "--replay", "4", "--out", str(out)]) == 0
    assert "metrics equal" in capsys.readouterr().out
    run = json.loads((out / "replay_00004" / "run.json").read_text())
    assert run["metrics"]["rms_e1"] == table["rms_e1"][4]
    # bad input: one line, exit 2, naming the key
    assert main(["montecarlo", "paper-disturbance", "--n", "2", "--out", str(tmp_path / "x"),
                 "--vary", "plant.k_v=uniform:1"]) == 2
    assert "plant.k_v" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()  # nothing written for a usage error
    # a 1-D sweep writes its line plot
    sw = tmp_path / "sw"
    assert main(["sweep", "paper-disturbance", "--grid", "controller.smc.K=3000:3500:2", "--set", "sim.t_end=1.2",
                 "--out", str(sw), "--workers", "1", "--metric", "rms_e1", "--no-progress"]) == 0
    assert capsys.readouterr().out.count("plant.* = simulated plant") == 1
    assert (sw / "sweep.png").is_file() and (sw / "table.csv").is_file()
    shutil.rmtree(sw)


@pytest.mark.parametrize(
    ("extra", "key", "fragment"),
    [
        (["--chunk-size", "0"], "--chunk-size", "must be an integer in [1,"),
        (["--workers", "0"], "--workers", ">= 1"),
        (["--workers", "100000"], "--workers", "per CPU"),
        (["--n", "1e9"], "--n", f"{MAX_ROWS:,}"),
        (["--n", "0"], "--n", ">= 1"),
        (["--n", "2.5"], "--n", "must be an integer"),
        (["--replay", "-1"], "--replay", ">= 0"),
    ],
)
def test_cli_refuses_bad_sizes_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str], key: str, fragment: str
) -> None:
    out = tmp_path / "out"
    assert main(["montecarlo", "paper-disturbance", "--out", str(out), "--no-progress", *extra]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"ehservo: error: {key}:") and fragment in err[0], err
    assert not out.exists()


def test_cli_refuses_a_replay_beyond_the_study(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "mc"
    assert main(["montecarlo", "paper-disturbance", "--n", "2", "--seed", "5", "--workers", "1", "--out", str(out),
                 "--set", "sim.t_end=0.1", "--no-progress"]) == 0
    capsys.readouterr()
    assert main(["montecarlo", "paper-disturbance", "--replay", "2", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("ehservo: error: --replay:") and "2 rows" in err[0], err
    assert not (out / "replay_00002").exists()
    assert main(["sweep", "paper-disturbance", "--grid", "plant.k_v=1e-5:1e-4:4000", "--grid",
                 "plant.k=1:2:4000", "--out", str(tmp_path / "sw")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--grid" in err[0] and f"{MAX_ROWS:,}" in err[0], err


def test_replay_variant_result_has_full_signals(base: Scenario) -> None:
    r = replay_variant(base, {"controller.smc.K": 3000.0})
    assert r.ok and r.t.size == 1201 and "u_fb" in r
    assert r.meta["config"]["controller"]["smc"]["K"] == 3000.0


def test_noisy_rig_runs_are_the_same_for_any_worker_count() -> None:
    """Seeded sensor noise is drawn per run from the scenario: a rig Monte Carlo equals itself on 1 or 2 workers."""
    cfg = MonteCarloConfig("paper-disturbance", n=6, seed=77, sets=(*SHORT, "sensing.profile=rig",
                                                                    "controller.estimator.type=eso"))
    one = run_montecarlo(cfg, workers=1, chunk_size=6)
    two = run_montecarlo(cfg, workers=2, chunk_size=2)
    assert two.equals(one)
    # and the noise matters: the same draws without noise give other numbers
    quiet = run_montecarlo(MonteCarloConfig("paper-disturbance", n=6, seed=77, sets=(
        *SHORT, "sensing.profile=rig", "controller.estimator.type=eso", "sensing.position.noise_std=0")),
        workers=1, chunk_size=6)
    assert not quiet.equals(one)
