"""The Python module (experiments/python/): the same numbers as the CLI's files, byte for byte once
formatted as the CLI formats them (quadtune.number_text), errors as Python exceptions with the
CLI's messages, Ctrl-C as KeyboardInterrupt. Run by ctest ("python") with PYTHONPATH set to the
build's python/ folder and QUADTUNE_BIN, QUADTUNE_SOURCE_DIR in the environment."""
import math
import os
import pathlib
import signal
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import quadtune

SRC = pathlib.Path(os.environ["QUADTUNE_SOURCE_DIR"])
BIN = os.environ["QUADTUNE_BIN"]
CONICAL = SRC / "experiments" / "conical.toml"
# Short flights: the comparisons are about bytes, not about the flight's length.
SHORT = {"experiment.duration": 3.0}
SHORT_SET = ["--set", "experiment.duration=3.0"]


def cli(*args, cwd):
    return subprocess.run([BIN, *map(str, args)], cwd=cwd, capture_output=True, text=True)


def cell(v):
    """A value as the CLI writes it."""
    if isinstance(v, str):
        return v
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    return quadtune.number_text(float(v))


def assert_same_csv(columns, path):
    """columns (a dict the module returned) hold exactly the CSV at path: the header, then every
    cell as the CLI wrote it (an empty cell where the module has nan)."""
    lines = pathlib.Path(path).read_text().splitlines()
    header = lines[0].split(",")
    assert list(columns) == header
    n = len(lines) - 1
    assert all(len(columns[c]) == n for c in header)
    for i, line in enumerate(lines[1:]):
        for c, text in zip(header, line.split(",")):
            v = columns[c][i]
            if text == "":
                assert isinstance(v, float) and math.isnan(v), (path, i, c)
            else:
                assert cell(v) == text, (path, i, c, v, text)


@pytest.fixture(scope="module")
def exp():
    return quadtune.load(CONICAL, set=SHORT)


def test_load_reads_the_experiment_and_its_overrides(exp):
    assert exp.name == "conical"
    assert exp["experiment.duration"] == 3.0
    assert exp["plant.mass"] == 0.429
    assert exp.config["plant"]["mass"] == 0.429 or "plant.mass" in str(exp.config)
    assert exp.set == ["experiment.duration=3.0"]
    heavier = quadtune.load(CONICAL, set=["plant.mass=0.5", "noise.enabled=false"])
    assert heavier["plant.mass"] == 0.5 and heavier.config_sha256 != exp.config_sha256


def test_simulate_gives_the_cli_files_bytes(exp, tmp_path):
    r = quadtune.simulate(exp, controller="fel", seed=7)
    out = tmp_path / "s"
    assert cli("simulate", CONICAL, *SHORT_SET, "--controller", "fel", "--seed", 7, "--out", out, "--quiet",
               cwd=tmp_path).returncode == 0
    assert r.status == "ok" and r.reason == "" and r.rows == 300 and r.seed == 7
    assert_same_csv(r.metrics, out / "metrics.csv")
    assert_same_csv(r.timeseries, out / "timeseries.csv")
    assert r.metric("RMSE", "x") == r.metrics["value"][0]
    # The columns are views of one array: no copy per column.
    ts = r.timeseries
    base = ts["x"].base
    assert base is ts["y"].base and base.shape == (300, len(ts)) and np.shares_memory(ts["x"], base)
    assert quadtune.simulate(exp, seed=7, timeseries=False).timeseries is None


def test_simulate_batch_is_simulate_per_seed_for_any_thread_count(exp):
    seeds = [1, 2, 3, 40]
    b1 = quadtune.simulate_batch(exp, seeds, controller="pid", threads=1)
    b2 = quadtune.simulate_batch(exp, seeds, controller="pid", threads=2)
    assert list(b1) == list(b2)
    for k in b1:
        if isinstance(b1[k], list):
            assert b1[k] == b2[k]
        else:
            assert b1[k].tobytes() == b2[k].tobytes(), k
    assert list(b1["seed"]) == seeds and b1["status"] == ["ok"] * 4
    for i, s in enumerate(seeds):
        r = quadtune.simulate(exp, controller="pid", seed=s, timeseries=False)
        for ch, m, v in zip(r.metrics["channel"], r.metrics["metric"], r.metrics["value"]):
            assert cell(b1[f"{m}:{ch}"][i]) == cell(v)


def test_verify_gives_the_cli_files_bytes(exp, tmp_path):
    v = quadtune.verify(exp, controllers=["pid", "fel"], runs=4, batch=2, draws={"plant.Ix": "uniform:2.1e-3:2.4e-3"},
                        threads=2)
    out = tmp_path / "v"
    p = cli("verify", CONICAL, *SHORT_SET, "--controllers", "pid,fel", "--runs", 4, "--batch", 2, "--draw",
            "plant.Ix=uniform:2.1e-3:2.4e-3", "--out", out, "--quiet", "--threads", 2, cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert v["n_runs"] == 4 and v["variants"] == ["pid", "fel"]
    for name in ("runs", "summary", "comparison"):
        assert_same_csv(v[name], out / f"{name}.csv")


def test_tune_gives_the_cli_history_and_best(exp, tmp_path):
    small = ["tune.train_seed_count=2", "tune.validation_seed_count=2"]
    t = quadtune.tune(exp, "pid", budget=5, set=small, threads=2)
    out = tmp_path / "t"
    p = cli("tune", CONICAL, *SHORT_SET, *sum((["--set", s] for s in small), []), "--controller", "pid", "--budget", 5,
            "--out", out, "--quiet", "--threads", 2, cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert t["evaluations"] == 5
    assert_same_csv(t["history"], out / "history.csv")
    best_cli = [l for l in (out / "best.toml").read_text().splitlines() if not l.startswith("#")]
    assert [l for l in t["best_toml"].splitlines() if not l.startswith("#")] == best_cli
    assert set(t["best"]) == {c for c in t["history"] if c.startswith("attitude.")}


def test_bad_arguments_raise_the_cli_messages_and_change_nothing(exp, tmp_path):
    p = cli("simulate", CONICAL, "--set", "plant.mass=-1", "--out", tmp_path / "x", cwd=tmp_path)
    assert p.returncode == 2
    with pytest.raises(quadtune.ConfigError) as e:
        quadtune.load(CONICAL, set={"plant.mass": -1})
    assert str(e.value) in p.stderr and "plant.mass: found -1" in str(e.value)
    with pytest.raises(quadtune.ConfigError, match="no_such_key"):
        quadtune.load(CONICAL, set={"no_such_key": 1})
    with pytest.raises(quadtune.ConfigError, match="missing.toml"):
        quadtune.load(SRC / "missing.toml")
    assert issubclass(quadtune.ConfigError, ValueError)
    with pytest.raises(quadtune.ConfigError, match="expected an integer >= 0"):
        quadtune.simulate_batch(exp, [1, -2])
    with pytest.raises(quadtune.ConfigError, match="--runs"):
        quadtune.verify(exp, runs=0)
    with pytest.raises(quadtune.ConfigError, match="--budget"):
        quadtune.tune(exp, "pid", budget=0)
    with pytest.raises(ValueError):
        quadtune.simulate(exp, controller="lqr")
    with pytest.raises(TypeError, match="unexpected keyword argument 'run'"):
        quadtune.verify(exp, run=3)
    with pytest.raises(TypeError):
        quadtune.load(CONICAL, set={"plant.mass": object()})
    with pytest.raises(TypeError, match="runs: found a str, expected an int"):
        quadtune.verify(exp, runs="10")
    with pytest.raises(TypeError, match="budget: found a bool"):
        quadtune.tune(exp, "pid", budget=True)
    with pytest.raises(TypeError):
        quadtune.verify(exp, draws={"plant.Ix": 3})
    assert exp["plant.mass"] == 0.429 and exp.set == ["experiment.duration=3.0"]
    assert list(tmp_path.iterdir()) == []  # nothing written by any of them


def test_an_experiment_whose_file_changed_since_load_is_refused(tmp_path):
    f = tmp_path / "e.toml"
    f.write_text(f'extends = "{CONICAL}"\n[experiment]\nduration = 1.0\n')
    e = quadtune.load(f)
    assert quadtune.simulate(e, timeseries=False).rows == 100
    f.write_text(f'extends = "{CONICAL}"\n[experiment]\nduration = 2.0\n')
    for call in (lambda: quadtune.simulate(e), lambda: quadtune.simulate_batch(e, [1]),
                 lambda: quadtune.verify(e, runs=2), lambda: quadtune.tune(e, "pid", budget=1)):
        with pytest.raises(quadtune.ConfigError, match="changed since quadtune.load"):
            call()


def test_ctrl_c_stops_a_long_call_with_keyboard_interrupt():
    script = textwrap.dedent(f"""
        import sys, time, quadtune
        exp = quadtune.load({str(CONICAL)!r})
        print("start", flush=True)
        t0 = time.time()
        try:
            quadtune.simulate_batch(exp, list(range(100000)), threads=1)
            print("finished")
        except KeyboardInterrupt:
            print("interrupted", round(time.time() - t0, 1), flush=True)
        r = quadtune.simulate(exp, seed=1, timeseries=False)   # the module works on afterwards
        print(r.status)
    """)
    p = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True, env=os.environ)
    assert p.stdout.readline().strip() == "start"
    import time
    time.sleep(0.5)
    p.send_signal(signal.SIGINT)
    out, _ = p.communicate(timeout=60)
    lines = out.split()
    assert lines[0] == "interrupted" and lines[-1] == "ok", out
