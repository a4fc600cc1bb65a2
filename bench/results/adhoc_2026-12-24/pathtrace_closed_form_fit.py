import json, math, numpy as np
from bench.planner_pilots import full_table, paired, loso_residuals, _solve, SIGMA_RANGE, FIT_RANGE
pil = json.load(open('bench/results/planner_pilots/pilot_rows.json'))['rows']
rows = [r for r in paired(pil, full_table()) if r['method'] == 'pathtrace' and FIT_RANGE[0] <= r['e_full'] <= FIT_RANGE[1]]
for r in rows:
    r['pred'] = r['truth_floor'] * math.sqrt(r['truth_spp'] / r['settings']['spp'])
def fit(feat, rs):
    X = np.array([[1.0, math.log(feat(r)), math.log(r['ratio'])] for r in rs])
    y = np.array([math.log(max(r['e_full'], 1e-4)) for r in rs])
    sc = np.array([r['scene'] for r in rs])
    res = y - X @ _solve(X, y)
    for s in set(sc):
        h = sc == s
        res[h] = y[h] - X[h] @ _solve(X[~h], y[~h])
    near = np.array([SIGMA_RANGE[0] <= r['e_full'] <= SIGMA_RANGE[1] for r in rs])
    return _solve(X, y), np.sqrt(np.mean(res[near] ** 2)), np.median(np.abs(res[near]))
for grp in ('calib-train', 'calib-test', 'builtin'):
    rs = [r for r in rows if r['group'] == grp]
    for name, f in (('pilot e_hat', lambda r: r['e_hat']), ('truth-variance pred', lambda r: r['pred'])):
        c, s, med = fit(f, rs)
        print(grp, len(rs), name, np.round(c, 3), 'loso sigma', round(s, 3), 'median |res|', round(med, 3))
    rr = np.array([math.log(r['e_full'] / r['pred']) for r in rs if SIGMA_RANGE[0] <= r['e_full'] <= SIGMA_RANGE[1]])
    print('   raw log(e_full/pred): mean', rr.mean().round(3), 'sd', rr.std().round(3))
print("per train scene: mean, sd of log(e_full/pred), n  (SIGMA_RANGE rows)")
from collections import defaultdict
by = defaultdict(list)
for r in rows:
    if r['group'] == 'calib-train' and SIGMA_RANGE[0] <= r['e_full'] <= SIGMA_RANGE[1]:
        by[r['scene']].append((math.log(r['e_full'] / r['pred']), max(r['side']), r['settings']['spp'], r['e_full']))
for s, v in sorted(by.items(), key=lambda kv: -abs(np.mean([x[0] for x in kv[1]]))):
    a = np.array([x[0] for x in v])
    print(f"{s:28s} {a.mean():+.3f} {a.std():.3f} {len(a)}", [ (x[1], x[2], round(x[3],3), round(x[0],2)) for x in v][:4])
