# A user's edit of the paper-leader template (exported with `delaycons scenarios paper-leader`):
# five arms instead of six, heterogeneous delays 0.2-1.2 s, observer weights b != w, and the
# leader feeding agent 2 only. The leader reaches every agent (2 -> 1, 3; 1 -> 4; 3 -> 5), so
# Corollaries 1-2 apply; the slowest linear mode (positions, W) decays at about 0.20 /s.
name: five-arms-leader
description: paper-leader edited to 5 arms, delays 0.2-1.2 s, b != w, leader feeding agent 2
agents:
  - model: {links: {m1: 1.5, m2: 0.8, l1: 0.6, lc1: 0.3, lc2: 0.3, I1: 0.3, I2: 0.25}}
  - model: {links: {m1: 1.8, m2: 0.96, l1: 0.6, lc1: 0.3, lc2: 0.3, I1: 0.36, I2: 0.3}}
  - model: {links: {m1: 1.35, m2: 0.72, l1: 0.6, lc1: 0.3, lc2: 0.3, I1: 0.27, I2: 0.225}}
  - model: {links: {m1: 2.1, m2: 1.12, l1: 0.6, lc1: 0.3, lc2: 0.3, I1: 0.42, I2: 0.35}}
  - model: {links: {m1: 1.65, m2: 0.88, l1: 0.6, lc1: 0.3, lc2: 0.3, I1: 0.33, I2: 0.275}}
dof: 2
edges:
  - {to: 1, from: 2, w: 1.0, b: 1.5, delay: 0.2}
  - {to: 2, from: 1, w: 0.8, b: 1.2, delay: 0.7}
  - {to: 3, from: 2, w: 1.2, b: 0.6, delay: 1.2}
  - {to: 4, from: 1, w: 0.5, b: 1.0, delay: 0.45}
  - {to: 4, from: 3, w: 0.9, b: 0.4, delay: 0.9}
  - {to: 5, from: 3, w: 0.7, b: 1.6, delay: 0.35}
  - {to: 5, from: 4, w: 1.1, b: 0.8, delay: 1.05}
leader:
  position: [0.5, 0.5]
  velocity: [1.5, 2.0]
  edges:
    - {to: 2, w: 0.6, b: 1.5, delay: 0.6}
initial:
  q: [[0.8, -0.4], [-0.6, 0.9], [0.3, 0.5], [-1.0, -0.7], [1.2, 0.2]]
  qdot: [[1.05, -0.35], [0.45, -0.65], [-0.5, 0.8], [0.3, 0.4], [-1.0, 0.2]]
model: {kind: planar2, gravity: 0.0}
controller: {K: 40.0, Gamma: 2.0, ahat0: 0.0}
simulation: {sample_period: 0.005, mode: sampled, history: zero}
