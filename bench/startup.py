"""How long the ``volgi`` command takes to start, against ``import numpy``.

``python -m bench.startup [--repeat N] [--scene cloud --method shadowed]`` runs,
each ``N`` times in fresh interpreters, ``python -c "import numpy"``, ``volgi
--help``, ``volgi scenes`` and ``volgi render SCENE`` (default backend), and
prints the median wall time of each; for the render also the seconds its own
summary line states and the process time beyond them. Goals (issue 19):
``--help`` within 2x of ``import numpy``; a render at most 1 s beyond its line.
"""
from __future__ import annotations

import argparse
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def wall(argv: list[str]) -> tuple[float, str]:
    t0 = time.perf_counter()
    r = subprocess.run(argv, capture_output=True, text=True, check=True)
    return time.perf_counter() - t0, r.stdout


def median_wall(argv: list[str], repeat: int) -> float:
    return statistics.median(wall(argv)[0] for _ in range(repeat))


def render_overhead(cli: list[str], scene: str, method: str, backend, repeat: int):
    """Median process wall time, median seconds of the summary line, the line."""
    walls, own, line = [], [], ""
    with tempfile.TemporaryDirectory() as tmp:
        argv = cli + ["render", scene, "--method", method, "-o", str(Path(tmp) / "x.png")]
        argv += ["--backend", backend] if backend else []
        wall(argv)                      # Warp's kernel cache filled once, outside the count
        for _ in range(repeat):
            dt, out = wall(argv)
            line = out.strip().splitlines()[-1]
            walls.append(dt)
            own.append(float(re.search(r" in ([0-9.]+) s ", line).group(1)))
    return statistics.median(walls), statistics.median(own), line


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--scene", default="cloud")
    ap.add_argument("--method", default="shadowed")
    ap.add_argument("--backend", help="volgi render's --backend (default: the command's own)")
    ap.add_argument("--cli", default="volgi_cli",
                    help="the module of the command (volgi.cli before it had a package)")
    args = ap.parse_args(argv)
    py = sys.executable
    cli = [py, "-m", args.cli]
    bare_s = median_wall([py, "-c", "pass"], args.repeat)
    numpy_s = median_wall([py, "-c", "import numpy"], args.repeat)
    colour_s = median_wall([py, "-c", "import numpy, colour"], args.repeat)
    help_s = median_wall(cli + ["--help"], args.repeat)
    scenes_s = median_wall(cli + ["scenes"], args.repeat)
    proc_s, own_s, line = render_overhead(cli, args.scene, args.method, args.backend,
                                          args.repeat)
    print(f"python -c pass      {bare_s:6.2f} s  (the interpreter alone)")
    print(f"import numpy        {numpy_s:6.2f} s")
    print(f"import numpy, colour {colour_s:5.2f} s  (what writing a PNG cost before)")
    print(f"volgi --help        {help_s:6.2f} s  ({help_s / numpy_s:.2f}x import numpy)")
    print(f"volgi scenes        {scenes_s:6.2f} s")
    print(f"volgi render {args.scene} --method {args.method}: process {proc_s:.2f} s, "
          f"its line {own_s:.2f} s, beyond it {proc_s - own_s:.2f} s")
    print(f"  {line}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
