"""Exploratory offline closed loop of learned ball-in-box variants (docs/ball_in_box_learning.md, §5).

``.venv/bin/python bench/proto_ball_in_box_features.py [--rates] [--pose] [--posout --lead 0.4 --gain 12]
[--k 3 | --phi 0.4 | --sel Tx,Ty,Fx,dTy] [--states 2:10] [--outj 4,5] [--fc 1.5] [--cap 20] [--random 20]
[--only trained] [--j 2]``

Candidates: the wrench [+ its 0.2 s rates ``dFx..dTz`` (--rates)] [+ the arm's own tilt q - q0
``q1..q6`` (--pose; in the loop: its own command integrated)]; MIFS-U picks k (or phi; or --sel hand-picks,
NOT the learner's way); one HMM per number of states, BIC pick; GMRa in
:func:`lfd_nodes.eval.offline.run_offline` from the evaluation's starts and seeds
(:func:`lfd_nodes.eval.trials.evaluation_starts`, seed 5000 + i). Outputs: the commanded velocities
low-passed at --fc Hz, or with --posout the pose q(t + lead) - q0, followed by a --gain servo on the own
integrated command. A prototype with its own policy class; the learner/controller implementation of
rates and pose outputs is ``bench/offline_ball_in_box.py``.
"""
import sys, time, argparse, numpy as np
from multiprocessing import Pool
from lfd_nodes.jobs.learn import load_training_data, standardise, HMM_SETTINGS
from lfd_nodes.learning.selection import mifs_u, mifs_threshold
from lfd_nodes.learning.hmm import select_n_states_by_bic
from lfd_nodes.learning.gmr import GMRa
from lfd_nodes.eval.offline import run_offline
from lfd_nodes.eval.trials import evaluation_starts
from lfd_nodes.sim.arm import ArmParams
from lfd_nodes.launch import ROOT
CAL = str(ROOT / 'data' / 'calibration' / 'ball_in_box.json')
NAMES = ["Fx", "Fy", "Fz", "Tx", "Ty", "Tz"]
JN = [f"q{j}" for j in range(1, 7)]

def feats(X, q, W, rate, use_rates, use_pose):
    cols = [X]
    if use_rates:
        r = np.zeros_like(X); r[W:] = (X[W:] - X[:-W]) * rate / W; cols.append(r)
    if use_pose:
        cols.append(q - q[:1])
    return np.hstack(cols)

class Policy:
    def __init__(self, model, sel, mean, scale, W, rate, mt, use_rates, use_pose, outj, posout=False, gain=12.0):
        self.posout, self.gain = posout, gain
        n_in = len(sel)
        self.g = GMRa(model, np.arange(n_in), np.arange(n_in, model.means_.shape[1]), min_transition=mt)
        self.sel, self.mean, self.scale, self.W, self.rate, self.n_in = sel, mean, scale, W, rate, n_in
        self.ur, self.up, self.outj = use_rates, use_pose, outj
        self.N = int(round(1000 / rate)); self.lim = np.asarray(ArmParams().velocity_limits)
    def reset(self):
        self.g.reset(); self.sum = np.zeros(6); self.n = 0; self.hist = []; self.held = np.zeros(6); self.q = np.zeros(6); self.tgt = None
    def update(self, stamp, w):
        self.sum += w; self.n += 1
        self.q += self.held * 0.001       # own command integrated (what the sim's servo integrates)
        if self.n == self.N:
            m = self.sum / self.n; self.hist.append(m)
            f = [m]
            if self.ur:
                f.append((m - self.hist[-1 - self.W]) * self.rate / self.W if len(self.hist) > self.W else np.zeros(6))
            if self.up:
                f.append(self.q)
            x = (np.concatenate(f)[self.sel] - self.mean[:self.n_in]) / self.scale[:self.n_in]
            y = self.g.step(x) * self.scale[self.n_in:] + self.mean[self.n_in:]
            if self.posout:
                self.tgt = y
            else:
                v = np.zeros(6); v[self.outj] = y
                self.held = np.clip(v, -self.lim, self.lim)
            self.sum[:] = 0; self.n = 0
        if self.posout and self.tgt is not None:
            v = np.zeros(6); v[self.outj] = self.gain * (self.tgt - self.q[self.outj])
            self.held = np.clip(v, -self.lim, self.lim)
        return self.held

def one(args):
    pol, i, ic, cap = args
    r = run_offline(pol, CAL, ic, seed=5000 + i, cap_s=cap)
    return i, r.success, r.time_s

if __name__ == '__main__':
    ap = argparse.ArgumentParser()
    ap.add_argument('--win', type=float, default=0.2); ap.add_argument('--k', type=int, default=3)
    ap.add_argument('--phi', type=float, default=0); ap.add_argument('--states', default='2:10')
    ap.add_argument('--rate', type=float, default=50); ap.add_argument('--fc', type=float, default=1.5)
    ap.add_argument('--mt', type=float, default=1e-4); ap.add_argument('--random', type=int, default=20)
    ap.add_argument('--cap', type=float, default=20); ap.add_argument('--rates', action='store_true')
    ap.add_argument('--pose', action='store_true'); ap.add_argument('--sel', default='')
    ap.add_argument('--reg', type=float, default=1e-3); ap.add_argument('--j', type=int, default=2)
    ap.add_argument('--ninit', type=int, default=5); ap.add_argument('--only', default='')
    ap.add_argument('--outj', default='0,1,2,3,4,5'); ap.add_argument('--posout', action='store_true'); ap.add_argument('--lead', type=float, default=0.4); ap.add_argument('--gain', type=float, default=12.0)
    a = ap.parse_args()
    t0 = time.time()
    data = load_training_data(str(ROOT / 'data' / 'ball_in_box' / 'seed0b'), rate_hz=a.rate, split='train', rig='ball_in_box',
                              output_cutoff_hz=a.fc or None)
    W = int(round(a.win * a.rate))
    F, end = [], 0
    for n in data.lengths:
        s = slice(end, end + n); end += n
        F.append(feats(data.inputs[s], data.q[s], W, a.rate, a.rates, a.pose))
    F = np.vstack(F)
    names = NAMES + (['d' + n for n in NAMES] if a.rates else []) + (JN if a.pose else [])
    outj = [int(c) for c in a.outj.split(',')]
    Y = data.outputs[:, outj]
    if a.posout:
        Ys, end, L = [], 0, int(round(a.lead * a.rate))
        for n in data.lengths:
            s_ = slice(end, end + n); end += n
            dq = data.q[s_][:, outj] - data.q[s_][:1, outj]
            Ys.append(np.vstack([dq[L:], np.repeat(dq[-1:], L, 0)]))
        Y = np.vstack(Ys)
    if a.sel:
        sel = [names.index(s) for s in a.sel.split(',')]
    else:
        res = mifs_threshold(F, Y, phi=a.phi, names=names) if a.phi else mifs_u(F, Y, a.k, names=names)
        sel = list(res.selected)
        print('MI', {names[i]: round(float(v), 3) for i, v in enumerate(res.steps[0].mean_mi)})
    print('selected', [names[i] for i in sel], flush=True)
    Z, mean, scale = standardise(np.hstack([F[:, sel], Y]))
    lo, hi = (int(v) for v in a.states.split(':'))
    best, rows = select_n_states_by_bic(Z, data.lengths, list(range(lo, hi + 1)), random_state=0,
                                        **dict(HMM_SETTINGS, reg_covar=a.reg, n_init=a.ninit))
    print('BIC', [(r.n_states, round(r.bic)) for r in rows], '-> K', best.n_states, f'{time.time()-t0:.0f}s', flush=True)
    pol = Policy(best, sel, mean, scale, W, a.rate, a.mt, a.rates, a.pose, outj, a.posout, a.gain)
    ics, labels = evaluation_starts(trials_per_position=1, n_random=a.random)
    todo = [(pol, i, ic, a.cap) for i, ic in enumerate(ics)]
    if a.only == 'trained': todo = todo[:10]
    if a.only == 'random': todo = todo[10:]
    with Pool(a.j) as pool:
        res = sorted(pool.map(one, todo))
    tr = [r for r in res if r[0] < 10]; rd = [r for r in res if r[0] >= 10]
    print(' '.join(f"{labels[i]}:{'ok' if s else 'X'}{t:.1f}" for i, s, t in res))
    print(f"RESULT {' '.join(sys.argv[1:])}: sel {[names[i] for i in sel]} K {best.n_states} trained {sum(r[1] for r in tr)}/10 "
          f"random {sum(r[1] for r in rd)}/{len(rd)} median trained {np.median([r[2] for r in tr]):.2f}  {time.time()-t0:.0f}s", flush=True)
