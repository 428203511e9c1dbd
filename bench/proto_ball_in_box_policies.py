"""Exploratory offline closed loop of learned ball-in-box policy variants (docs/ball_in_box_learning.md, §3).

``.venv/bin/python bench/proto_ball_in_box_policies.py [--inputs 3,4,1] [--rates 3,4] [--pose 4,5] [--fc 1.5]
[--K 6] [--lead 0] [--posout] [--which query|random]``

Needs ``/tmp/diag/ds50.pkl`` (written by ``bench/diag_ball_in_box_learning.py``'s loader; see
``load_cache`` below). Fits one HMM (K states) on standardised ``[wrench columns (--inputs, indices into
Fx..Tz), their 0.2 s rates (--rates), the arm's own tilt q - q0 (--pose, joint indices), outputs]`` of the
train split and runs GMRa in :func:`lfd_nodes.eval.offline.run_offline` (rig -> FTFilterCore -> policy ->
rig, in-process) from the query demonstrations' start positions. Outputs: the joint velocities
low-passed at --fc Hz (0: raw) or, with --posout, the tilt q - q0 led by --lead s, followed by a
gain-12/s servo on the integrated own command. A prototype, not the evaluation.
"""
import argparse
import pickle
import sys
import time

import numpy as np
from scipy.signal import butter, filtfilt
from lfd_nodes.learning.hmm import GaussianHMM
from lfd_nodes.learning.gmr import GMRa
from lfd_nodes.eval.offline import run_offline
from lfd_nodes.sim.arm import ArmParams
ap = argparse.ArgumentParser()
ap.add_argument('--inputs', default='3,4,1'); ap.add_argument('--K', type=int, default=6)
ap.add_argument('--fc', type=float, default=1.5); ap.add_argument('--pose', default='4,5')
ap.add_argument('--outj', default='0,1,2,3,4,5'); ap.add_argument('--trans', type=float, default=1e-4)
ap.add_argument('--which', default='query'); ap.add_argument('--cap', type=float, default=15)
ap.add_argument('--reg', type=float, default=1e-3); ap.add_argument('--n', type=int, default=99)
ap.add_argument('--rate', type=int, default=50); ap.add_argument('--rates', default=''); ap.add_argument('--win', type=float, default=0.1); ap.add_argument('--lead', type=float, default=0.0); ap.add_argument('--posout', action='store_true'); ap.add_argument('--gain', type=float, default=12.0)
a = ap.parse_args()
rate = a.rate
import os
if not os.path.exists(f'/tmp/diag/ds{rate}.pkl'):
    sys.path.insert(0, os.path.dirname(__file__))
    from diag_ball_in_box_learning import ball_in_box_frame
    from lfd_nodes.bag.dataset import load_dataset
    _d = load_dataset('data/ball_in_box/seed0b', split=None, rate_hz=rate, rig='ball_in_box')
    os.makedirs('/tmp/diag', exist_ok=True)
    pickle.dump(dict(inputs=_d.inputs, outputs=_d.outputs, q=_d.q, lengths=_d.lengths, ball=ball_in_box_frame(_d)[0],
                     meta=[dict(split=m.split, ic=m.initial_condition) for m in _d.metadata]),
                open(f'/tmp/diag/ds{rate}.pkl', 'wb'))
D = pickle.load(open(f'/tmp/diag/ds{rate}.pkl','rb'))
L = D['lengths']; ends = np.cumsum(L); sl = [slice(e-n, e) for e, n in zip(ends, L)]
split = [m['split'] for m in D['meta']]
tr = [i for i, s in enumerate(split) if s == 'train']
X, q, Y = D['inputs'], D['q'], D['outputs']
IN = [int(c) for c in a.inputs.split(',')]
POSE = [int(c) for c in a.pose.split(',')] if a.pose else []
OUTJ = [int(c) for c in a.outj.split(',')]
b_, a_ = butter(2, a.fc / (rate / 2)) if a.fc > 0 else (None, None)
RT = [int(c) for c in a.rates.split(',')] if a.rates else []
W = max(1, int(round(a.win * rate)))
def ratefeat(x):
    out = np.zeros_like(x)
    out[W:] = (x[W:] - x[:-W]) / a.win
    return out
rows, lens = [], []
for i in tr:
    s = sl[i]; dq = q[s] - q[s][:1]
    y = filtfilt(b_, a_, Y[s], axis=0) if a.fc > 0 else Y[s]
    n = int(round(a.lead * rate))
    if a.posout:
        y = np.vstack([dq[n:], np.repeat(dq[-1:], n, 0)])
    elif n:
        y = np.vstack([y[n:], np.repeat(y[-1:] * 0, n, 0)])
    rows.append(np.c_[X[s][:, IN], ratefeat(X[s][:, RT]), dq[:, POSE], y[:, OUTJ]]); lens.append(len(dq))
Z = np.vstack(rows); mu, sd = Z.mean(0), Z.std(0)
Zs = (Z - mu) / sd
t = time.time()
hmm = GaussianHMM(n_states=a.K, reg_covar=a.reg, max_iter=100, tol=1e-5, n_init=3, random_state=0).fit(Zs, lens)
print('fit', round(time.time() - t, 1), 's; bic', round(hmm.bic(Zs, lens)), flush=True)
ni = len(IN) + len(RT) + len(POSE); no = len(OUTJ)
class Policy:
    def __init__(self, model):
        self.g = GMRa(model, np.arange(ni), np.arange(ni, ni + no), min_transition=a.trans)
        self.lim = np.asarray(ArmParams().velocity_limits)
    def reset(self):
        self.g.reset(); self.sum = np.zeros(6); self.n = 0; self.hist = []; self.tgt = np.zeros(6); self.v = np.zeros(6); self.cmd = np.zeros(6)
    def update(self, stamp, w):
        self.sum += np.asarray(w); self.n += 1
        if self.n == 1000 // rate:
            m = self.sum / self.n; self.hist.append(m)
            r = (m - self.hist[-1 - W]) / a.win if len(self.hist) > W else np.zeros(6)
            x = np.r_[m[IN], r[RT], self.cmd[POSE]]
            y = self.g.step((x - mu[:ni]) / sd[:ni]) * sd[ni:] + mu[ni:]
            if a.posout:
                self.tgt[OUTJ] = y
            else:
                self.v = np.zeros(6); self.v[OUTJ] = y; self.v = np.clip(self.v, -self.lim, self.lim)
            self.sum[:] = 0; self.n = 0
        if a.posout and len(self.hist):
            self.v = np.clip(a.gain * (self.tgt - self.cmd), -self.lim, self.lim)
        self.cmd += self.v * 0.001
        return self.v
pol = Policy(hmm)
cal = '/work/main/data/calibration/ball_in_box.json'
res, times = [], []
todo = [(i, {'position': m['ic']['ball_position']}) for i, m in enumerate(D['meta']) if m['split'] == a.which] if a.which != 'random' else None
if a.which == 'random':
    from lfd_nodes.eval.trials import evaluation_starts
    ics, _ = evaluation_starts(trials_per_position=0, n_random=20); todo = list(enumerate(ics))
for i, ic in todo[:a.n]:
    t = time.time()
    r = run_offline(pol, cal, ic, seed=5000 + i, cap_s=a.cap)
    res.append(r.success); times.append(r.time_s if r.success else np.inf)
    print(f"{ic.get('ball_position', ic.get('ball_uv'))}: {'OK ' if r.success else 'FAIL'} {r.time_s:.2f} s  final ball {np.round(r.ball_uv[-1][:2], 3)}  wall {time.time() - t:.1f}s", flush=True)
print('success', sum(res), '/', len(res), 'median', np.median(times))
