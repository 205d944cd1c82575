"""Studies: spec checks and expansion, a real two-worker run at toy budgets, resume, refusal, report."""

from __future__ import annotations

import json
import re
from pathlib import Path

import jsonschema
import pytest

from sbdata.cli import main
from sbdata.study.figures import _line_styles
from sbdata.study.report import report
from sbdata.study.runner import claim, run_study
from sbdata.study.spec import StudySpecError, read_spec

EVAL = Path(__file__).resolve().parents[1] / "eval"
TINY_SPEC = """name = "tiny"
scenarios = ["sb1-summer"]
seeds = [0, 1]

[env]
plan_scale = 0.15
calibrated = false

[budget]
iterations = 2
updates_per_iteration = 3
eval_every = 1
offline_updates = 4
offline_eval_every = 2
batch_size = 32

[[methods]]
name = "sac"
algorithm = "sac"
buffer = ["schedule:288", "empty"]

[[methods]]
name = "bc"
algorithm = "bc"
dataset = "schedule:0.5,min-action:0.5"
total = 300
"""


BC = 'algorithm = "bc"'


def write(tmp_path: Path, text: str, name: str = "spec.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda s: s.replace('name = "tiny"', 'name = "tiny"\ncolour = "red"'), r"unknown key\(s\) \['colour'\]"),
        (
            lambda s: s.replace('buffer = ["schedule:288", "empty"]', 'dataset = "schedule:1.0"'),
            r"\(sac\): unknown key",
        ),
        (lambda s: s.replace('algorithm = "bc"', 'algorithm = "ppo"'), "unknown algorithm 'ppo'"),
        (lambda s: s.replace('dataset = "schedule:0.5,min-action:0.5"\n', ""), "needs a dataset mix"),
        (lambda s: s.replace('["sb1-summer"]', '["sb9"]'), "unknown scenario 'sb9'"),
        (lambda s: s.replace("seeds = [0, 1]", "seeds = []"), "seeds must be"),
        (lambda s: s.replace("iterations = 2", "iterations = 0"), "iterations must be"),
        (lambda s: s.replace('name = "bc"', 'name = "sac"'), "used twice"),
        (lambda s: s.replace("[budget]", "[budget]\nepochs = 3"), r"\[budget\]: unknown key"),
        (lambda s: s.replace(BC, BC + '\nscenarios = ["sb1-winter"]'), "not one of the study"),
        (lambda s: s.replace(BC, BC + "\nbudget = { epochs = 3 }"), r"#2 budget: unknown key"),
        (lambda s: s.replace(BC, BC + "\nbudget = { iterations = -1 }"), "iterations must be"),
        (
            lambda s: s.replace("calibrated = false", "calibrated = false\nbogus = 1"),
            r"environment keywords \['bogus'\]",
        ),
        (lambda s: s.replace(BC, BC + '\nenv_discount = "couple"'), "env_discount must be 'coupled' or 'ignore'"),
        (lambda s: s.replace(BC, BC + '\ngamma = "high"'), "gamma must be a number"),
        (lambda s: s.replace('"schedule:288", "empty"', '"nonexistent:10", "empty"'), "no dataset 'nonexistent'"),
        (lambda s: s.replace('"schedule:288", "empty"', '"schedule:abc"'), "malformed mix item"),
        (lambda s: s.replace('scenarios = ["sb1-summer"]', "scenarios = []"), "scenarios must be a non-empty list"),
        (lambda s: "methods = []\n" + s[: s.index("[[methods]]")], "methods must be a non-empty list"),
        (lambda s: s.replace("[budget]", "[budget]\nstop_when_converged = 1"), "must be true or false"),
    ],
)
def test_bad_specs_are_rejected_naming_the_key(tiny_datasets, tmp_path, edit, message):
    with pytest.raises(StudySpecError, match=message):
        read_spec(write(tmp_path, edit(TINY_SPEC)))


def test_grid_expansion(tiny_datasets, tmp_path):
    spec = read_spec(
        write(
            tmp_path,
            TINY_SPEC.replace(
                'buffer = ["schedule:288", "empty"]',
                'buffer = ["schedule:288", "empty"]\nenv_discount = ["coupled", "ignore"]',
            ),
        )
    )
    runs = spec.runs()
    assert len(runs) == 2 * 2 * 2 + 2  # sac: 2 buffers x 2 discounts x 2 seeds; bc: 2 seeds
    assert len({r.run_id for r in runs}) == len(runs)
    assert {r.params["env_discount"] for r in runs if r.algorithm == "sac"} == {"coupled", "ignore"}


def test_methods_narrow_scenarios_and_override_the_budget(tmp_path, real_catalogue):
    text = (
        TINY_SPEC.replace('["sb1-summer"]', '["sb1-summer", "sb1-winter"]')
        .replace('algorithm = "bc"', 'algorithm = "bc"\nscenarios = ["sb1-winter"]\nbudget = { offline_updates = 9 }')
        .replace("plan_scale = 0.15\ncalibrated = false\n", "")  # the real catalogue's datasets: full size
    )
    runs = read_spec(write(tmp_path, text)).runs()
    bc = [r for r in runs if r.algorithm == "bc"]
    sac = [r for r in runs if r.algorithm == "sac"]
    assert {r.scenario for r in bc} == {"sb1-winter"} and {r.scenario for r in sac} == {"sb1-summer", "sb1-winter"}
    assert {r.budget["offline_updates"] for r in bc} == {9} and {r.budget["offline_updates"] for r in sac} == {4}
    assert all(r.budget["iterations"] == 2 for r in runs)


def test_short_names_resolve_to_the_newest_version_of_the_runs_env(real_catalogue):
    """`schedule` in a mix is the newest version recorded in the run's env, and a version of another env
    (another reward cap, another reset field) is refused by name."""
    from sbdata.env import make_config
    from sbdata.train.buffers import BufferSpecError, Source, check_sources, resolve_source

    cap = {"reward_max_electricity_w": 160_000.0}
    assert resolve_source("schedule", "sb1-winter") == "sbdata/sb1-winter/schedule-v4"
    assert resolve_source("schedule", "sb1-winter", cap) == "sbdata/sb1-winter/schedule-v3"
    assert resolve_source("schedule", "sb1-winter", {**cap, "reset": "conditioned"}) == "sbdata/sb1-winter/schedule-v2"
    assert resolve_source("schedule", "sb1-winter", {"reset": "conditioned"}) == "sbdata/sb1-winter/schedule-v4"
    for old, differs in (("v3", "reward_max_electricity_w"), ("v1", "reset")):
        with pytest.raises(BufferSpecError, match=f"recorded in another env .*{differs}"):
            check_sources([Source(f"sbdata/sb1-winter/schedule-{old}", 288)], make_config(scenario="sb1-winter"))
    # The days scenarios' v3 is on their 2-mode network, v2 on the node-mean one (`zone_modes=0`).
    assert resolve_source("schedule", "sb1-winter-days") == "sbdata/sb1-winter-days/schedule-v3"
    assert resolve_source("schedule", "sb1-winter-days", {"zone_modes": 0}) == "sbdata/sb1-winter-days/schedule-v2"
    with pytest.raises(BufferSpecError, match="recorded in another env .*zone_modes"):
        check_sources([Source("sbdata/sb1-winter-days/schedule-v2", 288)], make_config(scenario="sb1-winter-days"))


@pytest.mark.parametrize(
    "name",
    [
        "smoke",
        "paper",
        "buffer-mix",
        "default",
        "summer-short",
        "converged",
        "bf16-winter",
        "residual",
        "residual-realistic",
    ],
)
def test_shipped_specs_parse_and_every_run_passes_its_checks(name, real_catalogue):
    """Each shipped spec's runs pass what a worker would check (their datasets were recorded in the
    run's env: sbdata 0.1's studies pin its conditioned field and 160 kW cap, and find its v2 data)."""
    spec = read_spec(EVAL / f"{name}.toml")
    assert spec.runs() and len(spec.seeds) >= 2
    for run in spec.runs():
        run.check()


@pytest.mark.parametrize("name", ["paper", "buffer-mix", "default", "summer-short"])
def test_a_shipped_spec_reruns_in_the_env_of_its_committed_results(name, real_catalogue):
    """Rerunning a spec whose results are committed (eval/<name>/records) trains on data recorded in the
    env of those results' datasets: sbdata 0.1's studies ran on the conditioned field, which their specs
    now pin, and would otherwise rerun on today's operational field at five times the cost."""
    from sbdata.datasets.recipes import get_recipe
    from sbdata.env import make_config
    from sbdata.train.buffers import env_differences

    spec = read_spec(EVAL / f"{name}.toml")
    runs = {(r.method, r.scenario, r.seed, json.dumps(r.params, sort_keys=True)): r for r in spec.runs()}
    checked = 0
    for path in sorted((EVAL / name / "records").glob("*.json")):
        record = json.loads(path.read_text())
        r = record["run"]
        run = runs[(r["method"], r["scenario"], r["seed"], json.dumps(r["params"], sort_keys=True))]
        config = make_config(scenario=run.scenario, **run.env)
        for dataset_id in record["datasets"]:
            differ = env_differences(get_recipe(dataset_id), config)
            assert not differ, f"{path.name}: {dataset_id} was recorded in another env than the spec's ({differ})"
            checked += 1
    assert checked >= 9


@pytest.mark.parametrize("name", ["paper", "buffer-mix", "default", "summer-short", "converged", "bf16-winter"])
def test_a_committed_study_directory_accepts_todays_environments(name, real_catalogue):
    """The environment digests a published study recorded are what this sbdata computes for its spec: a
    setting added since, at the value that runs what ran before it (`SETTINGS_ADDED_LATER`), does not make
    `sbdata study run` refuse the directory as made on other settings."""
    from sbdata.study.runner import environments

    marker = json.loads((EVAL / name / "study.json").read_text())
    if "environments" not in marker:
        pytest.skip(f"eval/{name} predates recorded environments (its references are checked instead)")
    assert environments(read_spec(EVAL / f"{name}.toml")) == marker["environments"]


def test_the_committed_leaderboards_validate():
    """Every published leaderboard (eval/<study>/leaderboard.json) follows the schema users validate it with."""
    schema = json.loads((EVAL / "leaderboard.schema.json").read_text())
    boards = sorted(EVAL.glob("*/leaderboard.json"))
    assert len(boards) >= 3
    for path in boards:
        jsonschema.validate(json.loads(path.read_text()), schema)


def test_the_committed_leaderboards_are_what_their_records_give_today():
    """Each published leaderboard's entries, gap rows, buffer-bias and ablation rows are what the report computes from
    its committed records now (a reporting fix republishes them); the bias rows compare with the empty buffer."""
    from sbdata.study.leaderboard import load_records, merge
    from sbdata.study.statistics import ablation_bias, buffer_bias, gap_decomposition

    boards = sorted(p.parent for p in EVAL.glob("*/leaderboard.json") if (p.parent / "records").is_dir())
    assert len(boards) >= 3
    for folder in boards:
        board = json.loads((folder / "leaderboard.json").read_text())
        records, _ = load_records(folder)
        entries = merge(records)
        assert len(entries) == len(board["entries"]), folder.name
        bias = buffer_bias(entries, records)
        assert json.loads(json.dumps(bias)) == board["buffer_bias"], folder.name
        assert json.loads(json.dumps(gap_decomposition(entries))) == board["gap_decomposition"], folder.name
        assert json.loads(json.dumps(ablation_bias(entries, records))) == board["ablation_bias"], folder.name
        empties = {(e["scenario"], e["method"], json.dumps(e["budget"])) for e in entries if e.get("mix") == "empty"}
        for scenario, rows in bias.items():
            assert all((scenario, r["empty"], json.dumps(r["budget"])) in empties for r in rows), folder.name


def test_study_runs_resumes_refuses_and_reports(tiny_datasets, tmp_path):
    spec = write(tmp_path, TINY_SPEC)
    out = tmp_path / "results"
    result = run_study(spec, out, workers=2, progress=False)
    assert result == {"runs": 6, "skipped": 0, "done": 6, "busy": [], "finished_elsewhere": [], "failed": {}}
    records = sorted((out / "records").glob("*.json"))
    assert len(records) == 6
    # Compute across resumes: the run's iterations' own times, whatever process ran them.
    first = json.loads(records[0].read_text())
    lines = [json.loads(x) for x in (out / "runs" / first["run"]["run_id"] / "metrics.jsonl").read_text().splitlines()]
    spent = sum(m.get("collect_s", 0.0) + m.get("update_s", 0.0) + m.get("eval_s", 0.0) for m in lines)
    assert first["train_time_s"] == pytest.approx(spent) and 0 < spent
    assert run_study(spec, out, workers=2, progress=False)["skipped"] == 6

    other = write(tmp_path, TINY_SPEC.replace("seeds = [0, 1]", "seeds = [0, 1, 2]"), "other.toml")
    with pytest.raises(StudySpecError, match="from another spec .* a run of this spec too: --amend extends"):
        run_study(other, out, progress=False)
    # --amend takes an edited spec whose runs include every record, and refuses one that orphans records
    narrowed = write(tmp_path, TINY_SPEC.replace('buffer = ["schedule:288", "empty"]', 'buffer = ["empty"]'), "n.toml")
    with pytest.raises(StudySpecError, match=r"its records sac-sb1-summer-s\d-\w+, .* are no runs of this spec"):
        run_study(narrowed, out, progress=False, amend=True)
    reworded = write(tmp_path, TINY_SPEC.replace('name = "tiny"', 'name = "tiny"\ndescription = "reworded"'), "r.toml")
    first_sha = json.loads((out / "study.json").read_text())["spec_sha256"]
    assert run_study(reworded, out, progress=False, amend=True)["skipped"] == 6
    assert (out / "spec.toml").read_text() == reworded.read_text()
    assert json.loads((out / "study.json").read_text())["amended_from"] == [first_sha]
    assert run_study(spec, out, progress=False, amend=True)["skipped"] == 6  # and back
    assert json.loads((out / "study.json").read_text())["spec_sha256"] == first_sha

    marker = json.loads((out / "study.json").read_text())
    assert list(marker["environments"]) == ['sb1-summer {"calibrated": false, "plan_scale": 0.15}']
    marker["environments"] = {k: "0" * 12 for k in marker["environments"]}  # as if the scenario had changed
    (out / "study.json").write_text(json.dumps(marker))
    with pytest.raises(StudySpecError, match="made on other settings or zone networks of sb1-summer"):
        run_study(spec, out, progress=False)
    del marker["environments"]  # a directory of an sbdata that recorded none is checked by its references
    (out / "study.json").write_text(json.dumps(marker))
    reference = next((out / "runs").glob("*/reference.json"))
    good = json.loads(reference.read_text())
    reference.write_text(json.dumps({**good, "floor": {**good["floor"], "episode_return": -1.0}}))
    with pytest.raises(StudySpecError, match="made in another environment of sb1-summer"):
        run_study(spec, out, progress=False)
    reference.write_text(json.dumps(good))  # ... and gains them when they are what this sbdata measures
    for path in records:  # as an older sbdata wrote them: without their environment
        path.write_text(json.dumps({k: v for k, v in json.loads(path.read_text()).items() if k != "environment"}))
    assert run_study(spec, out, workers=2, progress=False)["skipped"] == 6
    assert "environments" in json.loads((out / "study.json").read_text())
    envs = set(json.loads((out / "study.json").read_text())["environments"].values())
    assert {json.loads(p.read_text())["environment"] for p in records} == envs, "its records gain them too"
    # A record of the same scenario made in another environment is not merged with the others.
    stale = json.loads(records[0].read_text())
    stale["run"]["run_id"] = "stale-run"
    stale["environment"] = "0" * 12
    (out / "records" / "stale-run.json").write_text(json.dumps(stale))
    assert any(
        r.startswith("stale-run: made in another environment of sb1-summer")
        for r in report(out, tmp_path / "b0")["rejected"]
    )
    (out / "records" / "stale-run.json").unlink()

    bad = json.loads(records[0].read_text())
    del bad["summary"]["converged"]["total_cost_usd"]
    (out / "records" / "broken.json").write_text(json.dumps(bad))
    summary = report(out, tmp_path / "board")
    assert len(summary["rejected"]) == 1 and summary["rejected"][0].startswith("broken.json")
    board = json.loads((tmp_path / "board" / "leaderboard.json").read_text())
    jsonschema.validate(board, json.loads((EVAL / "leaderboard.schema.json").read_text()))
    sac = [e for e in board["entries"] if e["method"] == "sac"]
    assert {e["mix"] for e in sac} == {"schedule:288", "empty"}
    assert all(e["seeds"] == [0, 1] and e["total_cost_usd"]["n"] == 2 for e in sac)
    assert all(e["effective_gamma"] == pytest.approx(0.891) for e in sac)
    assert {e["method"] for e in board["entries"]} >= {"schedule", "floor (min-action)", "random", "bc"}
    assert all(e["converged_seeds"] == 0 for e in sac), "two iterations cannot meet the convergence criterion"
    assert "| 0/2 |" in (tmp_path / "board" / "leaderboard.md").read_text()
    assert len(summary["figures"]) == 7 and all(Path(p).stat().st_size > 0 for p in summary["figures"])
    assert {Path(p).name for p in summary["figures"]} >= {
        "sb1-summer-learning-curves.png",  # SAC's, over its temperature
        "sb1-summer-offline-curves.png",  # BC's, on its own update axis
    }
    assert (
        "| sb1-summer | zone fidelity, uncalibrated, uniform 294 K, plan scale 0.15 | sac |"
        in (tmp_path / "board" / "leaderboard.md").read_text()
    )
    # Table 2: schedule -> pre-filled -> empty -> floor, the two differences adding up to the whole gap.
    rows = {r["component"].split(" (")[0]: r for r in board["gap_decomposition"]["sb1-summer"]}
    pre, empty = (next(e for e in sac if e["mix"] == m)["total_cost_usd"]["mean"] for m in ("schedule:288", "empty"))
    floor = sac[0]["floor_usd"]
    assert rows["SAC pre-filled"]["cost_usd"] == pre and rows["SAC empty buffer"]["cost_usd"] == empty
    bias, residual = rows["buffer bias"], rows["residual"]
    assert bias["difference"] and residual["difference"] and not rows["SAC empty buffer"]["difference"]
    assert bias["cost_usd"] == pytest.approx(pre - empty) and residual["cost_usd"] == pytest.approx(empty - floor)
    assert bias["cost_usd"] + residual["cost_usd"] == pytest.approx(pre - sac[0]["floor_usd"])
    if pre > sac[0]["floor_usd"]:
        assert bias["share_of_gap_pct"] + residual["share_of_gap_pct"] == pytest.approx(100.0)
    assert "Gap decomposition, sb1-summer" in (tmp_path / "board" / "leaderboard.md").read_text()
    # The published directory holds the merged records and reports again on its own, to the same board.
    assert len(list((tmp_path / "board" / "records").glob("*.json"))) == 6
    report(tmp_path / "board", tmp_path / "again")
    again = json.loads((tmp_path / "again" / "leaderboard.json").read_text())
    assert again["rejected"] == [] and {**again, "rejected": board["rejected"]} == board


def test_methods_pick_runs_and_a_run_another_runner_claims_is_left_to_it(tiny_datasets, tmp_path):
    spec, out = write(tmp_path, TINY_SPEC), tmp_path / "results"
    with pytest.raises(StudySpecError, match=r"no method \['nope'\] in this spec; its methods are \['sac', 'bc'\]"):
        run_study(spec, out, methods=["sac", "nope"], progress=False)
    assert not out.exists(), "a refused command writes nothing"
    with pytest.raises(
        StudySpecError, match=r"no scenario \['sb1-nope'\] in this spec; its scenarios are \['sb1-summer'\]"
    ):
        run_study(spec, out, scenarios=["sb1-nope"], progress=False)
    assert not out.exists()
    bc = [r.run_id for r in read_spec(spec).runs() if r.method == "bc"]
    with claim(out / "runs" / f"{bc[0]}.claim") as mine:  # as if another runner trained it now
        assert mine
        result = run_study(spec, out, workers=2, methods=["bc"], progress=False)
    assert result == {"runs": 2, "skipped": 0, "done": 1, "busy": [bc[0]], "finished_elsewhere": [], "failed": {}}
    assert {p.stem for p in (out / "records").glob("*.json")} == {bc[1]}, "only bc ran, and not the claimed run"
    assert not (out / "runs" / bc[0]).exists()
    assert run_study(spec, out, workers=1, methods=["bc"], progress=False)["done"] == 1  # its claim is free now
    assert main(["study", "run", str(spec), "--out", str(out), "--methods", "bc", "--quiet"]) == 0
    assert main(["study", "run", str(spec), "--out", str(out), "--methods", "bc", "--scenarios", "sb1-summer"]) == 0


def test_report_refuses_a_directory_that_is_not_a_study(tmp_path):
    with pytest.raises(ValueError, match="not a study results directory"):
        report(tmp_path, tmp_path / "out")
    with pytest.raises(SystemExit) as e:
        main(["study", "report", str(tmp_path), "--out", str(tmp_path / "o")])
    assert e.value.code == 2


def test_ray_backend(tiny_datasets, tmp_path):
    pytest.importorskip("ray", reason="Ray is not installed (pip install 'sbdata[ray]')")
    spec = write(tmp_path, TINY_SPEC.replace("seeds = [0, 1]", "seeds = [0]"))
    result = run_study(spec, tmp_path / "ray", workers=2, backend="ray", progress=False)
    assert result["done"] == 3 and not result["failed"]


HIDE_OUT = """import os, sys


def hide_out():
    \"\"\"Every file operation on the driver's --out fails in this Ray worker, as on a node without it.\"\"\"
    hidden = os.path.abspath(os.environ["SBDATA_TEST_HIDDEN"])

    def audit(event, args):
        if event == "open" or event.startswith(("os.", "shutil.")):
            for arg in args[:2]:
                if isinstance(arg, (str, bytes, os.PathLike)):
                    path = os.path.abspath(os.fsdecode(arg))
                    if path == hidden or path.startswith(hidden + os.sep):
                        raise PermissionError(f"{event} {path}: --out is on the driver's machine only")

    sys.addaudithook(audit)
"""


def test_ray_tasks_that_cannot_see_out_leave_every_record_and_policy_there(tiny_datasets, tmp_path, monkeypatch):
    """On a cluster without a shared folder: the Ray tasks run in another working directory, any file operation
    on --out fails in them, and they find no datasets installed (their node generates its own). Every record and
    policy still lands under --out, and a study stopped after a run's first checkpoint resumes from what --out
    holds, under a new driver: the run goes on from that checkpoint, not from its start."""
    import shutil
    import tempfile

    ray = pytest.importorskip("ray", reason="Ray is not installed (pip install 'sbdata[ray]')")
    from sbdata.study import ray_backend

    def touch(path: str) -> str:  # defined here, so Ray sends it by value (no worker can import the tests)
        """A Ray task's attempt to write under the driver's --out, and its working directory."""
        import os

        try:
            open(os.path.join(path, "probe"), "w").close()
        except PermissionError as exc:
            return f"refused in {os.getcwd()}: {exc}"
        return f"written in {os.getcwd()}"

    text = TINY_SPEC.replace("seeds = [0, 1]", "seeds = [0]").replace("iterations = 2", "iterations = 12")
    text = text.replace("eval_every = 1", "eval_every = 6").replace('["schedule:288", "empty"]', '"schedule:288"')
    spec = write(tmp_path, text)  # a SAC run with checkpoints at iterations 10 and 12, and a BC run
    out, code, node_root = tmp_path / "driver" / "results", tmp_path / "worker-code", tmp_path / "worker-minari"
    code.mkdir()
    (code / "sbdata_hidden_out.py").write_text(HIDE_OUT)
    out.mkdir(parents=True)
    session = tempfile.mkdtemp(prefix="sbray-", dir="/tmp" if Path("/tmp").is_dir() else None)  # short socket paths
    ray.init(
        num_cpus=2,
        include_dashboard=False,
        _node_ip_address="127.0.0.1",  # the cluster on the loopback only
        _temp_dir=session,
        runtime_env={
            "working_dir": str(code),  # the tasks' working directory: a copy of it in the Ray session
            "worker_process_setup_hook": "sbdata_hidden_out.hide_out",
            "env_vars": {"SBDATA_TEST_HIDDEN": str(out), "MINARI_DATASETS_PATH": str(node_root)},
        },
    )
    try:
        sac = next(r.run_id for r in read_spec(spec).runs() if r.algorithm == "sac")
        write_files = ray_backend.write_files

        def stop_after_a_checkpoint(run_dir, files):  # the driver stopped once it holds a mid-run checkpoint
            write_files(run_dir, files)
            if "checkpoint/complete" in files:
                raise KeyboardInterrupt

        monkeypatch.setattr(ray_backend, "write_files", stop_after_a_checkpoint)
        with pytest.raises(KeyboardInterrupt, match="rerun the same command to resume"):
            run_study(spec, out, workers=2, backend="ray", progress=False)
        monkeypatch.undo()
        assert (out / "runs" / sac / "checkpoint" / "complete").read_text() == "10\n"
        assert not (out / "records" / f"{sac}.json").exists()
        kept = (out / "runs" / sac / "metrics.jsonl").read_text().splitlines()
        assert [json.loads(line)["iteration"] for line in kept] == list(range(11))

        result = run_study(spec, out, workers=2, backend="ray", progress=False)  # a new driver, the same --out
        assert result["done"] == 2 - result["skipped"] and not result["failed"] and not result["busy"]
        probe = ray.get(ray.remote(touch).remote(str(out)))  # the tasks' view of --out, in a task like theirs
        assert probe.startswith("refused in ") and str(tmp_path) not in probe.split(":")[0], probe
    finally:
        ray.shutdown()
        shutil.rmtree(session, ignore_errors=True)
    runs = read_spec(spec).runs()
    assert {p.stem for p in (out / "records").glob("*.json")} == {r.run_id for r in runs}
    for run in runs:
        folder = out / "runs" / run.run_id
        assert {"config.json", "reference.json", "metrics.jsonl", "summary.json", "final.d3"} <= {
            p.name for p in folder.iterdir()
        }
        assert not (folder / "checkpoint").exists(), "a finished run keeps no checkpoint"
        record = json.loads((out / "records" / f"{run.run_id}.json").read_text())
        assert record["status"] == "ok" and record["summary"] == json.loads((folder / "summary.json").read_text())
    lines = (out / "runs" / sac / "metrics.jsonl").read_text().splitlines()
    assert lines[:11] == kept, "the resumed run kept the iterations it had, to the bit"
    assert [json.loads(line)["iteration"] for line in lines] == list(range(13))
    assert not (out / "probe").exists()
    made = {p.parent.parent.relative_to(node_root).as_posix() for p in node_root.rglob("data/metadata.json")}
    assert made == {"sbdata/sb1-summer/schedule-v1", "sbdata/sb1-summer/min-action-v1"}, "the node made its own"


def test_run_payloads_round_trip_and_a_checkpoint_is_swapped_in_whole(tmp_path):
    from sbdata.study.transfer import PayloadError, pack, remove_checkpoints, resume_files, unpack, write_files

    task = tmp_path / "task"
    files = {
        "config.json": b"{}",
        "metrics.jsonl": b'{"iteration": 0}\n',
        "checkpoint/model.pt": b"new",
        "checkpoint/complete": b"10\n",
        "checkpoint.old/model.pt": b"half swapped",
    }
    unpack(files, task)
    (task / ".metrics.jsonl.1234.tmp").write_bytes(b"an atomic write's leftover")
    (task / "final.d3").write_bytes(b"policy")
    assert pack(task) == {**files, "final.d3": b"policy"}
    assert pack(task, checkpoints=False) == {
        "config.json": b"{}",
        "metrics.jsonl": b'{"iteration": 0}\n',
        "final.d3": b"policy",
    }
    assert set(resume_files(task)) == {"config.json", "metrics.jsonl", "checkpoint/model.pt", "checkpoint/complete"}
    assert pack(tmp_path / "absent") == {}

    driver = tmp_path / "driver"
    unpack({"checkpoint/model.pt": b"old", "checkpoint/complete": b"5\n", "checkpoint/stale.bin": b"x"}, driver)
    write_files(driver, resume_files(task))
    assert pack(driver) == {k: v for k, v in files.items() if not k.startswith("checkpoint.old")}, "swapped in whole"
    for bad in ("../escape.json", "/etc/passwd", "a\\b"):
        with pytest.raises(PayloadError, match=re.escape(f"names {bad!r}: not a path inside its run directory")):
            write_files(driver, {bad: b""})
    with pytest.raises(PayloadError, match="holds str for 'summary.json', not bytes"):
        write_files(driver, {"summary.json": "{}"})
    with pytest.raises(PayloadError, match="a checkpoint without its 'complete' marker"):
        write_files(driver, {"checkpoint/model.pt": b"torn"})
    assert (driver / "checkpoint" / "model.pt").read_bytes() == b"new", "a refused payload changes nothing"
    remove_checkpoints(driver)
    assert sorted(pack(driver)) == ["config.json", "metrics.jsonl"]


def test_the_ray_driver_writes_what_its_tasks_send_and_refuses_another_sbdata(tiny_datasets, tmp_path):
    """The driver's side of a task's stream, without a cluster: a checkpoint is written under --out, a finished
    run's files and record replace it, and a result from a node with another sbdata is a failed run."""
    from types import SimpleNamespace

    import sbdata
    from sbdata.study.ray_backend import _receive

    fake_ray = SimpleNamespace(get=lambda item: item, exceptions=SimpleNamespace(RayError=RuntimeError))
    run = next(r for r in read_spec(write(tmp_path, TINY_SPEC)).runs() if r.algorithm == "sac")
    out, folder = tmp_path / "out", tmp_path / "out" / "runs" / run.run_id
    (out / "records").mkdir(parents=True)
    checkpoint = {"metrics.jsonl": b"{}\n", "checkpoint/model.pt": b"m", "checkpoint/complete": b"1\n"}
    assert _receive(fake_ray, iter([{"checkpoint": checkpoint}]), run, out) is None
    assert (folder / "checkpoint" / "complete").read_bytes() == b"1\n"
    record = {"run": run.to_dict(), "status": "ok", "sbdata_version": "0.0.0"}
    other = _receive(fake_ray, iter([{"result": record, "files": {"final.d3": b"p"}}]), run, out)
    assert other["status"] == "failed" and other["error"] == (
        f"the run did not finish: its Ray task ran sbdata 0.0.0, the driver {sbdata.__version__}: install the "
        "driver's sbdata on every node"
    )
    assert not (folder / "final.d3").exists() and not list((out / "records").iterdir())
    record["sbdata_version"] = sbdata.__version__
    assert _receive(fake_ray, iter([{"result": record, "files": {"final.d3": b"p"}}]), run, out) == record
    assert json.loads((out / "records" / f"{run.run_id}.json").read_text()) == record
    assert sorted(p.name for p in folder.iterdir()) == ["final.d3", "metrics.jsonl"], "no checkpoint kept"
    assert (
        _receive(fake_ray, iter([]), run, out)["error"] == "the run did not finish: its Ray task ended without a result"
    )


def _record(method: str, mix: str, seed: int, cost: float, converged: bool = True, **params) -> dict:
    day = {
        "total_cost_usd": cost,
        "electricity_cost_usd": cost - 1.0,
        "gas_cost_usd": 1.0,
        "co2_kg": 10.0,
        "comfort_violation_pct": 0.0,
        "gap_to_floor_usd": cost - 100.0,
        "gap_to_floor_pct": cost - 100.0,
        "normalised_score": None,
    }
    return {
        "run": {
            "run_id": f"{method}-{seed}",
            "method": method,
            "algorithm": "sac",
            "scenario": "sb1-winter",
            "seed": seed,
            "params": {"buffer": mix, **params},
            "env": {},
            "budget": {"iterations": 600},
        },
        "status": "ok",
        "effective_gamma": 0.891,
        "summary": {
            "converged": {"last_k": 5, **day},
            "convergence": {"converged": converged, "criterion": "test"},
            "best": day,
            "last": day,
            "floor_usd": 100.0,
            "schedule_usd": 110.0,
            "random_usd": 130.0,
        },
        "curve": [
            {"iteration": 5 * i, "total_cost_usd": cost + 10 - i, "temperature": 0.5 / (i + 1)} for i in range(4)
        ],
        "datasets": {},
        "sbdata_version": "test",
    }


def test_buffer_bias_statistics_and_figures(tmp_path):
    import numpy as np
    from scipy import stats

    from sbdata.study.figures import figures
    from sbdata.study.leaderboard import merge
    from sbdata.study.statistics import buffer_bias

    empty = [105.0, 106.0, 104.5, 105.5, 106.5]
    filled = [107.0, 108.0, 107.5, 106.5, 108.5]
    records = [_record("sac-empty", "empty", s, c) for s, c in enumerate(empty)]
    records += [_record("sac-1440", "schedule:1440", s, c, converged=s < 3) for s, c in enumerate(filled)]
    entries = merge(records)
    rows = buffer_bias(entries, records)["sb1-winter"]
    assert len(rows) == 1
    r = rows[0]
    assert r["difference_usd"] == pytest.approx(np.mean(filled) - np.mean(empty))
    assert r["p_value"] == pytest.approx(stats.ttest_ind(filled, empty, equal_var=False).pvalue)
    assert r["ci95_usd"][0] < r["difference_usd"] < r["ci95_usd"][1] and r["ci95_usd"][0] > 0  # a real bias here
    assert 0 < r["min_detectable_usd"] < r["difference_usd"] and r["converged"] == [3, 5]
    paths = figures(entries, records, {}, tmp_path)
    assert {p.name for p in paths} >= {"sb1-winter-demonstrations.png", "sb1-winter-learning-curves.png"}


def test_buffer_bias_bounds_permutation_p_and_equal_training():
    import numpy as np
    from scipy import stats

    from sbdata.study.leaderboard import merge
    from sbdata.study.statistics import buffer_bias

    empty = [105.0, 106.0, 104.5, 105.5, 106.5]
    filled = [107.0, 108.0, 107.5, 106.5, 108.5]
    large = [105.0, 104.0, 106.0, 105.5, 104.5]
    records = [_record("sac-empty", "empty", s, c) for s, c in enumerate(empty)]
    records += [_record("sac-1440", "schedule:1440", s, c) for s, c in enumerate(filled)]
    records += [_record("sac-14400", "schedule:14400", s, c) for s, c in enumerate(large)]
    # one empty-buffer run stopped early: its curve ends at iteration 10, the others' at 15
    records[0]["curve"] = [{"iteration": 5 * i, "total_cost_usd": 200.0 + i, "temperature": 0.1} for i in range(3)]
    rows = {r["mix"]: r for r in buffer_bias(merge(records), records)["sb1-winter"]}
    r = rows["schedule:1440"]
    exact = stats.permutation_test(
        (filled, empty), lambda x, y: abs(np.mean(x) - np.mean(y)), permutation_type="independent",
        alternative="greater", n_resamples=np.inf,
    ).pvalue  # fmt: skip
    assert r["permutation_p"] == pytest.approx(exact)
    se = (r["ci95_usd"][1] - r["difference_usd"]) / stats.t.ppf(0.975, r["welch_df"])
    assert r["upper95_usd"] == pytest.approx(r["difference_usd"] + stats.t.ppf(0.95, r["welch_df"]) * se)
    assert r["comparisons"] == 2 and r["upper95_bonferroni_usd"] == pytest.approx(
        r["difference_usd"] + stats.t.ppf(1 - 0.05 / 2, r["welch_df"]) * se
    )
    # the detectable difference has power 0.8 under the noncentral t, a little above the t + t shortcut
    crit, nc = stats.t.ppf(0.975, r["welch_df"]), r["min_detectable_usd"] / se
    power = stats.nct.sf(crit, r["welch_df"], nc) + stats.nct.cdf(-crit, r["welch_df"], nc)
    assert power == pytest.approx(0.8, abs=1e-6)
    assert 1.0 < r["min_detectable_usd"] / ((crit + stats.t.ppf(0.8, r["welch_df"])) * se) < 1.05
    # at the iteration every run reached (10): each run's mean over its evaluations up to it
    at = r["at_common_iteration"]
    up_to_10 = lambda c: np.mean([c + 10 - i for i in range(3)])  # noqa: E731 (the curves of `_record`)
    want = np.mean([up_to_10(c) for c in filled]) - np.mean([201.0] + [up_to_10(c) for c in empty[1:]])
    assert at["iteration"] == 10 and at["difference_usd"] == pytest.approx(want)
    # two empty-buffer entries at the same budget and env: no single baseline, said so
    twin = [_record("sac-empty-twin", "empty", s, c) for s, c in enumerate(empty)]
    with pytest.raises(ValueError, match="2 empty-buffer SAC entries .* no single baseline"):
        buffer_bias(merge(records + twin), records + twin)


def test_ablations_are_compared_with_their_own_empty_buffer_and_leave_the_buffer_bias_alone():
    """A fixed-temperature buffer against the fixed-temperature empty one, kept demonstrations against plain
    SAC's empty buffer (an empty buffer keeps nothing); neither changes the buffer-bias rows or their m."""
    import numpy as np

    from sbdata.study.leaderboard import merge
    from sbdata.study.statistics import ablation_bias, buffer_bias
    from sbdata.study.tables import markdown

    empty, filled = [105.0, 106.0, 104.5], [107.0, 108.0, 107.5]
    fixed_empty, fixed_filled, kept = [101.0, 102.0, 101.5], [111.0, 112.0, 110.0], [115.0, 116.0, 114.0]
    plain = [_record("sac", "empty", s, c) for s, c in enumerate(empty)]
    plain += [_record("sac-1440", "schedule:1440", s, c) for s, c in enumerate(filled)]
    records = plain + [_record("fixed", "empty", s, c, fixed_temperature=0.05) for s, c in enumerate(fixed_empty)]
    records += [_record("fixed", "schedule:14400", s, c, fixed_temperature=0.05) for s, c in enumerate(fixed_filled)]
    records += [_record("kept", "schedule:1440", s, c, keep_demonstrations=True) for s, c in enumerate(kept)]
    records += [_record("kept-random", "random:1440", s, 120.0 + s, keep_demonstrations=True) for s in range(3)]
    entries = merge(records)
    assert buffer_bias(entries, records) == buffer_bias(merge(plain), plain)
    rows = {r["prefilled"]: r for r in ablation_bias(entries, records)["sb1-winter"]}
    assert set(rows) == {"fixed", "kept"}  # a random buffer is no demonstration
    assert rows["fixed"]["empty"] == "fixed" and rows["kept"]["empty"] == "sac"
    assert rows["fixed"]["difference_usd"] == pytest.approx(np.mean(fixed_filled) - np.mean(fixed_empty))
    assert rows["kept"]["difference_usd"] == pytest.approx(np.mean(kept) - np.mean(empty))
    assert all(r["comparisons"] == 2 and r["ci95_usd"][0] > 0 for r in rows.values())
    text = markdown(entries, {}, buffer_bias(entries, records), ablation_bias(entries, records))
    assert "Ablations, sb1-winter" in text and "| kept schedule:1440 | sac | 600 it | 3 / 3 |" in text


def test_a_sampled_permutation_p_is_never_zero_and_is_seeded():
    import numpy as np

    from sbdata.study.statistics import PERMUTATIONS_MAX, _permutation_p

    a, b = np.arange(11.0) + 100.0, np.arange(11.0)  # C(22, 11) = 705,432 splits: sampled
    p = _permutation_p(a, b)
    assert p == pytest.approx(1.0 / (PERMUTATIONS_MAX + 1)) and p == _permutation_p(a, b)


def test_curves_of_a_dozen_entries_stay_apart():
    """Figures colour a curve by its method and dash it by its buffer or dataset: twelve offline entries
    (four methods on three datasets) get twelve distinct styles, where matplotlib's cycle repeats at ten."""
    datasets = ("floor:1.0", "schedule:1.0", "schedule:0.5,random:0.5")
    entries = [{"method": m, "mix": d} for m in ("bc", "cql", "iql", "td3bc") for d in datasets]
    styles = _line_styles(entries)
    assert len({(s["color"], s["linestyle"]) for s in styles}) == 12
    assert {s["color"] for s, e in zip(styles, entries, strict=True) if e["method"] == "cql"} == {"C1"}
    assert len({s["linestyle"] for s, e in zip(styles, entries, strict=True) if e["method"] == "bc"}) == 3


def test_a_claimed_run_the_other_runner_finished_is_not_called_busy(tiny_datasets, tmp_path, monkeypatch, capsys):
    """Two runners share a directory: a run this one found claimed, and whose record the other runner has
    written by the time this one ends, is reported as finished elsewhere, not as left to a claim."""
    from sbdata.study import runner

    spec, out = write(tmp_path, TINY_SPEC), tmp_path / "results"
    bc = [r.run_id for r in read_spec(spec).runs() if r.method == "bc"]
    execute = runner._execute

    def other_runner_finishes(todo, out_dir, *args):
        for run, result in execute(todo, out_dir, *args):
            if result["status"] == "busy":
                (out_dir / "records" / f"{run.run_id}.json").write_text("{}\n")  # its record lands meanwhile
            yield run, result

    monkeypatch.setattr(runner, "_execute", other_runner_finishes)
    with claim(out / "runs" / f"{bc[0]}.claim"):
        assert main(["study", "run", str(spec), "--out", str(out), "--methods", "bc", "--workers", "1", "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert '"finished_elsewhere": [\n    "' + bc[0] in printed and '"busy": []' in printed
    assert f"finished by another runner sharing {out}: {bc[0]}" in printed and "left to the runner" not in printed


MAIN_JOB_RECIPE = """id = "sbdata/{scenario}/{policy}-v1"
scenario = "{scenario}"
policy = "{policy}"
episodes = 2
seed = 1000
description = "two episodes of the main job's dataset, for its smoke test"
"""


def test_the_readme_main_job_runs_end_to_end_at_tiny_budgets(real_catalogue, tmp_path, monkeypatch, capsys):
    """The README's main job, its spec as the README names it, through `sbdata study run ... --report`: the same
    scenario, methods, datasets (two episodes each, at full size, in a private catalogue) and seeds, at tiny
    budgets; the report has a row for each of its entries beside the floor, schedule and random."""
    import re
    import shlex

    readme = (EVAL.parent / "README.md").read_text()
    command = re.search(r"```bash\n(python3 -m venv .*sbdata study run .*)\n```", readme).group(1)
    argv = shlex.split(command.split("&& sbdata ", 1)[1])
    assert argv[:2] == ["study", "run"]
    text = (EVAL.parent / argv[2]).read_text()
    spec = read_spec(EVAL.parent / argv[2])
    catalogue, root = tmp_path / "catalogue", tmp_path / "minari"
    monkeypatch.setenv("SBDATA_CATALOGUE", str(catalogue))
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    for scenario in spec.scenarios:
        for policy in ("floor", "schedule"):
            (catalogue / scenario).mkdir(parents=True, exist_ok=True)
            (catalogue / scenario / f"{policy}-v1.toml").write_text(
                MAIN_JOB_RECIPE.format(scenario=scenario, policy=policy)
            )
    tiny = re.sub(r"offline_updates = \d+", "offline_updates = 2", text)
    tiny = re.sub(r"offline_eval_every = \d+", "offline_eval_every = 1\nbatch_size = 16", tiny)
    tiny = re.sub(r"total = \d+", "total = 576", tiny)
    assert tiny.count("total = 576") == len(spec.methods) and "offline_updates = 2" in tiny
    small = read_spec(write(tmp_path, tiny))
    assert [(r.method, r.scenario, r.seed, r.params["dataset"]) for r in small.runs()] == [
        (r.method, r.scenario, r.seed, r.params["dataset"]) for r in spec.runs()
    ]
    out, board = tmp_path / "out", tmp_path / "report"
    assert (
        main(["study", "run", str(tmp_path / "spec.toml"), "--out", str(out), "--report", str(board), "--quiet"]) == 0
    )
    printed = capsys.readouterr().out
    entries = json.loads((board / "leaderboard.json").read_text())["entries"]
    trained = [e for e in entries if e.get("params")]
    assert {(e["method"], e["params"]["dataset"]) for e in trained} == {
        (r.method, r.params["dataset"]) for r in spec.runs()
    }
    assert all(e["seeds"] == sorted(spec.seeds) for e in trained)
    assert {e["method"] for e in entries if not e.get("params")} == {"floor (floor)", "schedule", "random"}
    for e in trained:
        assert f"| {e['method']} | {e['params']['dataset']} |" in printed


def test_a_run_in_a_box_of_its_own_is_measured_against_its_box_and_its_floor():
    """eval/residual's runs widen the action box: their entries and reference rows name the box; re-scored
    against the box's own searched floor (shipped after they ran), SAC stands above it. A record of a box with
    no stored floor has min-action there as its reference, which SAC beats, so it is not called a floor."""
    from sbdata.study.leaderboard import OWN_BOX_REFERENCE, box_label, load_records, merge

    assert box_label({"water_bounds_k": [310.0, 365.0], "air_bounds_k": [280.0, 300.0]}) == (
        ", water 310–365 K, air 280–300 K"
    )
    assert box_label({"buffer": "empty"}) == ""
    records, _ = load_records(EVAL / "residual")
    entries = merge(records)
    box = "zone fidelity, operational reset, water 310–365 K, air 280–300 K"
    assert {e["measured_on"] for e in entries} == {box}
    floor = next(e for e in entries if e["method"] == "floor (floor)")
    sac = next(e for e in entries if e["method"] == "sac-widened-bounds")
    assert floor["deterministic_cost_usd"] < sac["total_cost_usd"]["mean"] and sac["gap_to_floor_pct"]["mean"] > 0
    assert all(r["rereferenced"][0]["floor_policy"] == "min-action" for r in records)
    unsearched = [{**r, "summary": {**r["summary"], "floor_policy": "min-action"}} for r in records]
    names = {e["method"] for e in merge(unsearched)}
    assert OWN_BOX_REFERENCE in names and not any(n.startswith("floor") for n in names)


def test_rereference_rescores_records_against_todays_references_and_refuses_another_building(tiny_datasets, tmp_path):
    """A record scored against other references (as a run that started before a floor was stored) is scored
    again against today's: its gaps and scores come back to what a run started today records, its costs are
    untouched, and what it was measured against is kept. A record of another environment is refused before
    anything is written; a dry run writes nothing."""
    from sbdata.study.rereference import rereference

    spec = write(tmp_path, TINY_SPEC.replace('buffer = ["schedule:288", "empty"]', 'buffer = ["empty"]')
                 .replace("seeds = [0, 1]", "seeds = [0]").split("[[methods]]\nname = \"bc\"")[0])  # fmt: skip
    out = tmp_path / "results"
    assert run_study(spec, out, workers=1, progress=False)["done"] == 1
    path = next((out / "records").glob("*.json"))
    good = json.loads(path.read_text())
    run_dir = out / "runs" / good["run"]["run_id"]
    good_metrics = (run_dir / "metrics.jsonl").read_text()
    s = good["summary"]
    old_floor = s["floor_usd"] - 10.0  # as if the floor had been $10 cheaper when the run started
    stale = {**s, "floor_usd": old_floor}
    for key in ("best", "last", "converged"):
        cost = s[key]["total_cost_usd"]
        stale[key] = {**s[key], "gap_to_floor_usd": cost - old_floor, "gap_to_floor_pct": 100 * (cost / old_floor - 1)}
    path.write_text(json.dumps({**good, "summary": stale}))
    assert rereference(out, dry_run=True, progress=False)[0]["floor_usd_was"] == old_floor
    assert json.loads(path.read_text())["summary"] == stale, "a dry run writes nothing"

    changes = rereference(out, progress=False)
    assert [c["run_id"] for c in changes] == [good["run"]["run_id"]]
    fixed = json.loads(path.read_text())
    for key in ("best", "last", "converged"):
        for field in ("total_cost_usd", "gap_to_floor_usd", "gap_to_floor_pct", "normalised_score"):
            want = s[key][field]
            assert fixed["summary"][key][field] == (None if want is None else pytest.approx(want, rel=1e-12)), field
    assert fixed["summary"]["floor_usd"] == s["floor_usd"]
    assert fixed["rereferenced"][0]["floor_usd"] == old_floor and fixed["rereferenced"][0]["floor_policy"]
    assert [
        json.loads(x)["eval"]["gap_to_floor_usd"]
        for x in (run_dir / "metrics.jsonl").read_text().splitlines()
        if "eval" in json.loads(x)
    ] == pytest.approx(  # fmt: skip
        [json.loads(x)["eval"]["gap_to_floor_usd"] for x in good_metrics.splitlines() if "eval" in json.loads(x)]
    )
    assert rereference(out, progress=False) == [], "today's references: nothing to do"
    report(out, tmp_path / "board")  # the re-scored record is still a valid one

    path.write_text(json.dumps({**fixed, "environment": "0" * 12, "summary": stale}))
    with pytest.raises(ValueError, match="re-scoring them would mix two buildings"):
        rereference(out, progress=False)
    assert json.loads(path.read_text())["summary"] == stale
