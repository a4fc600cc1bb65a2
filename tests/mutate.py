"""Mutation check of the ground truth's core functions: plant a bug, run the
tests that should catch it, list the bugs nobody caught.

Usage::

    python -m tests.mutate                 # every group
    python -m tests.mutate majorant phase  # some groups
    python -m tests.mutate --list          # the mutants, not run
    python -m tests.mutate --worktree      # mutate a copy of the working tree, not HEAD

Each mutant is one textual change to one file (``old`` must occur exactly
once; a mutant whose text is gone is reported *stale*, so the list follows
the code). Nothing in the checkout is touched: the tool copies ``git archive
HEAD`` (or the working tree with ``--worktree``) to a temporary folder, lays
the working tree's ``tests/`` over it (so new tests count before they are
committed), and for each mutant writes the changed file there, runs its
group's tests with ``pytest -x -q`` from that folder (the copy's packages come
first on ``sys.path``, ahead of the editable install), and restores the file.

A mutant is *killed* when a test's check fails on it (pytest exit status 1,
the first failure an assertion: :data:`CHECK_ERRORS`), *crashed* when the
first failure is the mutated code raising (it is caught, but by a crash, not
a check), *survives* when the tests pass (0), and is an *error* otherwise
(collection failed, timeout; a group whose baseline fails). Each group's tests run once unmutated first; a group whose baseline
fails is not mutated. Warp modules a mutant changes are compiled afresh
(Warp's kernel cache is keyed by source), so the first run of a Warp mutant is
slow on a CPU; later runs reuse the cache.

The exit status is 1 when any mutant survived. Survivor counts are in the
summary line of each group.
"""
from __future__ import annotations

import argparse
import io
import os
import shutil
import subprocess
import sys
import tarfile
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

#: where the NumPy majorant grid lives (the lead is moving it to cpu_reference)
MAJORANT_FILES = ("cpu_reference/majorant.py", "gpu_warp/majorant.py")


@dataclass(frozen=True)
class Mutant:
    name: str
    files: tuple          # candidate paths; the first holding every ``old`` once is mutated
    old: tuple            # texts replaced, each by the ``new`` of the same index
    new: tuple

    def apply(self, text: str) -> str:
        for o, n in zip(self.old, self.new):
            text = text.replace(o, n)
        return text


def M(name, files, old, new):
    """A mutant: ``old`` (one text or a tuple of texts) becomes ``new``."""
    tup = (lambda x: (x,) if isinstance(x, str) else tuple(x))
    return Mutant(name, tup(files), tup(old), tup(new))


#: group -> (pytest arguments, mutants)
GROUPS = {
    "majorant": (
        ["tests/test_majorant_invariants.py", "tests/test_pathtrace_stress.py"],
        [
            M("no one-voxel dilation (issue 27's planted bug)", MAJORANT_FILES,
              "for axis in range(3):", "for axis in range(0):"),
            M("dilation on two axes only", MAJORANT_FILES,
              "for axis in range(3):", "for axis in range(2):"),
            M("one-sided dilation", MAJORANT_FILES,
              "a = np.take(dil, range(0, n), axis=axis)", "a = np.take(dil, range(1, n + 1), axis=axis)"),
            M("block mean instead of max", MAJORANT_FILES,
              "blocks.max(axis=(1, 3, 5))", "blocks.mean(axis=(1, 3, 5))"),
            M("block count rounded down", MAJORANT_FILES,
              "nb = [-(-s // block) for s in dil.shape]", "nb = [max(s // block, 1) for s in dil.shape]"),
            M("majorant 3 % low", MAJORANT_FILES,
              "return np.ascontiguousarray(blocks.max(axis=(1, 3, 5)))",
              "return np.ascontiguousarray(blocks.max(axis=(1, 3, 5)) * 0.97)"),
            M("device reduction: no one-voxel dilation", "gpu_warp/majorant.py",
              tuple(f"{v}0 = wp.max(b{v} * block - 1, 0)" for v in "zyx")
              + tuple(f"{v}1 = wp.min((b{v} + 1) * block + 1, n{v})" for v in "zyx"),
              tuple(f"{v}0 = wp.max(b{v} * block, 0)" for v in "zyx")
              + tuple(f"{v}1 = wp.min((b{v} + 1) * block, n{v})" for v in "zyx")),
            M("device reduction: dilation only below the block", "gpu_warp/majorant.py",
              tuple(f"{v}1 = wp.min((b{v} + 1) * block + 1, n{v})" for v in "zyx"),
              tuple(f"{v}1 = wp.min((b{v} + 1) * block, n{v})" for v in "zyx")),
            M("device reduction: no dilation along x", "gpu_warp/majorant.py",
              ("x0 = wp.max(bx * block - 1, 0)", "x1 = wp.min((bx + 1) * block + 1, nx)"),
              ("x0 = wp.max(bx * block, 0)", "x1 = wp.min((bx + 1) * block, nx)")),
            M("device reduction: starts from 1 not 0", "gpu_warp/majorant.py",
              "    m = float(0.0)\n    for k in range(z0, z1):",
              "    m = float(1.0)\n    for k in range(z0, z1):"),
            M("device reduction: block count rounded down", "gpu_warp/majorant.py",
              "nb = tuple(-(-s // block) for s in shape)", "nb = tuple(max(s // block, 1) for s in shape)"),
            M("block world size one voxel too large", "gpu_warp/majorant.py",
              "cell = vox * block", "cell = vox * (block + 1)"),
            M("block counts in (z, y, x) order", "gpu_warp/majorant.py",
              "g.dims = wp.vec3i(int(grid.shape[2]), int(grid.shape[1]), int(grid.shape[0]))",
              "g.dims = wp.vec3i(int(grid.shape[0]), int(grid.shape[1]), int(grid.shape[2]))"),
        ],
    ),
    "tracking": (
        ["tests/test_majorant_invariants.py", "tests/test_pathtrace_stress.py",
         "tests/test_ground_truth.py", "-k", "track or regular or pathtrace or white_furnace or chromatic"],
        [
            M("delta tracking accepts null collisions", "gpu_warp/majorant.py",
              "if wp.randf(state) * mu < sigma:", "if wp.randf(state) * mu > sigma:"),
            M("ratio tracking keeps sigma / mu", "gpu_warp/majorant.py",
              "T *= 1.0 - sigma / mu", "T *= sigma / mu"),
            M("free flights at twice the majorant", "gpu_warp/majorant.py",
              "-wp.log(1.0 - wp.randf(state)) / mu)", "-wp.log(1.0 - wp.randf(state)) / (2.0 * mu))"),
            M("no fresh draw at a block boundary", "gpu_warp/majorant.py",
              "t = wp.max(t_exit, t0)", "t = wp.max(t, t0)"),
            M("roulette survivors not reweighted", "gpu_warp/majorant.py",
              "T = RR_THRESHOLD_T", "T = T"),
            M("DDA steps x twice as far", "gpu_warp/majorant.py",
              "tnx += tsx", "tnx += 2.0 * tsx"),
            M("DDA steps z twice as far", "gpu_warp/majorant.py",
              "tnz += tsz", "tnz += 2.0 * tsz"),
            M("DDA enters the block behind", "gpu_warp/majorant.py",
              "iz += sz", "iz -= sz"),
            M("regular tracking: trapezoid for Simpson 3/8", "gpu_warp/regular_tracking.py",
              "depth = scale * h * (f[0] + 3.0 * f[1] + 3.0 * f[2] + f[3]) * 0.125",
              "depth = scale * h * (f[0] + f[3]) * 0.5"),
            M("regular tracking: cell read without the half-voxel offset",
              "gpu_warp/regular_tracking.py",
              "ga = wp.cw_mul(o + ta * d - m.box_min, m.inv_voxel) - wp.vec3(0.5, 0.5, 0.5)",
              "ga = wp.cw_mul(o + ta * d - m.box_min, m.inv_voxel)"),
            M("regular tracking: cubic's t^3 coefficient", "gpu_warp/regular_tracking.py",
              "4.5 * (-f[0] + 3.0 * f[1] - 3.0 * f[2] + f[3])",
              "4.5 * (-f[0] + 3.0 * f[1] - 3.0 * f[2] - f[3])"),
            M("regular tracking: bracket flipped", "gpu_warp/regular_tracking.py",
              "if F > 0.0:\n            hi = s", "if F < 0.0:\n            hi = s"),
            M("regular tracking: segment not clipped to the block", "gpu_warp/regular_tracking.py",
              "tn = wp.min(tn, tb)", "tn = tn"),
            M("regular tracking: skips a plane", "gpu_warp/regular_tracking.py",
              "return t + (wp.floor(g_ahead) + 1.0 - g) / gd",
              "return t + (wp.floor(g_ahead) + 2.0 - g) / gd"),
        ],
    ),
    "pathtrace": (
        ["tests/test_pathtrace_stress.py", "tests/test_ground_truth.py", "-k",
         "pathtrace or white_furnace or chromatic or emission or extremes or roulette"],
        [
            M("next-event estimation without the phase", "gpu_warp/pathtrace_kernel.py",
              "return p * T_l, state, n_look", "return INV_4PI * T_l, state, n_look"),
            M("roulette survivors not reweighted", "gpu_warp/pathtrace_kernel.py",
              "return int(1), w / q, state", "return int(1), w, state"),
            M("chromatic: the tracked channel at weight 1", "gpu_warp/pathtrace_kernel.py",
              "w[c] = 3.0", "w[c] = 1.0"),
            M("albedo not applied at a collision", "gpu_warp/pathtrace_kernel.py",
              "w = wp.cw_mul(w, albedo)", "w = w"),
        ],
    ),
    "raymarch": (
        ["tests/test_ground_truth.py", "tests/test_pathtrace_stress.py", "-k",
         "raymarch or transmittance or emission or extremes or step_weights"],
        [
            M("shadow ray march without ds", "gpu_warp/raymarch.py",
              "        tau *= ds\n", "        tau *= 1.0\n"),
            M("light sampled at the step's start", "gpu_warp/raymarch.py",
              "x_l = o + (t0 + (float(i) + centroid_fraction(tau_mean)) * ds) * d",
              "x_l = o + (t0 + float(i) * ds) * d"),
            M("emission not attenuated", "gpu_warp/raymarch.py",
              "radiance = radiance + wp.cw_mul(T, wp.cw_mul(alpha, source))",
              "radiance = radiance + wp.cw_mul(alpha, source)"),
            M("background not attenuated", "gpu_warp/raymarch.py",
              "image[row, col] = radiance + wp.cw_mul(T, background)",
              "image[row, col] = radiance + background"),
            M("shadow ray towards the light's travel", "gpu_warp/raymarch.py",
              "tau_l = shadow_optical_depth(m, x_l, -w_l, step, shadow_offset)",
              "tau_l = shadow_optical_depth(m, x_l, w_l, step, shadow_offset)"),
            M("small-tau branch of 1 - exp to first order", "gpu_warp/raymarch.py",
              "return tau * (1.0 - tau * (0.5 - tau / 6.0))", "return tau"),
            M("centroid's small-tau branch without its slope", "gpu_warp/raymarch.py",
              "return 0.5 - tau / 12.0", "return 0.5"),
        ],
    ),
    "phase": (
        ["tests/test_phase.py"],
        [
            M("NumPy HG: s mirrored", "cpu_reference/phase.py",
              "s = 1.0 - g + 2.0 * g * u", "s = 1.0 + g - 2.0 * g * u"),
            M("NumPy HG: (1 - g u)", "cpu_reference/phase.py",
              "(1.0 - u) * (1.0 + g * u) / (s * s)", "(1.0 - u) * (1.0 - g * u) / (s * s)"),
            M("NumPy Cornette-Shanks: acceptance (1 + mu) / 2", "cpu_reference/phase.py",
              "mu = mu[rng.random(m) < 0.5 * (1.0 + mu * mu)]",
              "mu = mu[rng.random(m) < 0.5 * (1.0 + mu)]"),
            M("NumPy mixture: weight of the wrong lobe", "cpu_reference/phase.py",
              "pick_a = rng.random(n) < float(spec.weight)",
              "pick_a = rng.random(n) >= float(spec.weight)"),
            M("Warp HG: (1 - g u)", "gpu_warp/phase.py",
              "(1.0 - u) * (1.0 + c[0] * u) / (s * s)", "(1.0 - u) * (1.0 - c[0] * u) / (s * s)"),
            M("Warp Schlick: k for 1 - k", "gpu_warp/phase.py",
              "one_minus_mu = 2.0 * k[1] * (1.0 - u) / (2.0 * k[0] * u + k[1])",
              "one_minus_mu = 2.0 * k[0] * (1.0 - u) / (2.0 * k[0] * u + k[1])"),
            M("Warp Cornette-Shanks: acceptance (1 + mu) / 2", "gpu_warp/phase.py",
              "while wp.randf(state) >= 0.5 * (1.0 + mu * mu):",
              "while wp.randf(state) >= 0.5 * (1.0 + mu):"),
            M("Warp mixture: weight of the wrong lobe", "gpu_warp/phase.py",
              "if wp.randf(state) >= p.weight:", "if wp.randf(state) < p.weight:"),
            M("Warp Mie murky: hazy's exponent", "gpu_warp/phase.py",
              "inv = 1.0 / 33.0", "inv = 1.0 / 9.0"),
            M("Warp direction: sine on one tangent", "gpu_warp/phase.py",
              "(sin_t * wp.sin(phi)) * t2)", "(sin_t * wp.sin(phi)) * t1)"),
        ],
    ),
    "compositing": (
        ["tests/test_lesson01_compositing.py", "tests/test_slicer.py", "-k",
         "not torch and not extremes and not multiple_variants"],
        [
            M("NumPy under: colour not attenuated", "cpu_reference/compositing.py",
              "return C + T * c, T * (1.0 - alpha)", "return C + c, T * (1.0 - alpha)"),
            M("NumPy under: transmittance by (1 - alpha^2)", "cpu_reference/compositing.py",
              "return C + T * c, T * (1.0 - alpha)", "return C + T * c, T * (1.0 - alpha * alpha)"),
            M("NumPy over: back colour not attenuated", "cpu_reference/compositing.py",
              "return c + keep * C, T * keep", "return c + C, T * keep"),
            M("NumPy result: background not attenuated", "cpu_reference/compositing.py",
              "return C + T * background", "return C + background"),
        ],
    ),
    "compositing_warp": (
        ["tests/test_warp_slicer.py", "-k", "not cuda"],
        [
            M("Warp under: colour not attenuated", "gpu_warp/compositing.py",
              "return C + wp.cw_mul(T, c), wp.cw_mul(T, wp.vec3(1.0) - alpha)",
              "return C + c, wp.cw_mul(T, wp.vec3(1.0) - alpha)"),
            M("Warp over: back colour not attenuated", "gpu_warp/compositing.py",
              "return c + wp.cw_mul(wp.vec3(1.0) - alpha, C), wp.cw_mul(T, wp.vec3(1.0) - alpha)",
              "return c + C, wp.cw_mul(T, wp.vec3(1.0) - alpha)"),
            M("Warp result: background not attenuated", "gpu_warp/compositing.py",
              "return C + wp.cw_mul(T, background)", "return C + background"),
        ],
    ),
    "metrics": (
        ["tests/test_bench.py", "tests/test_bench_metrics_pace.py", "tests/test_bench_rival.py",
         "-k", "Metrics or metrics or noise or floor or NoiseFloor"],
        [
            M("rel_l2 squared", "measure/metrics.py",
              "    return float(normalized_root_mse(a, b))\n",
              "    return float(normalized_root_mse(a, b)) ** 2\n"),
            M("rel_l2 normalised by the test image", "measure/metrics.py",
              "    return float(normalized_root_mse(a, b))\n",
              "    return float(normalized_root_mse(b, a))\n"),
            M("rel_l2 of a black reference is 0", "measure/metrics.py",
              "    if _norm(a) <= TINY:\n        return _norm(b - a)",
              "    if _norm(a) <= TINY:\n        return 0.0"),
            M("rmse without the root", "measure/metrics.py",
              "return float(np.sqrt(mean_squared_error(a, b)))", "return float(mean_squared_error(a, b))"),
            M("psnr peak from the test image", "measure/metrics.py",
              "peak_signal_noise_ratio(a, b, data_range=data_range(a))",
              "peak_signal_noise_ratio(a, b, data_range=data_range(b))"),
            M("noise floor: squared norms", "measure/metrics.py",
              "    return num / den if den > TINY else num",
              "    return (num / den) ** 2 if den > TINY else num"),
            M("noise debiasing adds the floor", "measure/metrics.py",
              "math.sqrt(max(error * error - floor * floor, 0.0))",
              "math.sqrt(max(error * error + floor * floor, 0.0))"),
            M("Reference.metrics rel_l2 normalised by the test image", "measure/metrics.py",
              "else float(normalized_root_mse(a, b)),", "else float(normalized_root_mse(b, a)),"),
        ],
    ),
    "opacity": (
        ["tests/test_transfer.py", "tests/test_lesson01_compositing.py"],
        [
            M("correction exponent inverted", "cpu_reference/transfer.py",
              "log_t_new = (ds / ds0) * log_t", "log_t_new = (ds0 / ds) * log_t"),
            M("correction: alpha not clipped", "cpu_reference/transfer.py",
              "a = xp.clip(alpha, 0.0, 1.0)", "a = alpha"),
            M("correction: ds = 0 at alpha = 1 gives 1", "cpu_reference/transfer.py",
              "xp.zeros_like(log_t_new)", "xp.full_like(log_t_new, -1e30)"),
            M("correction: 1 - exp (cancels for small alpha)", "cpu_reference/transfer.py",
              "    return -xp.expm1(log_t_new)", "    return 1.0 - xp.exp(log_t_new)"),
            M("correction linear in ds / ds0", "cpu_reference/transfer.py",
              "    return -xp.expm1(log_t_new)", "    return a * (ds / ds0)"),
        ],
    ),
}


def _snapshot(dest: Path, worktree: bool) -> None:
    """HEAD (or the working tree) into ``dest``, with the working tree's tests/."""
    if worktree:
        files = subprocess.run(["git", "ls-files", "-co", "--exclude-standard", "-z"], cwd=ROOT,
                               check=True, capture_output=True).stdout.split(b"\0")
        for f in filter(None, files):
            src = ROOT / f.decode()
            if src.is_file():
                (dest / f.decode()).parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(src, dest / f.decode())
    else:
        tar = subprocess.run(["git", "archive", "HEAD"], cwd=ROOT, check=True,
                             capture_output=True).stdout
        with tarfile.open(fileobj=io.BytesIO(tar)) as t:
            t.extractall(dest, filter="data")
    shutil.copytree(ROOT / "tests", dest / "tests", dirs_exist_ok=True,
                    ignore=shutil.ignore_patterns("__pycache__"))


#: the copy's ``sitecustomize``: the editable install's finder resolves a
#: submodule the copy lacks (``cpu_reference.majorant`` before it is committed)
#: in the checkout, so the tests would mix the copy with the working tree
SITECUSTOMIZE = """import sys
sys.meta_path[:] = [f for f in sys.meta_path if "__editable__" not in
                    (getattr(f, "__module__", "") or "")]
sys.path_hooks[:] = [h for h in sys.path_hooks if "__editable__" not in
                     (getattr(h, "__module__", "") or "")]
sys.path_importer_cache.clear()
"""


def _locate(base: Path, m: Mutant):
    for f in m.files:
        p = base / f
        if p.is_file() and all(p.read_text().count(o) == 1 for o in m.old):
            return p
    return None


#: exception names that are a test's check failing (pytest's own, numpy's
#: assert_*, the lessons' checker), as opposed to the mutated code raising
CHECK_ERRORS = ("AssertionError", "Failed", "CheckFailed")


def _pytest(base: Path, args, timeout: float):
    env = dict(os.environ, PYTHONPATH=str(base) + os.pathsep + os.environ.get("PYTHONPATH", ""),
               PYTHONDONTWRITEBYTECODE="1", COLUMNS="1000")     # summary lines untruncated
    cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider",
           "-p", "no:randomly", "-rf", *args]
    t0 = time.perf_counter()
    try:
        r = subprocess.run(cmd, cwd=base, env=env, capture_output=True, text=True,
                           timeout=timeout)
    except subprocess.TimeoutExpired:
        return "timeout", time.perf_counter() - t0, ""
    lines = (r.stdout + r.stderr).strip().splitlines()
    failed = [ln for ln in lines if ln.startswith("FAILED ")]
    # "FAILED path::test - Type: message": a kill is a failed check
    # (AssertionError, numpy's assert_*), not a mutant that breaks the code
    rc = r.returncode
    if rc == 1 and failed and " - " in failed[0]:
        message = failed[0].split(" - ", 1)[1].strip()
        kind = message.split(":", 1)[0].strip()
        if not (message.startswith("assert") or kind.endswith(CHECK_ERRORS)):
            rc = "crashed"
    return rc, time.perf_counter() - t0, (failed[0] if failed else lines[-1] if lines else "")


def run(groups, worktree: bool = False, timeout: float = 900.0, out=sys.stdout, tests=None,
        only=None) -> dict:
    """Run the mutants of ``groups``; returns ``{group: {"killed", "survived",
    "error", "stale": [names]}}``."""
    results = {}
    with tempfile.TemporaryDirectory(prefix="volgi-mutate-") as tmp:
        base = Path(tmp)
        _snapshot(base, worktree)
        (base / "sitecustomize.py").write_text(SITECUSTOMIZE)
        probe = subprocess.run([sys.executable, "-c", "import importlib.util as u, volgi, "
                                "cpu_reference, gpu_warp, measure; s = u.find_spec("
                                "'cpu_reference.majorant'); print(volgi.__file__, "
                                "cpu_reference.__file__, gpu_warp.__file__, measure.__file__, "
                                "s.origin if s else '')"],
                               cwd=base, capture_output=True, text=True,
                               env=dict(os.environ, PYTHONPATH=str(base)))
        if not probe.stdout.strip() or not all(p.startswith(str(base))
                                               for p in probe.stdout.split()):
            raise SystemExit(f"mutate: the copy's volgi is not the one imported: {probe.stdout}")
        for g in groups:
            args, mutants = GROUPS[g]
            args = tests or args
            mutants = [m for m in mutants if not only or only in m.name]
            res = results[g] = {"killed": [], "crashed": [], "survived": [], "error": [],
                                "stale": []}
            rc, dt, tail = _pytest(base, args, timeout)
            print(f"[{g}] baseline: {'pass' if rc == 0 else 'FAIL'} in {dt:.0f} s ({tail})",
                  file=out, flush=True)
            if rc != 0:
                res["error"] = [m.name for m in mutants]
                continue
            for m in mutants:
                path = _locate(base, m)
                if path is None:
                    res["stale"].append(m.name)
                    print(f"[{g}] STALE     {m.name}: text not found once in {m.files}",
                          file=out, flush=True)
                    continue
                original = path.read_text()
                path.write_text(m.apply(original))
                try:
                    rc, dt, tail = _pytest(base, args, timeout)
                finally:
                    path.write_text(original)
                kind = {0: "survived", 1: "killed", "crashed": "crashed"}.get(rc, "error")
                res[kind].append(m.name)
                print(f"[{g}] {kind.upper():9s} {m.name} ({path.relative_to(base)}, {dt:.0f} s)"
                      + ("" if kind == "killed" else f": {tail}"), file=out, flush=True)
            print(f"[{g}] {len(mutants)} mutants: {len(res['killed'])} killed by a check, "
                  f"{len(res['crashed'])} crashed the tests, {len(res['survived'])} survived, "
                  f"{len(res['error'])} errors, {len(res['stale'])} stale", file=out, flush=True)
    return results


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tests.mutate", description=__doc__.split("\n")[0])
    ap.add_argument("groups", nargs="*", help=f"groups to run (default all: {', '.join(GROUPS)})")
    ap.add_argument("--list", action="store_true", help="list the mutants and exit")
    ap.add_argument("--worktree", action="store_true",
                    help="mutate a copy of the working tree instead of HEAD")
    ap.add_argument("--timeout", type=float, default=900.0, help="seconds per pytest run")
    ap.add_argument("--tests", help="pytest arguments replacing the groups' own (quoted), e.g. "
                    "'tests/test_pathtrace_stress.py -k pathtrace': which tests alone kill")
    ap.add_argument("-m", "--mutant", help="only mutants whose name contains this")
    a = ap.parse_args(argv)
    unknown = [g for g in a.groups if g not in GROUPS]
    if unknown:
        ap.error(f"unknown groups {unknown}; expected some of {', '.join(GROUPS)}")
    groups = a.groups or list(GROUPS)
    if a.list:
        for g in groups:
            args, mutants = GROUPS[g]
            print(f"{g}: pytest {' '.join(args)}")
            for m in mutants:
                print(f"  - {m.name} ({' | '.join(m.files)})")
        return 0
    results = run(groups, a.worktree, a.timeout, tests=a.tests.split() if a.tests else None,
                  only=a.mutant)
    survivors = [(g, n) for g, r in results.items() for n in r["survived"]]
    print("\nsurvivors:" if survivors else "\nno survivors")
    for g, n in survivors:
        print(f"  {g}: {n}")
    return 1 if survivors else 0


if __name__ == "__main__":
    sys.exit(main())
