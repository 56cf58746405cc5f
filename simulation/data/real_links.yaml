# Built-in delaycons scenario: the network of the paper's Section V (as reconstructed in
# paper-leaderless: six 2-DOF planar arms, K = 40 I, Gamma = 2 I, 5 ms sampling) on real links.
#
# NOT from the paper: the paper assumes constant, exactly known delays and, in Remark 1, proposes
# time-stamping (hold each sample until a fixed virtual delay has passed) when they are not.
# Here every link delivers samples whose delays vary: independent uniform draws on some links,
# a slow sinusoid on others, and some links lose 5-10 % of their samples. Each receiver uses the
# newest sample that has arrived (policy latest), and eq. (6) compensates with each link's mean
# delay (the default assumed delay of an unbuffered time-varying link). The report's section
# "Real links" runs the same draws (seed 14) twice more: every link buffered at its largest
# delay (Remark 1: every delay constant and known again) and every link unbuffered, and shows
# what each choice costs: the buffered run must reach eq. (5)'s v̄ with the virtual delays and
# position consensus; the unbuffered one has no closed form and its bias is measured.
# Weights: w_ij = 1.0, b_ij = 1.5 as in the paper.
name: real-links
description: Section V's network on time-varying, lossy links (uniform and sinusoidal delays, 5-10% loss), latest-sample receivers
agents:
  - model: {links: {m1: 1.5, m2: 0.8, l1: 0.6, lc1: 0.3, lc2: 0.3, I1: 0.3, I2: 0.25}}
  - model: {links: {m1: 1.8, m2: 0.96, l1: 0.6, lc1: 0.3, lc2: 0.3, I1: 0.36, I2: 0.3}}
  - model: {links: {m1: 1.35, m2: 0.72, l1: 0.6, lc1: 0.3, lc2: 0.3, I1: 0.27, I2: 0.225}}
  - model: {links: {m1: 2.1, m2: 1.12, l1: 0.6, lc1: 0.3, lc2: 0.3, I1: 0.42, I2: 0.35}}
  - model: {links: {m1: 1.65, m2: 0.88, l1: 0.6, lc1: 0.3, lc2: 0.3, I1: 0.33, I2: 0.275}}
  - model: {links: {m1: 1.95, m2: 1.04, l1: 0.6, lc1: 0.3, lc2: 0.3, I1: 0.39, I2: 0.325}}
dof: 2
seed: 14
receiver: {policy: latest}
edges:                    # agent `to` receives from agent `from`
  - {to: 1, from: 2, w: 1.0, b: 1.5, delay: {kind: uniform, min: 0.2, max: 0.6}, loss: 0.1}
  - {to: 2, from: 1, w: 1.0, b: 1.5, delay: {kind: uniform, min: 0.2, max: 0.6}, loss: 0.1}
  - {to: 3, from: 1, w: 1.0, b: 1.5, delay: {kind: sinusoid, mean: 0.5, amplitude: 0.2, period: 6.0}}
  - {to: 3, from: 2, w: 1.0, b: 1.5, delay: {kind: uniform, min: 0.3, max: 0.7}, loss: 0.05}
  - {to: 4, from: 2, w: 1.0, b: 1.5, delay: {kind: sinusoid, mean: 0.4, amplitude: 0.15, period: 4.0}, loss: 0.05}
  - {to: 5, from: 3, w: 1.0, b: 1.5, delay: {kind: uniform, min: 0.1, max: 0.5}}
  - {to: 6, from: 4, w: 1.0, b: 1.5, delay: {kind: uniform, min: 0.25, max: 0.55}, loss: 0.1}
  - {to: 6, from: 5, w: 1.0, b: 1.5, delay: 0.5, loss: 0.05}
initial:
  q: [[0.8, -0.4], [-0.6, 0.9], [0.3, 0.5], [-1.0, -0.7], [1.2, 0.2], [-0.2, -1.1]]
  qdot: [[1.05, -0.35], [0.45, -0.65], [-0.5, 0.8], [0.3, 0.4], [-1.0, 0.2], [0.2, 0.1]]
model: {kind: planar2, gravity: 0.0}
controller: {K: 40.0, Gamma: 2.0, ahat0: 0.0}
simulation: {duration: 40.0, sample_period: 0.005, mode: sampled, history: zero}
