"""Differential fuzzer: `delaycons check/analyze/simulate --json` against the paper's formulas.

Random scenario files of unusual kinds (leaders, dof 2-3, mixed arms and double integrators,
several source groups, isolated agents, 1- and 2-agent networks, stars, chains, bidirectional
pairs, weights over 1e-3..1e3, delays over 1e-3..10 s, matrix form) and invalid files (self-loops,
duplicate links, bad values). Each answer is checked against a computation written here from the
paper, not from the package:

- check: the spanning tree of Section II (a vertex every other reaches along (i, j) with w_ij > 0),
  the root agents, gamma (left null vector of L, entries summing to 1: Lemma 1, exact sympy
  rationals), sigma_S, sigma_v and v̄ (eq. 5; with constant history the conserved quantity's
  integral; with a leader q̇_L when G* has a spanning tree rooted at 0: Corollaries 1-2).
- analyze: every reported root makes M(p) = pI + D - W∘e^{-pT} (+ diag(w_i0) with a leader)
  singular, the count of roots right of a line equals the argument principle on a Gershgorin box
  (own contour code), and uniform rings' roots equal the Lambert-W closed form
  p = -w + W_k(w T ω e^{wT}) / T, ω^n = 1.
- simulate: once the run has settled (own reading of trajectories.npz), the common velocity is
  v̄ (or q̇_L and q_i - q_L -> 0 with a leader) and positions agree.
- contract: bad input gives exit 2, one stderr line naming the entry, no traceback, and one
  error object under --json.

Run: python benchmarks/fuzz_paper.py [--seed S] [--count N] [--kinds k1,k2] [--keep DIR]
"""
from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from fractions import Fraction
from pathlib import Path

import numpy as np
import sympy as sp
import yaml
import mpmath

ROOT = Path(__file__).resolve().parents[1]
ARM = {"m1": 1.5, "m2": 0.8, "l1": 0.6, "lc1": 0.3, "lc2": 0.3, "I1": 0.3, "I2": 0.25}


# ------------------------------------------------------------------ generation
def _logu(rng, lo, hi):
    return float(np.exp(rng.uniform(np.log(lo), np.log(hi))))


def _edges_of_kind(rng, kind, n):
    """(to, from) pairs, labels 1..n."""
    allp = [(i, j) for i in range(1, n + 1) for j in range(1, n + 1) if i != j]
    if kind == "star":                       # centre 1 broadcasts (or listens)
        if rng.random() < 0.7:
            return [(i, 1) for i in range(2, n + 1)]
        return [(1, i) for i in range(2, n + 1)]   # several source groups
    if kind == "chain":
        return [(i + 1, i) for i in range(1, n)]
    if kind == "bidir":
        pairs = [(i + 1, i) for i in range(1, n)]
        return pairs + [(j, i) for i, j in pairs]
    if kind in ("ring", "ring_uniform"):
        return [((i % n) + 1, i) for i in range(1, n + 1)] if n > 1 else []
    if kind == "isolated":                   # a tree on part of the agents, the rest alone
        k = int(rng.integers(1, n))
        return [(i + 1, int(rng.integers(1, i + 1))) for i in range(1, k)]
    if kind == "none":
        return []
    if kind == "multi_source":               # two separate source groups feeding a sink
        return [(1, 2), (2, 1), (n, 1), (n, 3)] + ([(4, 3), (3, 4)] if n >= 5 else [])
    # random digraph
    p = rng.uniform(0.2, 0.7)
    return [e for e in allp if rng.random() < p]


KINDS = ["random", "leader", "dof3", "mixed", "multi_source", "none", "isolated", "single", "pair",
         "star", "chain", "bidir", "ring_uniform", "wide_weights", "wide_delays", "matrix", "const_history",
         "leader_wide", "extreme"]
BAD_KINDS = ["selfloop", "duplicate", "neg_weight", "zero_delay", "missing_agent", "leader_novel",
             "matrix_selfloop", "wb_mismatch", "nan_weight", "leader_selfref", "arm_dof3", "leader_vel_len",
             "qdot_shape", "agents_zero", "label_float", "weight_bool", "weight_huge", "leader_dup"]


def generate(rng, kind):
    """(document, meta) for one scenario of ``kind``."""
    n = {"single": 1, "pair": 2, "multi_source": int(rng.integers(4, 6)), "none": int(rng.integers(1, 4)),
         "isolated": int(rng.integers(3, 6))}.get(kind, int(rng.integers(2, 6)))
    dof = {"dof3": 3, "mixed": 2}.get(kind, int(rng.integers(1, 3)))
    shape = kind if kind in ("star", "chain", "bidir", "ring_uniform", "multi_source", "isolated", "none") else \
        ("bidir" if kind == "pair" else str(rng.choice(["random", "star", "chain", "bidir", "ring"])))
    pairs = _edges_of_kind(rng, shape, n)
    wide_w = kind in ("wide_weights", "leader_wide")
    wide_t = kind in ("wide_delays", "leader_wide")
    uni_w, uni_t = _logu(rng, 0.3, 3), _logu(rng, 0.05, 2)
    if rng.random() < 0.5:                      # extremes: w T from 1e-6 to 1e4
        uni_w, uni_t = _logu(rng, 1e-3, 1e3), _logu(rng, 1e-3, 10)
    edges = []
    for to, frm in pairs:
        if kind == "ring_uniform":
            w, t = uni_w, uni_t
            b = w
        else:
            w = _logu(rng, 1e-3, 1e3) if wide_w else _logu(rng, 0.2, 5)
            b = (_logu(rng, 1e-3, 1e3) if wide_w else _logu(rng, 0.2, 5)) if rng.random() < 0.6 else w
            t = _logu(rng, 1e-3, 10) if wide_t else _logu(rng, 0.02, 2)
            if kind == "extreme":                # the file format's bounds are 1e-100..1e100
                w, t = _logu(rng, 1e-95, 1e95), _logu(rng, 1e-95, 1e95)
                b = _logu(rng, 1e-95, 1e95) if rng.random() < 0.6 else w
        e = {"to": to, "from": frm, "w": w, "delay": t}
        if b != w:
            e["b"] = b
        edges.append(e)
    doc = {"name": f"fz-{kind}", "agents": n, "dof": dof}
    qdot = rng.uniform(-1, 1, (n, dof)).round(3)
    q = rng.uniform(-1, 1, (n, dof)).round(3)
    doc["initial"] = {"q": q.tolist(), "qdot": qdot.tolist()}
    if kind == "matrix":
        W = np.zeros((n, n)); B = np.zeros((n, n)); T = np.zeros((n, n))
        for e in edges:
            W[e["to"] - 1, e["from"] - 1] = e["w"]; B[e["to"] - 1, e["from"] - 1] = e.get("b", e["w"])
            T[e["to"] - 1, e["from"] - 1] = e["delay"]
        doc.update(W=W.tolist(), B=B.tolist(), T=T.tolist())
    else:
        doc["edges"] = edges
    if kind in ("leader", "leader_wide") or (kind in ("dof3", "mixed", "chain", "star") and rng.random() < 0.4):
        targets = sorted(set(int(x) for x in rng.choice(np.arange(1, n + 1), size=int(rng.integers(1, n + 1)))))
        if rng.random() < 0.15 and n > 1:         # a leader that cannot reach everyone
            targets = targets[:1]
        ledges = []
        for t_ in targets:
            w = _logu(rng, 1e-3, 1e3) if wide_w else _logu(rng, 0.2, 5)
            le = {"to": t_, "w": w, "delay": _logu(rng, 1e-3, 10) if wide_t else _logu(rng, 0.02, 2)}
            if rng.random() < 0.5:
                le["b"] = _logu(rng, 0.2, 5)
            ledges.append(le)
        doc["leader"] = {"velocity": rng.uniform(-1, 1, dof).round(3).tolist(),
                         "position": rng.uniform(-1, 1, dof).round(3).tolist(), "edges": ledges}
    if kind == "mixed":
        doc["agents"] = [{"model": {"kind": "planar2", "links": {k: v * (1 + 0.2 * i) for k, v in ARM.items()}}}
                         if i % 2 == 0 else {"model": {"kind": "double_integrator"}} for i in range(n)]
        doc["controller"] = {"K": 40.0, "Gamma": 2.0, "k": 1.0}
    elif dof == 2 and rng.random() < 0.3:
        doc["model"] = {"kind": "planar2", "links": ARM, "gravity": 0.0}
        doc["controller"] = {"K": 40.0, "Gamma": 2.0}
    else:
        doc["model"] = {"kind": "double_integrator"}
        doc["controller"] = {"k": float(round(_logu(rng, 0.3, 3), 3))}
    history = "constant" if kind == "const_history" or rng.random() < 0.2 else "zero"
    arms = "planar2" in json.dumps(doc.get("model")) + json.dumps(doc["agents"])
    delays = [e["delay"] for e in edges] + [e["delay"] for e in doc.get("leader", {}).get("edges", [])]
    h = min([0.005 if arms else 0.01] + delays)
    if h < 0.01:
        e = math.floor(math.log10(h)) - 2
        h = math.floor(h * 0.999 / 10.0 ** e) * 10.0 ** e
    mode = "sampled" if rng.random() < 0.35 else "continuous"
    doc["simulation"] = {"mode": mode, "history": history, "duration": 30.0, "sample_period": h}
    return doc


def generate_bad(rng, kind):
    """(document, words the error line must contain)."""
    doc = generate(rng, "random")
    while len(doc.get("edges", [])) < 2 or doc["agents"] < 3:
        doc = generate(rng, "random")
    doc.pop("leader", None)
    edges = doc["edges"]
    n = doc["agents"]
    k = int(rng.integers(0, len(edges)))
    if kind == "selfloop":
        edges[k]["from"] = edges[k]["to"]
        return doc, [f"edges[{k}]"]
    if kind == "duplicate":
        edges.append(dict(edges[k]))
        return doc, ["edges["]
    if kind == "neg_weight":
        edges[k]["w"] = -abs(edges[k]["w"])
        return doc, [f"edges[{k}]", "w"]
    if kind == "zero_delay":
        edges[k]["delay"] = 0.0
        return doc, [f"edges[{k}]", "delay"]
    if kind == "nan_weight":
        edges[k]["b"] = float("nan")
        return doc, [f"edges[{k}]", "b"]
    if kind == "missing_agent":
        edges[k]["from"] = n + 1
        return doc, [f"edges[{k}]"]
    if kind == "leader_novel":
        doc["leader"] = {"edges": [{"to": 1, "w": 1.0, "delay": 0.5}]}
        return doc, ["leader", "velocity"]
    if kind == "leader_selfref":
        doc["leader"] = {"velocity": [0.1] * doc["dof"], "edges": [{"to": 0, "w": 1.0, "delay": 0.5}]}
        return doc, ["leader.edges[0]"]
    if kind == "wb_mismatch":
        W = np.zeros((n, n)); T = np.zeros((n, n))
        for e in edges:
            W[e["to"] - 1, e["from"] - 1] = e["w"]; T[e["to"] - 1, e["from"] - 1] = e["delay"]
        B = W.copy()
        i, j = edges[k]["to"] - 1, edges[k]["from"] - 1
        B[i, j] = 0.0
        doc.pop("edges")
        doc.update(W=W.tolist(), B=B.tolist(), T=T.tolist())
        return doc, ["B"]
    if kind == "matrix_selfloop":
        W = np.zeros((n, n)); T = np.zeros((n, n))
        for e in edges:
            W[e["to"] - 1, e["from"] - 1] = e["w"]; T[e["to"] - 1, e["from"] - 1] = e["delay"]
        W[1, 1] = 1.0; T[1, 1] = 0.3
        doc.pop("edges")
        doc.update(W=W.tolist(), B=W.tolist(), T=T.tolist())
        return doc, ["W[2][2]"]
    if kind == "arm_dof3":
        doc["dof"] = 3
        doc["initial"] = {"q": [[0.0] * 3] * n, "qdot": [[0.0] * 3] * n}
        doc["model"] = {"kind": "planar2", "links": ARM}
        doc["controller"] = {"K": 40.0, "Gamma": 2.0}
        return doc, ["planar2", "3"]
    if kind == "leader_vel_len":
        doc["leader"] = {"velocity": [0.1] * (doc["dof"] + 1), "edges": [{"to": 1, "w": 1.0, "delay": 0.5}]}
        return doc, ["leader.velocity"]
    if kind == "leader_dup":
        doc["leader"] = {"velocity": [0.1] * doc["dof"], "edges": [{"to": 1, "w": 1.0, "delay": 0.5},
                                                                 {"to": 1, "w": 2.0, "delay": 0.3}]}
        return doc, ["leader.edges[1]"]
    if kind == "qdot_shape":
        doc["initial"]["qdot"] = doc["initial"]["qdot"][:-1]
        return doc, ["initial.qdot"]
    if kind == "agents_zero":
        doc["agents"] = 0
        return doc, ["agents"]
    if kind == "label_float":
        edges[k]["to"] = edges[k]["to"] + 0.5
        return doc, [f"edges[{k}].to"]
    if kind == "weight_bool":
        edges[k]["w"] = True
        return doc, [f"edges[{k}].w"]
    if kind == "weight_huge":
        edges[k]["w"] = 1e101
        return doc, [f"edges[{k}].w"]
    raise ValueError(kind)


# ------------------------------------------------------------------ the reference (the paper)
class Ref:
    """The paper's quantities for one document, computed here."""

    def __init__(self, doc):
        n = doc["agents"] if isinstance(doc["agents"], int) else len(doc["agents"])
        self.n, self.m = n, doc.get("dof", 1)
        W = np.zeros((n, n)); B = np.zeros((n, n)); T = np.zeros((n, n))
        if "edges" in doc:
            for e in doc["edges"]:
                i, j = e["to"] - 1, e["from"] - 1
                W[i, j], B[i, j], T[i, j] = e["w"], e.get("b", e["w"]), e["delay"]
        else:
            W, T = np.array(doc["W"], float), np.array(doc["T"], float)
            B = np.array(doc.get("B", doc["W"]), float)
        self.W, self.B, self.T = W, B, T
        self.qdot0 = np.array(doc["initial"]["qdot"], float)
        self.q0 = np.array(doc["initial"]["q"], float)
        self.history = doc.get("simulation", {}).get("history", "zero")
        lead = doc.get("leader")
        self.leader = lead
        self.w0 = np.zeros(n); self.b0 = np.zeros(n); self.T0 = np.zeros(n)
        if lead:
            for e in lead["edges"]:
                i = e["to"] - 1
                self.w0[i], self.b0[i], self.T0[i] = e["w"], e.get("b", e["w"]), e["delay"]
        self._graph()

    def _reach_from(self, starts, adj_in):
        """Agents (0-based) that information from ``starts`` reaches: j -> i when i receives from j."""
        seen, stack = set(starts), list(starts)
        while stack:
            j = stack.pop()
            for i in range(self.n):
                if adj_in[i, j] and i not in seen:
                    seen.add(i); stack.append(i)
        return seen

    def _graph(self):
        A = self.W > 0
        n = self.n
        # Section II: vertex k0 such that every other vertex has a directed path to k0 along
        # (i, j) in E (w_ij > 0): information from k0 reaches every agent.
        self.roots = sorted(k + 1 for k in range(n) if len(self._reach_from([k], A)) == n)
        self.tree = bool(self.roots)
        self.gamma_w = self._gamma(self.W) if self.tree else None
        self.gamma_b = self._gamma(self.B) if self.tree else None
        if self.tree:
            gw, gb = self.gamma_w, self.gamma_b
            self.sigma_S = 1.0 / (1.0 + float(np.sum(gw[:, None] * self.W * self.T)))
            self.sigma_v = 1.0 / (1.0 + float(np.sum(gb[:, None] * self.B * self.T)))
            start = gb @ self.qdot0
            if self.history == "constant":
                start = start + np.einsum("i,ij,j...->...", gb, self.B * self.T, self.qdot0)
            self.vbar_hist = self.sigma_v * start
            self.vbar = self.sigma_v * (gb @ self.qdot0)
        else:
            self.sigma_S = self.sigma_v = None
            self.vbar = self.vbar_hist = None
        if self.leader:
            reached = self._reach_from([], A) | set(np.flatnonzero(self.w0 > 0))
            reached = self._reach_from(sorted(reached), A)
            self.leader_tree = len(reached) == n
            self.unreached = sorted(set(range(1, n + 1)) - {i + 1 for i in reached})
            self.holds = self.leader_tree
            self.target = np.array(self.leader["velocity"], float) if self.leader_tree else None
        else:
            self.holds = self.tree
            self.target = self.vbar_hist if self.tree else None

    def _gamma(self, M):
        """gamma >= 0, sum 1, gamma^T L = 0, exactly (sympy rationals of the file's floats)."""
        n = self.n
        L = sp.zeros(n, n)
        for i in range(n):
            for j in range(n):
                if i != j and M[i, j] > 0:
                    L[i, j] = -sp.Rational(Fraction(M[i, j]))
                    L[i, i] += sp.Rational(Fraction(M[i, j]))
        ns = L.T.nullspace()
        assert len(ns) == 1, f"left null space of dimension {len(ns)} with a spanning tree"
        g = ns[0] / sum(ns[0])
        return np.array([float(x) for x in g])

    # -- characteristic matrices
    def matrix(self, which, p):
        """M(p), shape (len(p), n, n): pI + D + diag(w_0) - W∘e^{-pT} (eq. 15, grounded)."""
        A = self.W if which == "w" else self.B
        a0 = self.w0 if which == "w" else self.b0
        p = np.atleast_1d(np.asarray(p, complex))
        D = A.sum(axis=1) + a0
        with np.errstate(over="ignore", invalid="ignore"):
            M = np.where(A[None] > 0, -A[None] * np.exp(-p[:, None, None] * self.T[None]), 0.0)
        idx = np.arange(self.n)
        M[:, idx, idx] += p[:, None] + D[None]
        return M

    def residual(self, which, lam):
        M = self.matrix(which, lam)[0]
        s = np.linalg.svd(M, compute_uv=False)
        A = self.W if which == "w" else self.B
        scale = abs(lam) + np.abs(A.sum(axis=1)).max() + np.abs(self.w0 if which == "w" else self.b0).max() \
            + np.abs(A * np.exp(-lam.real * self.T)).sum(axis=1).max()
        return s[-1] / max(scale, 1e-300) if s[-1] > 0 else 0.0

    def multiplicity(self, which, z, radius, points=512):
        """Order of det M at ``z``: the winding of det M around a circle of ``radius``."""
        th = np.linspace(0.0, 2 * np.pi, points + 1)
        d = np.linalg.det(self.matrix(which, z + radius * np.exp(1j * th)))
        if np.any(d == 0) or not np.all(np.isfinite(d)):
            return None
        step = np.angle(d[1:] / d[:-1])
        if np.abs(step).max() > 0.5:
            return None
        c = step.sum() / (2 * np.pi)
        return int(round(c)) if abs(c - round(c)) < 0.05 else None

    def box_bound(self, which, a):
        """|Im p| and Re p bounds of roots with Re p >= a (Gershgorin on M(p))."""
        A = self.W if which == "w" else self.B
        a0 = self.w0 if which == "w" else self.b0
        D = A.sum(axis=1) + a0
        rad = (A * np.exp(-a * self.T)).sum(axis=1)
        return float(np.max(D + rad)) + 1.0

    def count(self, which, a, R, max_points=400000):
        """Zeros of det M(p) in the box a < Re p < R, |Im p| < R by the argument principle, or None."""
        corners = [complex(a, -R), complex(R, -R), complex(R, R), complex(a, R), complex(a, -R)]
        Tmax = float(self.T.max()) if self.T.size else 0.0
        total = 0.0
        used = 0
        for z0, z1 in zip(corners[:-1], corners[1:]):
            L = abs(z1 - z0)
            k = int(min(max_points, max(200, L * (Tmax + 1.0) * 8)))
            s = np.linspace(0.0, 1.0, k + 1)
            for _ in range(30):
                z = z0 + (z1 - z0) * s
                d = np.linalg.det(self.matrix(which, z))
                if not np.all(np.isfinite(d)) or np.any(d == 0):
                    return None
                step = np.angle(d[1:] / d[:-1])
                bad = np.abs(step) > 0.4
                if not bad.any():
                    break
                if len(s) > max_points:
                    return None
                mids = (s[:-1][bad] + s[1:][bad]) / 2
                s = np.sort(np.concatenate([s, mids]))
            else:
                return None
            used += len(s)
            total += step.sum()
        c = total / (2 * np.pi)
        if abs(c - round(c)) > 0.05:
            return None
        return int(round(c))


# ------------------------------------------------------------------ running
def run(cmd, path, *extra, timeout=240):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    t0 = time.time()
    p = subprocess.run([sys.executable, "-m", "delaycons", cmd, str(path), "--json", *extra],
                       capture_output=True, text=True, env=env, timeout=timeout, cwd=str(ROOT))
    out = None
    try:
        out = json.loads(p.stdout) if p.stdout.strip() else None
    except json.JSONDecodeError:
        out = "NOT-JSON"
    return p.returncode, out, p.stderr, time.time() - t0


class Findings:
    def __init__(self):
        self.items = []
        self.counts = {}
        self.skips = {}

    def bump(self, key):
        self.counts[key] = self.counts.get(key, 0) + 1

    def skip(self, key):
        self.skips[key] = self.skips.get(key, 0) + 1

    def add(self, path, what):
        self.items.append((str(path), what))
        print(f"  !! {path}: {what}", flush=True)


def close(a, b, rtol=1e-8, atol=1e-12):
    a = np.asarray(a, float); b = np.asarray(b, float)
    return a.shape == b.shape and np.allclose(a, b, rtol=rtol, atol=atol)


def check_contract(F, path, rc, out, err, allowed=(0, 1)):
    if "Traceback" in err:
        F.add(path, f"traceback on stderr: {err.strip().splitlines()[-1]}")
    if out == "NOT-JSON" or out is None:
        F.add(path, f"stdout is not one JSON object (rc {rc}): {err.strip()[:200]}")
        return False
    if rc not in allowed:
        msg = out.get("error", {}).get("message") if isinstance(out, dict) else None
        F.add(path, f"exit {rc} (allowed {allowed}); {msg}")
        return False
    return True


def verify_check(F, path, ref, out, rc):
    F.bump("check")
    if out["spanning_tree"] != ref.tree:
        F.add(path, f"spanning_tree {out['spanning_tree']} != {ref.tree}")
    if list(out["root_agents"]) != ref.roots:
        F.add(path, f"root_agents {out['root_agents']} != {ref.roots}")
    if ref.tree:
        for key, g in (("gamma_w", ref.gamma_w), ("gamma_b", ref.gamma_b)):
            if out[key] is None or not close(out[key], g, 1e-9, 1e-12):
                F.add(path, f"{key} {out[key]} != {g.tolist()}")
        for key, s in (("sigma_S", ref.sigma_S), ("sigma_v", ref.sigma_v)):
            if out[key] is None or not math.isclose(out[key], s, rel_tol=1e-9):
                F.add(path, f"{key} {out[key]} != {s}")
        if out["vbar"] is None or not close(out["vbar"], ref.vbar, 1e-8, 1e-12):
            F.add(path, f"vbar {out['vbar']} != {ref.vbar.tolist()} (eq. 5, zero history)")
        for key in ("lemma1_w", "lemma1_b"):
            if not all(out[key].values()):
                F.add(path, f"{key} not all true with a spanning tree: {out[key]}")
    else:
        if out["gamma_w"] is not None or out["vbar"] is not None:
            F.add(path, f"no spanning tree but gamma_w={out['gamma_w']} vbar={out['vbar']}")
    if ref.leader:
        if out.get("leader_spanning_tree") != ref.leader_tree:
            F.add(path, f"leader_spanning_tree {out.get('leader_spanning_tree')} != {ref.leader_tree}")
        if list(out.get("leader_unreached") or []) != ref.unreached:
            F.add(path, f"leader_unreached {out.get('leader_unreached')} != {ref.unreached}")
        want = ref.target
        got = out["consensus_velocity"]
        if (want is None) != (got is None) or (want is not None and not close(got, want)):
            F.add(path, f"consensus_velocity {got} != {None if want is None else want.tolist()}")
    else:
        # the velocity the robots agree on under the file's history (eq. 5's v̄ for a zero one)
        got = out["consensus_velocity"]
        if ref.tree and (got is None or not close(got, ref.target, 1e-8, 1e-12)):
            F.add(path, f"consensus_velocity {got} != {ref.history}-history target {ref.target.tolist()}")
    if out["conditions_hold"] != ref.holds:
        F.add(path, f"conditions_hold {out['conditions_hold']} != {ref.holds}")
    if rc != (0 if ref.holds else 1):
        F.add(path, f"check exit {rc} but conditions {'hold' if ref.holds else 'fail'}")


def _lambert_ring(w, T, n, k):
    """Roots of (p + w)^n = w^n e^{-npT} by branch: p = -w + W_j(w T ω e^{wT}) / T, ω^n = 1
    (mpmath, so that e^{wT} may be huge), real part descending."""
    mpmath.mp.dps = 40
    out = []
    for r in range(n):
        z = w * T * mpmath.exp(2j * mpmath.pi * r / n) * mpmath.exp(mpmath.mpf(w) * T)
        for br in range(-k - 2, k + 3):
            out.append(complex(mpmath.lambertw(z, br) / T - w))
    out = np.array(out)
    return out[np.argsort(-out.real)]


def _same_root(z, c):
    scale = max(1.0, abs(c))
    return abs(z.imag - c.imag) <= 1e-7 * scale and abs(z.real - c.real) <= 1e-6 * abs(c.real) + 1e-11 * scale


def verify_analyze(F, path, ref, out, rc, k, kind):
    F.bump("analyze")
    grounded = bool(ref.leader)
    for which in ("w", "b"):
        roots = out.get(f"roots_{which}")
        if roots is None:
            F.add(path, f"roots_{which} missing")
            continue
        lam = np.array([complex(r[0], r[1]) for r in roots])
        if len(lam) == 0:
            F.add(path, f"roots_{which} empty")
            continue
        for z in lam:
            if ref.T.size and -z.real * float(ref.T.max()) > 600:
                F.skip("residual: e^{-pT} overflows")
                continue
            res = ref.residual(which, z)
            F.bump("root residual")
            if not res < 1e-7:
                F.add(path, f"root {z:.6g} of {which}: relative sigma_min {res:.2e}")
        # the zero root: present without a leader (L 1 = 0), absent when grounded and reached
        has0 = np.any(np.abs(lam) < 1e-9)
        if not grounded and not has0:
            F.add(path, f"{which}: no zero root reported without a leader")
        if grounded and ref.leader_tree and has0:
            F.add(path, f"{which}: zero root reported though the leader reaches everyone")
        sa = out.get(f"spectral_abscissa_{which}")
        # completeness: the argument principle right of a line between reported real parts
        re = np.unique(np.round(lam.real, 9))
        if len(re) >= 2:
            a = 0.5 * (re[0] + re[1])
            R = ref.box_bound(which, a)
            if R * (float(ref.T.max()) + 1) < 2e5 and np.all(np.abs(lam.real - a) > 1e-6):
                c = ref.count(which, a, max(R, float(lam.real.max()) + 1.0))
                if c is None:
                    F.skip("count unresolved")
                else:
                    F.bump("argument principle")
                    right = lam[lam.real > a]
                    mult = []
                    for z in right:
                        others = np.abs(lam - z)[np.abs(lam - z) > 0]
                        rad = min(1e-3 * max(1.0, abs(z)), 0.3 * others.min() if others.size else 1.0)
                        mult.append(ref.multiplicity(which, z, rad))
                    if any(m_ is None for m_ in mult):
                        F.skip("multiplicity unresolved")
                        mult = [1 if m_ is None else m_ for m_ in mult]
                    mine = int(sum(mult))
                    if any(m_ == 0 for m_ in mult):
                        F.add(path, f"{which}: reported root with no zero of det M inside its circle")
                    if c != mine:
                        F.add(path, f"{which}: {c} roots right of Re p = {a:.6g} (argument principle), "
                                    f"{mine} reported: {lam.round(6).tolist()}")
            else:
                F.skip("count box too large")
        if kind == "ring_uniform" and ref.n >= 2 and not grounded:
            w = float(ref.W[ref.W > 0][0]); T = float(ref.T[ref.T > 0][0])
            cf = _lambert_ring(w, T, ref.n, len(lam))
            F.bump("lambert")
            for z in lam:
                if not any(_same_root(z, c) for c in cf):
                    i = int(np.argmin(np.abs(cf - z)))
                    F.add(path, f"{which}: root {z:.10g} not in the Lambert-W closed form (nearest {cf[i]:.10g})")
            # every closed-form root right of the reported leftmost is reported
            for c in cf[cf.real > lam.real.min() + 1e-9 * max(1.0, abs(lam.real.min()))]:
                if not any(_same_root(z, c) for z in lam):
                    F.add(path, f"{which}: Lambert-W root {c:.10g} missing from the report")
    if ref.holds and not out.get("all_pass"):
        bad = [(c["verdict"], c["claim"], c["detail"][:120]) for c in out["claims"] if c["verdict"] == "FAIL"]
        if bad:
            F.add(path, f"analyze: the paper's claims hold here but analyze says FAIL (rc {rc}): {bad}")
        else:
            F.skip("analyze: INCONCLUSIVE claims")
    if not ref.holds and (out.get("all_pass") or rc == 0):
        F.add(path, f"analyze: conditions fail but all_pass {out.get('all_pass')}, rc {rc}")
    # sigma and v̄ repeated in analyze
    if ref.tree and out.get("sigma_v") is not None and not math.isclose(out["sigma_v"], ref.sigma_v, rel_tol=1e-9):
        F.add(path, f"analyze sigma_v {out['sigma_v']} != {ref.sigma_v}")
    if ref.holds and out.get("vbar_formula") is not None:
        want = ref.target if ref.leader else ref.vbar
        if not close(out["vbar_formula"], want, 1e-8, 1e-12):
            F.add(path, f"analyze vbar_formula {out['vbar_formula']} != {want.tolist()}")


def verify_simulate(F, path, ref, out, rc, outdir, doc):
    F.bump("simulate")
    if out.get("conditions_hold") != ref.holds:
        F.add(path, f"simulate conditions_hold {out.get('conditions_hold')} != {ref.holds}")
    if rc != (0 if ref.holds else 1):
        F.add(path, f"simulate exit {rc} but conditions {'hold' if ref.holds else 'fail'}")
    npz = Path(outdir) / "trajectories.npz"
    if not npz.exists():
        F.add(path, f"simulate wrote no trajectories.npz (rc {rc})")
        return
    d = np.load(npz)
    keys = set(d.files)
    t = d["t"]
    qd = d["qdot"]   # (len t, n, m)
    q = d["q"]
    final = qd[-1]
    if not np.all(np.isfinite(final)):
        F.add(path, "non-finite final velocity with exit status " + str(rc))
        return
    if not close(out["final_velocity"], final, 1e-12, 1e-14):
        F.add(path, "final_velocity in JSON differs from trajectories.npz")
    if ref.target is None:
        F.skip("simulate: conditions fail")
        return
    # settled: over the last 20% of the run the velocities moved less than tol
    i0 = int(0.8 * len(t))
    drift = float(np.abs(qd[i0:] - final[None]).max())
    spread = float(np.abs(final - final.mean(axis=0)).max())
    scale = max(1.0, float(np.abs(ref.qdot0).max()))
    settled = drift < 1e-4 * scale and spread < 1e-4 * scale
    mode = doc["simulation"]["mode"]
    h = doc["simulation"]["sample_period"]
    tol = 1e-6 * scale + 10 * drift
    if mode == "sampled" and not ref.leader:
        # eq. (5)'s sampled form moves by at most h sum gamma_i b_ij |q̇_j(0)| (a read per link
        # before it delivers); constant history likewise by at most one step of each integral
        tol += ref.sigma_v * h * float(np.sum(ref.gamma_b[:, None] * ref.B)) * float(np.abs(ref.qdot0).max())
    err = float(np.abs(final - ref.target[None]).max())
    if settled:
        F.bump("simulate settled")
        print(f"   settled {mode}/{doc['simulation']['history']}: error {err:.2e}, tolerance {tol:.2e}")
        if err > tol:
            F.add(path, f"settled (drift {drift:.1e}, spread {spread:.1e}) at {final.mean(axis=0).tolist()} "
                        f"but the paper predicts {ref.target.tolist()} (error {err:.2e} > {tol:.1e})")
        if ref.leader:
            ql = np.array(ref.leader.get("position", [0.0] * ref.m)) + ref.target * t[-1]
            lerr = float(np.abs(q[-1] - ql[None]).max())
            if lerr > 1e-2 * scale:
                F.add(path, f"leader tracking error {lerr:.2e} at t_end though velocities settled")
        else:
            ps = float((q[-1].max(axis=0) - q[-1].min(axis=0)).max())
            if ps > 1e-2 * scale * max(1, t[-1] * 1e-2):
                F.add(path, f"position spread {ps:.2e} at t_end though velocities settled")
    else:
        F.skip("simulate: not settled")
    pv = out.get("velocity_predicted")
    if pv is not None and mode == "continuous" and not close(pv, ref.target, 1e-7, 1e-12):
        F.add(path, f"velocity_predicted {pv} != paper {ref.target.tolist()}")


def verify_bad(F, path, rc, out, err, words):
    F.bump("bad input")
    if rc != 2:
        F.add(path, f"bad input: exit {rc}, wanted 2; stderr {err.strip()[:200]!r}")
    if "Traceback" in err:
        F.add(path, "bad input: traceback")
    if not (isinstance(out, dict) and set(out) == {"error"}):
        F.add(path, f"bad input: JSON {str(out)[:200]}")
        return
    msg = out["error"].get("message", "")
    if "\n" in msg.strip():
        F.add(path, f"bad input: message of several lines: {msg!r}")
    miss = [w for w in words if w.lower() not in msg.lower()]
    if miss:
        F.add(path, f"bad input: message does not name {miss}: {msg!r}")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--count", type=int, default=30)
    ap.add_argument("--kinds", default=",".join(KINDS + BAD_KINDS))
    ap.add_argument("--keep", default="/tmp/fz/cases")
    ap.add_argument("--roots", type=int, default=6)
    ap.add_argument("--no-simulate", action="store_true")
    ap.add_argument("--simulate-every", type=int, default=3)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    kinds = args.kinds.split(",")
    keep = Path(args.keep); keep.mkdir(parents=True, exist_ok=True)
    F = Findings()
    t_start = time.time()
    for case in range(args.count):
        kind = kinds[case % len(kinds)]
        path = keep / f"s{args.seed}-{case:03d}-{kind}.yaml"
        if kind in BAD_KINDS:
            doc, words = generate_bad(rng, kind)
            path.write_text(yaml.safe_dump(doc, sort_keys=False))
            for cmd in ("check", "analyze"):
                rc, out, err, dt = run(cmd, path)
                verify_bad(F, path, rc, out, err, words)
            print(f"[{case}] {kind}: rc {rc} {str(out)[:150]}", flush=True)
            continue
        doc = generate(rng, kind)
        path.write_text(yaml.safe_dump(doc, sort_keys=False))
        ref = Ref(doc)
        rc, out, err, dt = run("check", path)
        if check_contract(F, path, rc, out, err):
            if "error" in out:
                F.add(path, f"check refused a valid file: {out['error']}")
            else:
                verify_check(F, path, ref, out, rc)
        rc, out, err, dt2 = run("analyze", path, "--roots", str(args.roots))
        if check_contract(F, path, rc, out, err):
            if "error" in out and rc == 1 and out["error"]["kind"].startswith("numerical failure"):
                F.skip(f"analyze: named {out['error']['type']}")
                print("   named failure:", out["error"]["message"][:160])
            elif "error" in out:
                if ref.tree or (ref.leader and ref.leader_tree):
                    F.add(path, f"analyze error: {out['error']}")
                else:
                    F.skip("analyze error without tree")
                    print(f"   analyze error (no tree): {out['error']['message'][:150]}")
            else:
                verify_analyze(F, path, ref, out, rc, args.roots, kind)
        dt3 = 0.0
        if not args.no_simulate and case % args.simulate_every == 0 and kind != "extreme":
            od = Path(tempfile.mkdtemp(prefix="fzsim"))
            shutil.rmtree(od)
            rc, out, err, dt3 = run("simulate", path, "--out", str(od), "--quiet")
            if check_contract(F, path, rc, out, err):
                if "error" in out and out["error"]["type"] == "SimulationDiverged" and rc == 1:
                    F.skip("simulate: named SimulationDiverged")
                    print("   diverged:", out["error"]["message"][:160])
                elif "error" in out:
                    F.add(path, f"simulate error: {out['error']}")
                else:
                    verify_simulate(F, path, ref, out, rc, od, doc)
            shutil.rmtree(od, ignore_errors=True)
        print(f"[{case}] {kind} n={ref.n} m={ref.m} tree={ref.tree} lead={bool(ref.leader)} "
              f"check {dt:.1f}s analyze {dt2:.1f}s sim {dt3:.1f}s", flush=True)
    print(f"\n{args.count} scenarios in {time.time() - t_start:.0f} s; checks: {F.counts}; skipped: {F.skips}")
    print(f"{len(F.items)} findings")
    for p, w in F.items:
        print(f"  {p}: {w}")
    return 1 if F.items else 0


if __name__ == "__main__":
    sys.exit(main())
