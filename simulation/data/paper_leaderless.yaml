# Built-in delaycons scenario: the simulation of Section V of Wang & Cheng,
# "Second-Order Consensus of Networked Mechanical Systems With Communication Delays".
#
# RECONSTRUCTED, not taken from the paper: the paper's Fig. 1 (the graph) is missing from its
# source and its robot parameters are 'not listed for saving space'. What the text fixes is kept
# exactly: six 2-DOF planar arms without gravity, w_ij = 1.0, b_ij = 1.5 and T_ij = 0.5 s on every
# link, K = 40 I, Gamma = 2 I, ahat(0) = 0, 5 ms sampling and, with the leader, links 0 -> 1 and
# 0 -> 5 with w = 1.0, b = 1.5, T = 0.5 s, q_L(0) = [0.5, 0.5], qdot_L = [1.5, 2.0].
# The digraph is one consistent with that text: agents 1 and 2 listen to each other (the roots),
# 3 listens to both, 4 to 2, 5 to 3, 6 to 4 and 5. Initial velocities are chosen so that eq. (5)
# gives the paper's vbar = [0.4286, -0.2857] = [3/7, -2/7]: gamma = 1/2 on the roots, sigma_v =
# 1/(1 + 1.5 * 0.5) = 4/7, so qdot_1 + qdot_2 = 2 * (7/4) * vbar = [1.5, -1.0].
# The arms are made up but physically consistent: m1 = 1.5 f, m2 = 0.8 f kg, l1 = 0.6 m,
# lc1 = lc2 = 0.3 m, I1 = 0.3 f, I2 = 0.25 f kg m^2 (link inertia plus the reflected rotor
# inertia of a geared joint), f = 1.0, 1.2, 0.9, 1.4, 1.1, 1.3 (non-identical, as in the paper).
# Why these: K = 40 with a 5 ms zero-order hold needs h K < 2 lambda_min(M) (lighter arms diverge),
# and a small m2 l1 lc2 keeps the slowly-excited Coriolis parameters' adaptation transient small
# enough for the velocities to settle within 1e-3 of vbar in the 40 s run.
name: paper-leaderless
description: Section V without a leader (Theorem 1, Figs. 2-3)
agents:
  - model: {links: {m1: 1.5, m2: 0.8, l1: 0.6, lc1: 0.3, lc2: 0.3, I1: 0.3, I2: 0.25}}
  - model: {links: {m1: 1.8, m2: 0.96, l1: 0.6, lc1: 0.3, lc2: 0.3, I1: 0.36, I2: 0.3}}
  - model: {links: {m1: 1.35, m2: 0.72, l1: 0.6, lc1: 0.3, lc2: 0.3, I1: 0.27, I2: 0.225}}
  - model: {links: {m1: 2.1, m2: 1.12, l1: 0.6, lc1: 0.3, lc2: 0.3, I1: 0.42, I2: 0.35}}
  - model: {links: {m1: 1.65, m2: 0.88, l1: 0.6, lc1: 0.3, lc2: 0.3, I1: 0.33, I2: 0.275}}
  - model: {links: {m1: 1.95, m2: 1.04, l1: 0.6, lc1: 0.3, lc2: 0.3, I1: 0.39, I2: 0.325}}
dof: 2
edges:                    # agent `to` receives from agent `from`
  - {to: 1, from: 2, w: 1.0, b: 1.5, delay: 0.5}
  - {to: 2, from: 1, w: 1.0, b: 1.5, delay: 0.5}
  - {to: 3, from: 1, w: 1.0, b: 1.5, delay: 0.5}
  - {to: 3, from: 2, w: 1.0, b: 1.5, delay: 0.5}
  - {to: 4, from: 2, w: 1.0, b: 1.5, delay: 0.5}
  - {to: 5, from: 3, w: 1.0, b: 1.5, delay: 0.5}
  - {to: 6, from: 4, w: 1.0, b: 1.5, delay: 0.5}
  - {to: 6, from: 5, w: 1.0, b: 1.5, delay: 0.5}
initial:
  q: [[0.8, -0.4], [-0.6, 0.9], [0.3, 0.5], [-1.0, -0.7], [1.2, 0.2], [-0.2, -1.1]]
  qdot: [[1.05, -0.35], [0.45, -0.65], [-0.5, 0.8], [0.3, 0.4], [-1.0, 0.2], [0.2, 0.1]]
model: {kind: planar2, gravity: 0.0}
controller: {K: 40.0, Gamma: 2.0, ahat0: 0.0}
simulation: {duration: 40.0, sample_period: 0.005, mode: sampled, history: zero}
