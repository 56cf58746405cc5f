# Planar arms on a 3-ring of weak links (0.05-0.07) with two followers: positions agree at about
# 0.09 /s; W != B, delays 0.5-3 s.
name: slow-arms-leaderless
agents:
  - model: {links: {m1: 1.5, m2: 0.8, l1: 0.6, lc1: 0.3, lc2: 0.3, I1: 0.3, I2: 0.25}}
  - model: {links: {m1: 1.8, m2: 0.96, l1: 0.6, lc1: 0.3, lc2: 0.3, I1: 0.36, I2: 0.3}}
  - model: {links: {m1: 1.35, m2: 0.72, l1: 0.6, lc1: 0.3, lc2: 0.3, I1: 0.27, I2: 0.225}}
  - model: {links: {m1: 2.1, m2: 1.12, l1: 0.6, lc1: 0.3, lc2: 0.3, I1: 0.42, I2: 0.35}}
  - model: {links: {m1: 1.65, m2: 0.88, l1: 0.6, lc1: 0.3, lc2: 0.3, I1: 0.33, I2: 0.275}}
dof: 2
edges:
  - {to: 1, from: 2, w: 0.05, b: 0.3, delay: 0.5}
  - {to: 2, from: 3, w: 0.06, b: 0.2, delay: 1.0}
  - {to: 3, from: 1, w: 0.07, b: 0.25, delay: 0.8}
  - {to: 4, from: 1, w: 0.8, b: 0.5, delay: 3.0}
  - {to: 5, from: 4, w: 0.6, b: 1.2, delay: 2.0}
  - {to: 5, from: 3, w: 0.3, b: 0.4, delay: 2.5}
initial:
  q: [[0.8, -0.4], [-0.6, 0.9], [0.3, 0.5], [-1.0, -0.7], [1.2, 0.2]]
  qdot: [[0.5, -0.3], [0.2, -0.4], [-0.3, 0.6], [0.3, 0.2], [-0.6, 0.1]]
model: {kind: planar2, gravity: 0.0}
controller: {K: 40.0, Gamma: 2.0, ahat0: 0.0}
simulation: {sample_period: 0.005, mode: sampled}
