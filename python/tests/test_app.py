"""The scpg app from Python against the CLI: same checks and messages, same summary and time
series (same seed, same bits), Ctrl-C keeps the partial record.

The CLI binary is `$SCPG_BIN`, else `<repo>/target/release/scpg` (built with `cargo build
--release -p scpg` when missing).
"""

import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import scpg

REPO = Path(__file__).resolve().parents[2]

# A short spiking closed loop: every part of the engine, a few seconds.
SHORT = {"cpg.neurons_per_ensemble": 60, "duration_s": 2, "output.animation": False}

# Wall times: the only summary fields that differ between two runs of the same scenario.
TIMING = {"build_s", "run_s", "realtime_factor", "setup_wall_s", "execution_wall_s", "host_io_wall_s"}


@pytest.fixture(scope="session")
def cli():
    env = os.environ.get("SCPG_BIN")
    path = Path(env) if env else REPO / "target" / "release" / "scpg"
    if not env and not path.exists():
        subprocess.run(
            ["cargo", "build", "--release", "-p", "scpg", "--bin", "scpg"], cwd=REPO, check=True
        )
    assert path.exists(), f"no scpg binary at {path} (set SCPG_BIN)"
    return path


def run_cli(cli, *args, check=True):
    r = subprocess.run([str(cli), *args], capture_output=True, text=True, timeout=600)
    if check:
        assert r.returncode == 0, r.stderr
    return r


def sets(overrides):
    """The overrides as the CLI's --set arguments (strings as bare words)."""
    out = []
    for k, v in overrides.items():
        lit = ("true" if v else "false") if isinstance(v, bool) else str(v)
        out += ["--set", f"{k}={lit}"]
    return out


def untimed(x):
    if isinstance(x, dict):
        return {k: untimed(v) for k, v in x.items() if k not in TIMING}
    if isinstance(x, list):
        return [untimed(v) for v in x]
    return x


def npz(path):
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


def assert_same_bits(a, b):
    assert list(a) == list(b)
    for k in a:
        assert a[k].dtype == b[k].dtype == np.float64, k
        assert a[k].shape == b[k].shape, k
        assert a[k].tobytes() == b[k].tobytes(), f"column {k} differs"


def test_list_scenarios_is_the_clis_list(cli):
    lines = run_cli(cli, "list").stdout.splitlines()
    assert scpg.list_scenarios() == [line.split()[0] for line in lines]
    described = scpg.list_scenarios(descriptions=True)
    assert len(described) == len(lines) == 9
    for line, (name, d) in zip(lines, described.items()):
        text = line[len(name) :].strip().removesuffix("(default)").strip()
        assert text == d and d, line
    assert scpg.DEFAULT_SCENARIO in described
    assert "(default)" in next(line for line in lines if line.startswith(scpg.DEFAULT_SCENARIO))


def test_a_run_has_the_clis_summary_files_and_time_series_bit_for_bit(cli, tmp_path):
    res = scpg.run_scenario("s2_straight", overrides=SHORT, out=tmp_path / "py")
    run_cli(cli, "run", "s2_straight", *sets(SHORT), "--out", str(tmp_path / "cli"), "--quiet")
    with open(tmp_path / "cli" / "summary.json") as f:
        theirs = json.load(f)

    assert isinstance(res, scpg.RunResult)
    assert res.dir == tmp_path / "py"
    assert res.complete and res.stop_reason == "finished"
    assert res.summary.keys() == theirs.keys()
    assert untimed(res.summary) == untimed(theirs)
    # the run was what was asked: spiking, 60 per ensemble, 2 s, a body
    s = res.summary
    assert (s["model"], s["backend"], s["neurons_per_ensemble"]) == ("spiking", "cpu", 60)
    assert s["simulated_s"] == 2 and s["neurons_total"] > 0 and s["seed"] == 1
    assert s["forward_speed_mps"] is not None
    assert sorted(p.name for p in res.files) == sorted(theirs["files"])
    assert all(p.is_file() for p in res.files)
    assert "robot.gif" not in theirs["files"] and "trajectory.png" in theirs["files"]
    assert (tmp_path / "py" / "scenario.toml").read_text() == (
        tmp_path / "cli" / "scenario.toml"
    ).read_text()

    # time series: the CLI's npz, bit for bit, columns in the CSV's order
    theirs_ts = npz(tmp_path / "cli" / "timeseries.npz")
    header = (tmp_path / "cli" / "timeseries.csv").read_text().splitlines()[0].split(",")
    assert list(res.timeseries) == header
    assert_same_bits(res.timeseries, {k: theirs_ts[k] for k in header})
    assert len(res.timeseries["t_s"]) == 400  # 2 s at output.sample_dt_s = 5 ms
    assert res.timeseries["t_s"][-1] == pytest.approx(2.0)
    assert {"psi_0_rad", "x_hat_15", "head_x_m", "q_7_rad", "power_w"} <= set(header)
    assert res.shape.shape[1:] == (9, 3)
    assert_same_bits(
        {"shape": res.shape, "shape_t_s": res.shape_t_s},
        {"shape": theirs_ts["shape"], "shape_t_s": theirs_ts["shape_t_s"]},
    )
    # a run folder of the CLI opens the same way
    assert untimed(scpg.RunResult(tmp_path / "cli").summary) == untimed(res.summary)

    r = repr(res)
    assert r.startswith("RunResult('s2_straight', complete=True, stop_reason='finished'")
    assert str(tmp_path / "py") in r


def test_a_dict_is_the_toml_file(tmp_path):
    tomllib = pytest.importorskip("tomllib")
    text = (REPO / "scenarios" / "s5_barrier_adaptive.toml").read_text()
    path = tmp_path / "barrier.toml"
    path.write_text(text)
    d = tomllib.loads(text)
    d["name"] = "barrier"  # the file's stem names the file's run; a dict's is `dict`
    ov = {"cpg.neurons_per_ensemble": 40, "duration_s": 3, "output.plots": False, "output.animation": False}

    assert scpg.resolve_scenario(d, ov) == scpg.resolve_scenario(path, ov)
    from_file = scpg.run_scenario(str(path), ov, out=tmp_path / "file")
    from_dict = scpg.run_scenario(d, ov, out=tmp_path / "dict")
    assert from_file.summary["scenario"] == from_dict.summary["scenario"] == "barrier"
    assert untimed(from_dict.summary) == untimed(from_file.summary)
    assert from_dict.summary["zones"] and from_dict.summary["neurons_per_ensemble"] == 40
    assert_same_bits(from_dict.timeseries, from_file.timeseries)
    # the resolved scenarios differ only in the comment naming where they came from
    a = (tmp_path / "file" / "scenario.toml").read_text().split("\n", 1)
    b = (tmp_path / "dict" / "scenario.toml").read_text().split("\n", 1)
    assert a[0].endswith(str(path)) and b[0].endswith("from dict")
    assert a[1] == b[1]

    # without a name, a dict's run is `dict`
    assert 'name = "dict"' in scpg.resolve_scenario({"duration_s": 1})


def test_override_values_get_the_clis_types(cli):
    ov = {
        "duration_s": 2,
        "seed": 18446744073709551615,  # above TOML's i64: a string of digits, as --set gives
        "drive.left": 2.5,
        "cpg.model": "maths",
        "cpg.params.alpha": 0.3,
        "control.enabled": True,
        "drive.schedule": [{"t_s": 1, "left": 2, "right": 4}],
        "water.zones": [],
    }
    args = [
        "--set", "duration_s=2",
        "--set", "seed=18446744073709551615",
        "--set", "drive.left=2.5",
        "--set", "cpg.model=maths",
        "--set", "cpg.params.alpha=0.3",
        "--set", "control.enabled=true",
        "--set", "drive.schedule=[{t_s=1, left=2, right=4}]",
        "--set", "water.zones=[]",
    ]  # fmt: skip
    out = run_cli(cli, "validate", "s4_barrier", *args, "--verbose").stdout
    resolved = out.rsplit("\n", 2)[0] + "\n"
    assert scpg.resolve_scenario("s4_barrier", ov) == resolved
    assert 'seed = "18446744073709551615"' in resolved
    # numpy scalars and arrays are their Python values
    ov_np = dict(ov, **{"duration_s": np.int64(2), "drive.left": np.float64(2.5)})
    ov_np["control.enabled"] = np.bool_(True)
    ov_np["drive.schedule"] = [{"t_s": np.int32(1), "left": 2, "right": 4}]
    assert scpg.resolve_scenario("s4_barrier", ov_np) == resolved
    two = scpg.resolve_scenario("s4_barrier", {"body.initial_position_m": np.array([0.5, 1.0])})
    assert "initial_position_m = [0.5, 1.0]" in two


@pytest.mark.parametrize(
    "scenario, overrides, cli_args, key",
    [
        ("s2_straight", {"control.enable": True}, ["--set", "control.enable=true"], "control.enable"),
        ("s2_straight", {"cpg.neurons_per_ensemble": 0}, ["--set", "cpg.neurons_per_ensemble=0"], "cpg.neurons_per_ensemble"),
        ("s2_straight", {"drive.left": -1.0}, ["--set", "drive.left=-1.0"], "drive.left"),
        ("s2_straight", {"cpg.model": "neural"}, ["--set", "cpg.model=neural"], "cpg.model"),
        ("s2_straight", {"duration_s": float("inf")}, ["--set", "duration_s=inf"], "duration_s"),
        ("no_such_scenario", None, [], None),
    ],
)
def test_bad_input_raises_the_clis_message(cli, tmp_path, scenario, overrides, cli_args, key):
    with pytest.raises(scpg.ScenarioError) as e:
        scpg.run_scenario(scenario, overrides, out=tmp_path / "run")
    assert isinstance(e.value, ValueError)
    # `scpg validate` prints the error as it is; `scpg run` adds its cause again where it has one
    r = run_cli(cli, "validate", scenario, *cli_args, check=False)
    assert r.returncode == 2
    assert f"error: {e.value}" == r.stderr.strip()
    r = run_cli(cli, "run", scenario, *cli_args, "--out", str(tmp_path / "cli"), check=False)
    assert r.returncode == 2 and r.stderr.startswith(f"error: {e.value}")
    assert e.value.key == key
    if key:
        assert f"`{key}`" in str(e.value)
    if "neurons_per_ensemble" in (key or ""):
        assert "allowed: " in str(e.value) and e.value.allowed and e.value.value == "0"
    if scenario == "no_such_scenario":
        assert "s5_barrier_adaptive" in str(e.value)
    # nothing was run
    assert not (tmp_path / "run").exists()


def test_a_bad_dict_names_the_key(tmp_path):
    with pytest.raises(scpg.ScenarioError, match=r"^dict: key `cpg.neurons`: unknown field"):
        scpg.run_scenario({"cpg": {"neurons": 5}}, out=tmp_path / "a")
    with pytest.raises(scpg.ScenarioError, match=r"^dict: key `drive.left`: None has no TOML form"):
        scpg.run_scenario({"drive": {"left": None}}, out=tmp_path / "b")
    with pytest.raises(scpg.ScenarioError, match=r"^overrides: key `drive.left`: None"):
        scpg.run_scenario("s2_straight", {"drive.left": None}, out=tmp_path / "c")
    with pytest.raises(scpg.ScenarioError, match=r"dict: key `duration_s` = 0 is out of range"):
        scpg.run_scenario({"duration_s": 0}, out=tmp_path / "d")
    with pytest.raises(TypeError):
        scpg.run_scenario(42)
    assert not any(tmp_path.iterdir())


def test_out_must_be_new_or_empty(tmp_path):
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("x")
    with pytest.raises(FileExistsError, match="is not empty"):
        scpg.run_scenario("s2_straight", {"cpg.model": "maths", "duration_s": 1}, out=tmp_path / "full")
    (tmp_path / "empty").mkdir()
    res = scpg.run_scenario(
        "s2_straight",
        {"cpg.model": "maths", "duration_s": 1, "output.plots": False, "output.animation": False},
        out=tmp_path / "empty",
    )
    assert res.complete and res.summary["backend"] == "maths-rk4"


def test_without_out_a_new_folder_in_the_temporary_folder_is_kept():
    ov = {"cpg.model": "maths", "duration_s": 8, "output.plots": False, "output.animation": False}
    a = scpg.run_scenario("i1_limit_cycle", ov)
    b = scpg.run_scenario("i1_limit_cycle", ov)
    try:
        root = Path(tempfile.gettempdir()) / "scpg-runs"
        for r in (a, b):
            assert r.dir.parent == root and r.dir.name.startswith("i1_limit_cycle-")
            assert (r.dir / "summary.json").is_file() and r.complete
        assert a.dir != b.dir
        assert "body" not in " ".join(a.timeseries) and "head_x_m" not in a.timeseries
        assert a.shape is None
        assert_same_bits(a.timeseries, b.timeseries)
    finally:
        import shutil

        for r in (a, b):
            shutil.rmtree(r.dir, ignore_errors=True)


def test_a_failed_run_raises_run_error_with_the_stop_reason(cli, tmp_path):
    # Joint targets of tens of radians (alpha = 50) whip the body past its speed envelope.
    ov = {"cpg.model": "maths", "cpg.params.alpha": 50, "duration_s": 5, "output.animation": False}
    with pytest.raises(scpg.RunError) as e:
        scpg.run_scenario("s2_straight", ov, out=tmp_path / "py")
    assert isinstance(e.value, RuntimeError)
    assert str(e.value).startswith("run stopped: error: body at step")
    assert e.value.run_dir == str(tmp_path / "py")
    res = e.value.result
    assert not res.complete and res.stop_reason.startswith("error: body at step")
    assert e.value.stop_reason == res.stop_reason
    assert 0 < res.summary["simulated_s"] < 5  # it blows up within its first steps
    assert "t_s" in res.timeseries and "timeseries.npz" in res.summary["files"]
    r = run_cli(cli, "run", "s2_straight", *sets(ov), "--out", str(tmp_path / "cli"), "--quiet", check=False)
    assert r.returncode == 1
    with open(tmp_path / "cli" / "summary.json") as f:
        theirs = json.load(f)
    assert untimed(theirs) == untimed(res.summary)
    theirs_ts = npz(tmp_path / "cli" / "timeseries.npz")
    assert_same_bits(res.timeseries, {k: v for k, v in theirs_ts.items() if not k.startswith("shape")})
    assert_same_bits({"shape": res.shape}, {"shape": theirs_ts["shape"]})


# The child: a long spiking run with the progress line on stderr.
CHILD = """
import sys, scpg
ov = {"cpg.neurons_per_ensemble": 100, "duration_s": 300, "output.animation": False}
catch = sys.argv[2] == "catch"
try:
    scpg.run_scenario("s2_straight", ov, out=sys.argv[1], progress=True)
except KeyboardInterrupt as e:
    if not catch:
        raise
    import json
    print(json.dumps({"run_dir": e.run_dir, "complete": e.result.complete,
                      "stop_reason": e.result.stop_reason, "rows": len(e.result.timeseries["t_s"]),
                      "simulated_s": e.result.summary["simulated_s"]}))
    sys.exit(7)
print("not interrupted")
"""


def interrupt_child(out, mode):
    """Start the child, SIGINT it once its loop has run about 1 s, return (rc, stdout, stderr,
    seconds from the signal to its exit)."""
    p = subprocess.Popen(
        [sys.executable, "-c", CHILD, str(out), mode],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    err = []
    in_loop = threading.Event()

    def read():
        while True:
            c = p.stderr.read(1)
            if not c:
                return
            err.append(c)
            if not in_loop.is_set() and "simulate" in "".join(err[-200:]):
                in_loop.set()

    t = threading.Thread(target=read, daemon=True)
    t.start()
    try:
        assert in_loop.wait(120), "the run never reached its loop: " + "".join(err)
        time.sleep(1.0)
        assert p.poll() is None, "the run ended before the signal"
        p.send_signal(signal.SIGINT)
        sent = time.monotonic()
        stdout = p.stdout.read()
        rc = p.wait(120)
        took = time.monotonic() - sent
    finally:
        if p.poll() is None:
            p.kill()
    t.join(10)
    return rc, stdout, "".join(err), took


def check_partial_record(out):
    with open(out / "summary.json") as f:
        s = json.load(f)
    assert s["complete"] is False and s["stop_reason"] == "interrupted"
    assert 0 < s["simulated_s"] < 300
    res = scpg.RunResult(out)
    n = len(res.timeseries["t_s"])
    assert n == round(s["simulated_s"] / 0.001) // 5 and n > 0
    assert all(len(v) == n for v in res.timeseries.values())
    assert sorted(s["files"]) == sorted(
        p.name for p in out.iterdir()
    ), "every file of the folder is listed, no temporary is left"
    assert "trajectory.png" in s["files"]
    return s


def test_ctrl_c_raises_keyboard_interrupt_and_keeps_the_partial_record(tmp_path):
    out = tmp_path / "run"
    rc, stdout, stderr, took = interrupt_child(out, "raise")
    assert rc != 0 and "not interrupted" not in stdout
    assert "Traceback" in stderr and "KeyboardInterrupt" in stderr, stderr[-2000:]
    assert f"scpg: the run folder {out} holds what was recorded" in stderr
    assert took < 30
    check_partial_record(out)


def test_a_caught_keyboard_interrupt_carries_the_partial_result(tmp_path):
    out = tmp_path / "run"
    rc, stdout, stderr, _ = interrupt_child(out, "catch")
    assert rc == 7, stderr[-2000:]
    got = json.loads(stdout.strip().splitlines()[-1])
    s = check_partial_record(out)
    assert got == {
        "run_dir": str(out),
        "complete": False,
        "stop_reason": "interrupted",
        "rows": round(s["simulated_s"] / 0.001) // 5,
        "simulated_s": s["simulated_s"],
    }
