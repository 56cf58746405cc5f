"""Pure computation on the network: graph conditions (Lemma 1), gamma and sigma, G(p), roots,
certificates and frequency sweeps. No file I/O and no plotting here."""
from .graph import (GraphCheck, LeaderCheck, Lemma1, SpanningTree, check_network,
                    consensus_gamma, leader_check, lemma1, sigma, spanning_tree, vbar)
from .network import Leader, Network, NetworkError, make_leader

__all__ = ["GraphCheck", "Leader", "LeaderCheck", "Lemma1", "Network", "NetworkError",
           "SpanningTree", "check_network", "consensus_gamma", "leader_check", "lemma1",
           "make_leader", "sigma", "spanning_tree", "vbar"]
