# Built-in delaycons scenario: the simulation of Section V of Wang & Cheng,
# "Second-Order Consensus of Networked Mechanical Systems With Communication Delays".
#
# RECONSTRUCTED, not taken from the paper: the paper's Fig. 1 (the graph) is missing from
# its source and its robot parameters are 'not listed for saving space'. What the text fixes
# is kept exactly: six 2-DOF planar arms without gravity, w_ij = 1.0, b_ij = 1.5 and
# T_ij = 0.5 s on every link, K = 40 I, Gamma = 2 I, ahat(0) = 0, 5 ms sampling, and (with
# the leader) links 0 -> 1 and 0 -> 5 with w = 1.0, b = 1.5, T = 0.5 s, q_L(0) = [0.5, 0.5],
# qdot_L = [1.5, 2.0]. The digraph below is one consistent with that text: agents 1, 2, 3 form
# a directed ring (the roots), 4 and 5 listen to each other and to the ring, 6 listens to 2
# and 5. The initial velocities are chosen so that eq. (5) gives the paper's
# vbar = [0.4286, -0.2857] = [3/7, -2/7]: gamma = 1/3 on the roots, sigma = 1/(1 + 0.75) = 4/7,
# and qdot_1 + qdot_2 + qdot_3 = [2.25, -1.5]. The arms' link data are plausible, made up.
name: paper-leaderless
description: Section V without a leader (Theorem 1, Figs. 2-3)
agents:
  - model: {links: {m1: 1.2, m2: 0.9, l1: 0.5, lc1: 0.25, lc2: 0.22, I1: 0.03, I2: 0.02}}
  - model: {links: {m1: 1.5, m2: 1.1, l1: 0.55, lc1: 0.27, lc2: 0.25, I1: 0.04, I2: 0.025}}
  - model: {links: {m1: 1.0, m2: 0.8, l1: 0.45, lc1: 0.22, lc2: 0.2, I1: 0.025, I2: 0.015}}
  - model: {links: {m1: 1.8, m2: 1.3, l1: 0.6, lc1: 0.3, lc2: 0.28, I1: 0.055, I2: 0.035}}
  - model: {links: {m1: 1.35, m2: 1.0, l1: 0.52, lc1: 0.26, lc2: 0.24, I1: 0.035, I2: 0.022}}
  - model: {links: {m1: 1.65, m2: 1.2, l1: 0.58, lc1: 0.29, lc2: 0.26, I1: 0.048, I2: 0.03}}
dof: 2
edges:                    # agent `to` receives from agent `from`
  - {to: 1, from: 3, w: 1.0, b: 1.5, delay: 0.5}
  - {to: 2, from: 1, w: 1.0, b: 1.5, delay: 0.5}
  - {to: 3, from: 2, w: 1.0, b: 1.5, delay: 0.5}
  - {to: 4, from: 3, w: 1.0, b: 1.5, delay: 0.5}
  - {to: 4, from: 5, w: 1.0, b: 1.5, delay: 0.5}
  - {to: 5, from: 4, w: 1.0, b: 1.5, delay: 0.5}
  - {to: 6, from: 5, w: 1.0, b: 1.5, delay: 0.5}
  - {to: 6, from: 2, w: 1.0, b: 1.5, delay: 0.5}
initial:
  q: [[0.8, -0.4], [-0.6, 0.9], [0.3, 0.5], [-1.0, -0.7], [1.2, 0.2], [-0.2, -1.1]]
  qdot: [[1.0, -0.5], [0.5, -1.0], [0.75, 0.0], [-0.5, 0.8], [0.3, 0.4], [-1.0, 0.2]]
model: {kind: planar2, gravity: 0.0}
controller: {K: 40.0, Gamma: 2.0, ahat0: 0.0}
simulation: {duration: 40.0, sample_period: 0.005, mode: sampled, history: zero}
