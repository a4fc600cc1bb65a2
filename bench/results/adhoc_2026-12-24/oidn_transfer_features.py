import json, math, numpy as np
from bench.planner_pilots import full_table, paired, _solve, SIGMA_RANGE, FIT_RANGE
pil = json.load(open('bench/results/planner_pilots/pilot_rows.json'))['rows']
rows = [r for r in paired(pil, full_table()) if r['method'] == 'pathtrace_oidn' and FIT_RANGE[0] <= r['e_full'] <= FIT_RANGE[1]]
for r in rows:
    r['pred'] = r['truth_floor'] * math.sqrt(r['truth_spp'] / r['settings']['spp'])
def fit(cols, train, test):
    X = lambda rs: np.array([[1.0] + [f(r) for f in cols] for r in rs])
    y = lambda rs: np.array([math.log(max(r['e_full'], 1e-4)) for r in rs])
    Xt, yt = X(train), y(train)
    sc = np.array([r['scene'] for r in train])
    res = yt - Xt @ _solve(Xt, yt)
    for s in set(sc):
        h = sc == s
        res[h] = yt[h] - Xt[h] @ _solve(Xt[~h], yt[~h])
    near = np.array([SIGMA_RANGE[0] <= r['e_full'] <= SIGMA_RANGE[1] for r in train])
    c = _solve(Xt, yt)
    out = [round(float(np.sqrt(np.mean(res[near] ** 2))), 3)]
    for g in test:
        rs = [r for r in rows if r['group'] == g and SIGMA_RANGE[0] <= r['e_full'] <= SIGMA_RANGE[1]]
        out.append((g, round(float(np.sqrt(np.mean((y(rs) - X(rs) @ c) ** 2))), 3)))
    return np.round(c, 3), out
train = [r for r in rows if r['group'] == 'calib-train']
L = math.log
for name, cols in [('e_hat, ratio', [lambda r: L(r['e_hat']), lambda r: L(r['ratio'])]),
                   ('pred, ratio', [lambda r: L(r['pred']), lambda r: L(r['ratio'])]),
                   ('e_hat, pred, ratio', [lambda r: L(r['e_hat']), lambda r: L(r['pred']), lambda r: L(r['ratio'])]),
                   ('e_hat, pred, ratio, side', [lambda r: L(r['e_hat']), lambda r: L(r['pred']), lambda r: L(r['ratio']), lambda r: L(max(r['side']))])]:
    print(name, *fit(cols, train, ['calib-test', 'builtin']))
