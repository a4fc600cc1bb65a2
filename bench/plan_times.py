"""Planning time per built-in scene and budget, all in one process, in order.

``python -m bench.plan_times [--backend warp-cuda] [--error-model M.toml]
[--budgets 0.1,0.05] [--scenes cloud,head] [--again] [--out DIR]``: each scene
(a case) is planned at its default size for each budget
(:func:`volgi.pilots.plan_with_pilots`). The first plan pays the process's
kernel loads, and later ones find them loaded, as an explorer or an orbit would.
``--again`` makes each plan a second time on the same medium, past the plan
cache: its resident parts and light times are kept, as a scene planned for a
new view would find them. A row per plan gives its seconds, their parts, the
pilots and the chosen plan. Goal (issue 29): 2 s on this CPU, 100 ms on a GPU.
"""
from __future__ import annotations

from measure.environment import device_name
from volgi.error_budget import load_model
from volgi.pilots import plan_with_pilots
from volgi.render import resolve_backend
from volgi.scene_io import load_scene
from volgi.scenes import builtin_scenes, scene_path
from volgi.transfer_functions import prepare_medium

from .study import Case, Study, main


class PlanTimes(Study):
    name = "plan_times"
    summary = __doc__.splitlines()[0]
    default_out = "out/plan_times"

    def add_arguments(self, p):
        p.add_argument("--backend", default="warp-cpu")
        p.add_argument("--error-model", help="the planner's model file (default: the shipped one)")
        p.add_argument("--budgets", default="0.1,0.05")
        p.add_argument("--scenes", default=",".join(builtin_scenes()))
        p.add_argument("--no-check", action="store_true",
                       help="plan without the full-size check (volgi.pilot_check)")
        p.add_argument("--again", action="store_true",
                       help="each plan a second time on the same medium, past the plan cache")

    def cases(self, args):
        return [Case(name, {"scene": name}) for name in args.scenes.split(",")]

    def devices(self, args):
        return {"device": device_name(resolve_backend(args.backend))}

    def run(self, case, args):
        if getattr(self, "_model_path", ()) != args.error_model:     # read once a run
            self._model, self._model_path = load_model(args.error_model), args.error_model
        model = self._model
        sc = load_scene(scene_path(case.params["scene"]))
        med = prepare_medium(sc)
        rows = []
        for b in (float(v) for v in args.budgets.split(",")):
            for again in (False, True) if args.again else (False,):
                pp = plan_with_pilots(sc, med, b, backend=args.backend, model=model,
                                      cache=not again, check=not args.no_check)
                rows.append({"scene": sc.name, "budget": b, "again": again,
                             "seconds": pp.seconds, "parts": pp.parts, "pilots": pp.pilots,
                             "warmed": pp.warmed, "truth_spp": pp.truth_spp,
                             "chosen": pp.chosen.plan.label if pp.chosen else None,
                             "chosen_ms": pp.chosen.ms if pp.chosen else None,
                             "size": [sc.camera.width, sc.camera.height]})
                print(_line(rows[-1]), flush=True)
        return rows

    def report(self, rows, args):
        for r in rows:
            print(_line(r))


def _line(r: dict) -> str:
    parts = " ".join(f"{k} {v:.3f}" if isinstance(v, float) else f"{k} {v}"
                     for k, v in r["parts"].items() if v != "")
    return (f"{r['scene']:10s} {r['budget']:5.2f}{' again' if r['again'] else '      '} "
            f"{r['seconds']:7.3f} s ({parts}; {r['pilots']} pilots) -> {r['chosen']} "
            f"{r['chosen_ms'] or 0:.2f} ms")


STUDY = PlanTimes()

if __name__ == "__main__":
    raise SystemExit(main(STUDY))
