# Double integrators following a leader through agent 1 only, with a feedback loop 1 -> 2 -> 4
# -> 1 of long delays (up to 5 s): tracking at about 0.055 /s; W != B.
name: slow-di-leader
agents: 4
dof: 1
edges:
  - {to: 2, from: 1, w: 0.5, b: 0.3, delay: 5.0}
  - {to: 3, from: 2, w: 0.4, b: 0.8, delay: 1.0}
  - {to: 4, from: 2, w: 0.3, b: 0.6, delay: 4.0}
  - {to: 4, from: 3, w: 0.2, b: 0.2, delay: 0.7}
  - {to: 1, from: 4, w: 0.1, b: 0.3, delay: 3.0}
leader:
  position: [0.0]
  velocity: [0.5]
  edges: [{to: 1, w: 0.2, b: 0.4, delay: 2.0}]
initial:
  q: [[0.4], [-0.8], [1.1], [0.2]]
  qdot: [[0.0], [0.3], [-0.2], [0.6]]
model: {kind: double_integrator}
controller: {k: 1.0}
simulation: {sample_period: 0.01, mode: sampled}
