"""Scenarios shared by the simulation tests (a module, not a test file: pytest does not collect it)."""
import numpy as np

from delaycons.analysis.network import Network
from delaycons.simulation import ControllerSettings, DoubleIntegrator, Planar2Arm, Scenario, SimulationSettings

#: eq. (5) for the reconstructed paper graph = the paper's printed v̄ = [0.4286, -0.2857] (Section V)
VBAR_PAPER = np.array([3.0, -2.0]) / 7.0

#: The off-grid delays of the continuous-mode regression (s): none is a multiple of 5 ms.
OFF_GRID_DELAYS = (0.33339, 0.77791, 1.22243, 0.500085, 2.2226, 0.277825, 0.88904, 1.66695)


def di_ring_scenario(*, delays=(0.2, 0.4, 0.2, 0.4), k=1.0, duration=3.0, h=0.05, mode="continuous"):
    """Four double integrators (Remark 3, m = 2): ring 1<-4<-3<-2<-1 plus link 3 <- 1."""
    edges = [(1, 4, 1.0, 1.5, delays[0]), (2, 1, 0.8, 1.2, delays[1]), (3, 2, 1.2, 1.0, delays[2]),
             (4, 3, 1.0, 0.7, delays[3]), (3, 1, 0.5, 0.9, delays[0])]
    net = Network.from_edges(4, edges, dof=2)
    q0 = np.array([[0.3, -0.2], [1.0, 0.5], [-0.4, 0.1], [0.2, 0.8]])
    qd0 = np.array([[0.5, 0.1], [-0.2, 0.3], [0.1, -0.4], [0.6, 0.2]])
    return Scenario(network=net, models=tuple(DoubleIntegrator() for _ in range(4)), q0=q0, qdot0=qd0,
                    controller=ControllerSettings(k=k),
                    simulation=SimulationSettings(duration=duration, sample_period=h, mode=mode), name="di-ring")


def off_grid_scenario(*, duration=10.0, h=0.005):
    """Five double integrators (m = 2) on a strongly connected digraph with W != B and the
    delays :data:`OFF_GRID_DELAYS` (the graph and weights are ours), continuous mode."""
    d = OFF_GRID_DELAYS
    edges = [(1, 2, 1.0, 1.5, d[0]), (2, 3, 0.8, 0.6, d[1]), (3, 1, 1.2, 1.0, d[2]), (4, 1, 0.7, 1.3, d[3]),
             (4, 3, 0.5, 0.4, d[4]), (5, 4, 1.1, 0.9, d[5]), (5, 2, 0.6, 1.2, d[6]), (3, 5, 0.9, 0.7, d[7])]
    net = Network.from_edges(5, edges, dof=2, name="off-grid")
    q0 = np.array([[0.3, -0.2], [1.0, 0.5], [-0.4, 0.1], [0.2, 0.8], [-0.7, -0.3]])
    qd0 = np.array([[0.5, 0.1], [-0.2, 0.3], [0.1, -0.4], [0.6, 0.2], [-0.3, 0.5]])
    return Scenario(network=net, models=tuple(DoubleIntegrator() for _ in range(5)), q0=q0, qdot0=qd0,
                    simulation=SimulationSettings(duration=duration, sample_period=h, mode="continuous"),
                    name="off-grid")


def light_arms():
    """Arms of about a tenth of the shipped inertia (lambda_min(M) ~ 0.013 kg m^2)."""
    return tuple(Planar2Arm.from_links(m1=1.0 * f, m2=0.8 * f, l1=0.45, lc1=0.22, lc2=0.2, I1=0.025 * f,
                                       I2=0.015 * f) for f in (1.0, 1.2, 0.9, 1.4, 1.1, 1.3))
