"""A bench stopped mid-run resumes to the uninterrupted result, and two benches
on one output folder do not corrupt it (issue 11). Real processes:
``python -m bench.cli bench`` on a tiny matrix (the sphere at 8x8, 8^3 voxels,
three slicers x four slice counts on NumPy, the two references at 4 spp; the
run left alone to compare with is the same command in this process).

Expectation: the same rows (keys, statuses, scores; everything but timings,
timestamps and the commit) and bit-identical images as one run left alone,
whether the first run was stopped by SIGINT or SIGTERM (a clean stop: exit
128 + signal, one line saying how to resume, the store written) or killed by
SIGKILL (no clean-up at all: the journal carries it). A second bench on a
busy folder is refused with one line (exit 75) and leaves it intact.
"""
from __future__ import annotations

import dataclasses
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from bench import cli as bench_cli
from bench.locking import EXIT_BUSY, LOCK_NAME, BenchBusy, acquire, release

from .test_bench import _tiny_scene, fake_bench  # noqa: F401 (a fixture)

ROOT = Path(__file__).resolve().parents[1]
ARGS = ["bench", "sphere", "--methods", "single,shadowed,multiple", "--backends", "numpy",
        "--sweep", "slices=4,8,16,32", "--size", "8x8", "--volume-res", "8", "--spp", "4",
        "--repeat", "1", "--peers", "none", "--no-progress", "--no-plots",
        "--no-features-check"]
#: row fields that differ between two runs of the same matrix
VARYING = re.compile(r"time|wall|second|compile|cached|_s$|git_commit")
TIMEOUT = 120


def _start(out: Path, log: str) -> subprocess.Popen:
    """The bench in a child process that acts on SIGINT. A child inherits an
    ignored SIGINT (pytest-xdist's workers ignore it), and the bench rightly
    leaves an ignored signal ignored, so the parent handles it while it starts
    the child: an exec resets a handled signal to its default."""
    err = open(out.parent / f"{out.name}.{log}.err", "w")
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        return subprocess.Popen([sys.executable, "-m", "bench.cli", *ARGS, "--out", str(out)],
                                cwd=ROOT, stdout=subprocess.DEVNULL, stderr=err)
    finally:
        signal.signal(signal.SIGINT, old)


def _stderr(out: Path, log: str) -> list[str]:
    text = (out.parent / f"{out.name}.{log}.err").read_text()
    return [ln for ln in text.splitlines() if ln.strip() and "CUDA" not in ln]


def _run(out: Path, log: str) -> int:
    return _start(out, log).wait(TIMEOUT)


def _keys_on_disk(out: Path) -> set:
    """Row keys in results.json and the journal (a torn last line skipped)."""
    keys = set()
    try:
        keys |= {r["key"] for r in json.loads((out / "results.json").read_text())["rows"]}
    except (OSError, ValueError):
        pass
    try:
        lines = (out / "results.journal.jsonl").read_text().splitlines()
    except OSError:
        lines = []
    for line in lines:
        try:
            keys.add(json.loads(line)["key"])
        except ValueError:
            pass
    return keys


def _stop_after(p: subprocess.Popen, out: Path, n: int) -> int:
    """Wait for ``n`` rows on disk, then freeze the process (SIGSTOP) and
    return how many rows it had: the signal that follows lands mid-run."""
    t0 = time.monotonic()
    while len(_keys_on_disk(out)) < n:
        assert p.poll() is None, "the bench ended before it could be stopped"
        assert time.monotonic() - t0 < TIMEOUT
        time.sleep(0.002)
    p.send_signal(signal.SIGSTOP)
    return len(_keys_on_disk(out))


def _rows(out: Path) -> dict:
    return {r["key"]: r for r in json.loads((out / "results.json").read_text())["rows"]}


def assert_same_results(a: Path, b: Path) -> None:
    """Same rows with the same non-timing fields, bit-identical images, no
    journal or temporary file left, and the CSV in step with the JSON."""
    ra, rb = _rows(a), _rows(b)
    assert set(ra) == set(rb)
    for key, row in ra.items():
        fields = (set(row) | set(rb[key])) - {f for f in set(row) | set(rb[key])
                                               if VARYING.search(f)}
        diff = {f: (row.get(f), rb[key].get(f)) for f in fields if row.get(f) != rb[key].get(f)}
        assert not diff, (key, diff)
        if row.get("npy"):
            assert np.array_equal(np.load(a / row["npy"]), np.load(b / rb[key]["npy"])), key
    assert all(r["status"] == "ok" for r in rb.values())
    assert not (b / "results.journal.jsonl").exists()
    assert not [p for p in b.rglob("*") if p.name.endswith(".tmp")]
    assert (b / "results.csv").read_text().count("\n") == len(rb) + 1


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("bench") / "whole"
    assert bench_cli.main([*ARGS, "--out", str(out)]) == 0
    return out


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=lambda s: s.name)
def test_stopped_bench_resumes_to_the_uninterrupted_result(uninterrupted, tmp_path, sig):
    """SIGINT/SIGTERM after the first rows: exit 128 + signal with one line
    naming the signal, the rows kept and how to resume; results.json holds
    them (written on the way out); the rerun ends where a whole run ends."""
    out = tmp_path / "cut"
    p = _start(out, "cut")
    at_stop = _stop_after(p, out, 3)
    p.send_signal(sig)
    p.send_signal(signal.SIGCONT)
    assert p.wait(TIMEOUT) == 128 + sig
    last = _stderr(out, "cut")[-1]
    assert last.startswith(f"bench: stopped by {sig.name}; ") and "to resume" in last, last
    kept = _rows(out)
    assert at_stop <= len(kept) < len(_rows(uninterrupted))
    assert not (out / "results.journal.jsonl").exists()
    assert _run(out, "resume") == 0
    assert_same_results(uninterrupted, out)


def test_killed_bench_resumes_to_the_uninterrupted_result(uninterrupted, tmp_path):
    """SIGKILL (no handler runs, nothing is flushed on the way out): the
    journal and the atomic files carry the rows, the kernel drops the lock,
    and the rerun ends where a whole run ends."""
    out = tmp_path / "killed"
    p = _start(out, "killed")
    _stop_after(p, out, 4)
    p.kill()
    p.wait(TIMEOUT)
    assert 0 < len(_keys_on_disk(out)) < len(_rows(uninterrupted))
    assert _run(out, "resume") == 0
    assert_same_results(uninterrupted, out)


def test_second_bench_on_a_busy_folder_is_refused(uninterrupted, tmp_path):
    """While one bench holds the folder (frozen mid-run, so it surely does), a
    second is refused at once: exit 75, one line naming the folder and the
    holder's pid. The first then finishes intact."""
    out = tmp_path / "shared"
    first = _start(out, "first")
    _stop_after(first, out, 2)
    second = _run(out, "second")
    first.send_signal(signal.SIGCONT)
    assert second == EXIT_BUSY
    lines = _stderr(out, "second")
    assert len(lines) == 1 and lines[0].startswith(f"bench: {out} is in use by another bench "
                                                   f"(pid {first.pid} "), lines
    assert first.wait(TIMEOUT) == 0
    assert_same_results(uninterrupted, out)


def test_lock_is_per_process_and_counted(tmp_path):
    """In one process the folder lock nests (a resumed Bench, a second store);
    another process is refused while it is held and admitted once released,
    and a lock held by another process refuses this one."""
    probe = [sys.executable, "-c", "import sys\nfrom bench.locking import acquire, BenchBusy\n"
             "try:\n    acquire(sys.argv[1])\nexcept BenchBusy as e:\n    print(e)\n"
             "    sys.exit(75)", str(tmp_path)]
    acquire(tmp_path, "test")
    acquire(tmp_path)
    release(tmp_path)
    busy = subprocess.run(probe, cwd=ROOT, capture_output=True, text=True, timeout=TIMEOUT)
    assert busy.returncode == EXIT_BUSY and f"(pid {os.getpid()} " in busy.stdout, busy
    release(tmp_path)
    assert (tmp_path / LOCK_NAME).read_text() == ""
    assert subprocess.run(probe, cwd=ROOT, timeout=TIMEOUT).returncode == 0
    child = subprocess.Popen([sys.executable, "-c", "import sys, time\nfrom bench.locking "
                              "import acquire\nacquire(sys.argv[1])\nprint('held', flush=True)"
                              "\ntime.sleep(60)", str(tmp_path)],
                             cwd=ROOT, stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline().strip() == "held"
        with pytest.raises(BenchBusy, match=f"pid {child.pid} "):
            acquire(tmp_path)
    finally:
        child.kill()
        child.wait()


def test_reference_scored_when_a_stop_came_between_the_two(fake_bench, tmp_path,  # noqa: F811
                                                           monkeypatch):
    """Found by the SIGTERM test: stopped after the pathtrace reference was
    stored but before raymarch_single was scored against it, the resumed
    bench reloaded both and never scored raymarch_single (its pt_* columns
    stayed empty for good). Now the reload scores it: same pt_rel_l2 as a
    run left alone (deterministic fake renders)."""
    from bench.runner import Bench, BenchConfig

    cfg = BenchConfig(out=tmp_path / "whole", scenes=[_tiny_scene()], methods=("fake_fast",),
                      backends=("numpy",), sweep={"slices": (8,)}, repeat=1, ref_spp=4,
                      peers=(), progress=False, plots=False)
    Bench(cfg).run()
    whole = _rows(tmp_path / "whole")
    score = Bench._score_reference

    def stop_before_scoring(self, case):
        if self.scorer.has(case.name, "pathtrace"):
            raise KeyboardInterrupt
        return score(self, case)

    cut = dataclasses.replace(cfg, out=tmp_path / "cut")
    monkeypatch.setattr(Bench, "_score_reference", stop_before_scoring)
    with pytest.raises(KeyboardInterrupt):
        Bench(cut).run()
    key = next(k for k, r in whole.items() if r["method"] == "raymarch_single")
    assert _rows(tmp_path / "cut")[key].get("pt_rel_l2") is None
    monkeypatch.setattr(Bench, "_score_reference", score)
    Bench(cut).run()
    assert _rows(tmp_path / "cut")[key]["pt_rel_l2"] == whole[key]["pt_rel_l2"] is not None
