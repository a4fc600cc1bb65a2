# Issue 29: within 2x of the oracle if the planner knew every full-size frame time (the pilots P >= 0.9 unchanged): 34 of 64 met (53%), against 33 (52%) with its predicted times.
# PYTHONPATH=. python bench/results/adhoc_2026-12-24/planner_perfect_time.py
import json
from collections import defaultdict
from bench.planner_pilots_eval import FULL_ROWS, frame_costs, _key
d=json.load(open('bench/results/planner_pilots/eval_pilots.json'))
ft=json.load(open('bench/results/planner_pilots/full_times.json'))
rows=json.loads(FULL_ROWS.read_text())["rows"]
tables=defaultdict(dict)
for r in rows:
    if r["kind"]=="error": tables[r["scene"]][_key(r)[1:]]=r
res={"actual":[0,0,0],"pred":[0,0,0]}
for p in d['pairs']:
    sc=p['scene']; b=p['budget']
    now={(r["method"], tuple(sorted(r["settings"].items()))): r["seconds"] for r in ft[sc]}
    table={k:{**r,"seconds":now[k]} for k,r in tables[sc].items()}
    costs=frame_costs(table)
    if p['oracle'] is None: continue
    orc=p['oracle_seconds']
    ok=[(m,s,pp,ms) for m,s,pp,ms in p['estimates'] if pp>=0.9]
    if not ok: continue
    for mode in ("actual","pred"):
        key=(lambda e: costs[(e[0],tuple(sorted(e[1].items())))]) if mode=="actual" else (lambda e: e[3])
        m,s,pp,ms=min(ok,key=key)
        k=(m,tuple(sorted(s.items())))
        met=table[k]["rel_l2"]<=b
        res[mode][0]+=1; res[mode][1]+=met; res[mode][2]+= (met and costs[k]<=2*orc)
print(res, {m:(v[1]/v[0], v[2]/max(v[1],1)) for m,v in res.items()})
