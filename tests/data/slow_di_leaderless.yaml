# Double integrators (Remark 3) on a digraph with a slow root pair: agents 1 and 2 exchange with
# weights 0.02 and 0.03, so positions agree at about 0.05 /s; W != B, delays 0.3-5 s.
name: slow-di-leaderless
agents: 6
dof: 1
edges:
  - {to: 1, from: 2, w: 0.02, b: 0.05, delay: 0.3}
  - {to: 2, from: 1, w: 0.03, b: 0.04, delay: 0.5}
  - {to: 3, from: 1, w: 0.3, b: 0.6, delay: 1.5}
  - {to: 3, from: 2, w: 0.2, b: 0.1, delay: 2.5}
  - {to: 4, from: 3, w: 0.5, b: 0.3, delay: 0.8}
  - {to: 5, from: 4, w: 0.4, b: 0.9, delay: 3.5}
  - {to: 6, from: 5, w: 0.6, b: 0.5, delay: 1.2}
  - {to: 6, from: 2, w: 0.1, b: 0.4, delay: 5.0}
initial:
  q: [[0.5], [-1.0], [0.3], [1.2], [-0.4], [0.8]]
  qdot: [[0.6], [-0.2], [0.4], [0.0], [1.0], [-0.5]]
model: {kind: double_integrator}
controller: {k: 0.8}
simulation: {sample_period: 0.01, mode: sampled}
