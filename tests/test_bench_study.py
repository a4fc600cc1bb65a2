"""The bench's one study protocol (:mod:`bench.study`): one parser, one writer,
one environment block, resume; and the committed results still read."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from bench import study as bs

ROOT = Path(__file__).resolve().parents[1]
#: the standalone scripts that are studies now (python -m bench.<module>)
STUDIES = ("cpu_reference_bench", "majorant_lookups", "model_energy", "flip_seam",
           "diagnose_kniss", "rival_bench", "gpu_slicer_bench", "gpu_pathtrace_bench", "orbit",
           "torch_baseline", "heldout", "dense_tracking", "photon_grid_temporal", "orders",
           "scale", "plan_times", "pilot_spread", "main_sampler")
#: flags a study's case list needs on a machine without CUDA
LIST_FLAGS = {"gpu_slicer_bench": ["--small"], "gpu_pathtrace_bench": ["--small"],
              "torch_baseline": ["--small"]}
ENVIRONMENT_KEYS = {"command", "date", "host", "cpu", "git_commit", "versions", "devices"}


class Squares(bs.Study):
    """A toy study: case ``n`` gives one row, ``n * n`` times ``--scale``; the
    case named ``bad`` raises."""

    name = "squares"
    summary = "squares of small numbers"

    def __init__(self, keys=("1", "2", "3")):
        self.keys, self.calls = keys, []

    def add_arguments(self, p):
        p.add_argument("--scale", type=int, default=1)

    def cases(self, args):
        return [bs.Case(k, {"n": k}) for k in self.keys]

    def run(self, case, args):
        self.calls.append(case.key)
        if case.key == "bad":
            raise ValueError("bad case: no square")
        return [{"square": int(case.key) ** 2 * args.scale}]

    def report(self, rows, args):
        return {"total": sum(r["square"] for r in rows)}


def _record(out: Path) -> dict:
    return json.loads((out / "squares.json").read_text())


def test_a_study_writes_rows_with_the_environment_block(tmp_path):
    s = Squares()
    assert bs.main(s, ["--out", str(tmp_path), "--scale", "2"]) == 0
    doc = _record(tmp_path)
    assert ENVIRONMENT_KEYS <= set(doc["meta"]["environment"])
    assert doc["meta"]["study"] == "squares" and doc["meta"]["report"] == {"total": 28}
    assert sorted(r["square"] for r in doc["rows"]) == [2, 8, 18]
    assert all(r["status"] == "ok" and r["case_s"] >= 0 for r in doc["rows"])
    assert (tmp_path / "squares.csv").read_text().startswith("status,")


def test_resume_skips_done_cases_and_reruns_on_other_settings(tmp_path):
    s = Squares()
    bs.main(s, ["--out", str(tmp_path)])
    bs.main(s, ["--out", str(tmp_path)])
    assert s.calls == ["1", "2", "3"]                       # the second run found them all
    bs.main(s, ["--out", str(tmp_path), "--scale", "3"])     # other settings: all again
    assert s.calls[3:] == ["1", "2", "3"]
    assert sorted(r["square"] for r in _record(tmp_path)["rows"]) == [3, 12, 27]
    bs.main(s, ["--out", str(tmp_path), "--scale", "3", "--no-resume", "--only", "2"])
    assert s.calls[6:] == ["2"]
    # ... keeping the other cases' rows (it once dropped them)
    assert sorted(r["square"] for r in _record(tmp_path)["rows"]) == [3, 12, 27]
    bs.main(s, ["--out", str(tmp_path), "--scale", "3", "--no-resume"])
    assert s.calls[7:] == ["1", "2", "3"]


def test_a_failing_case_is_a_row_and_the_others_go_on(tmp_path, capsys):
    s = Squares(("1", "bad", "3"))
    assert bs.main(s, ["--out", str(tmp_path)]) == 1
    rows = {r["case"]: r for r in _record(tmp_path)["rows"]}
    assert rows["bad"]["status"] == "failed" and "no square" in rows["bad"]["reason"]
    assert rows["3"]["square"] == 9
    assert "bad: failed: ValueError" in capsys.readouterr().err
    bs.main(s, ["--out", str(tmp_path)])                     # only the failure is retried
    assert s.calls[3:] == ["bad"]


def test_an_unknown_case_is_one_line(tmp_path, capsys):
    assert bs.main(Squares(), ["--out", str(tmp_path), "--only", "7"]) == 2
    assert "--only: no case 7 in squares" in capsys.readouterr().err


@pytest.mark.parametrize("module", STUDIES)
def test_the_scripts_are_studies_of_the_harness(module, capsys):
    """Each ``python -m bench.<module>`` is :func:`bench.study.main` on its STUDY:
    the harness's parser (its flags beside the study's) and its case list."""
    mod = __import__(f"bench.{module}", fromlist=["STUDY"])
    study = mod.STUDY
    assert isinstance(study, bs.Study) and study.name
    parser = bs.build_parser(study)
    flags = {a.dest for a in parser._actions}
    assert {"out", "no_resume", "only", "list"} <= flags
    assert bs.main(study, ["--list"] + LIST_FLAGS.get(module, [])) == 0
    keys = capsys.readouterr().out.split()
    assert keys and len(keys) == len(set(keys))


def test_no_study_writes_json_itself():
    """One writer: the studies hand rows to the harness (bench/store.py writes)."""
    for module in STUDIES:
        text = (ROOT / "bench" / f"{module}.py").read_text()
        assert "write_text_atomic" not in text and "json.dump(" not in text, module


@pytest.mark.parametrize("path", sorted(
    str(p.relative_to(ROOT)) for p in (ROOT / "bench" / "results").rglob("*.json")
    if not {"calibration", "planner", "planner_pilots", "planner_check", "planner_nocheck"}
    & set(p.parts)  # the fits' and the planner evaluation's own records
    and p.name != "check.json"))        # bench.recommend --check's record: checks, not rows
def test_committed_results_still_read(path):
    """Files written before the harness: an environment block (however it was
    kept) and their rows."""
    doc = bs.load_results(ROOT / path)
    assert doc["rows"], path
    assert "command" in doc["environment"] or "git_commit" in doc["environment"], path
