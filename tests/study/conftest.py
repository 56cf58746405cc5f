"""Small study files shared by the study tests: a 4-agent base with random delays per task."""
import textwrap

import pytest

from delaycons.reports.study import open_executor, read_study, run_study

NETWORK = """\
agents: 4
dof: 2
edges:
  - {to: 1, from: 2, w: 1.0, b: 1.5, delay: 0.5}
  - {to: 2, from: 1, w: 1.2, b: 1.0, delay: 0.5}
  - {to: 3, from: 1, w: 0.8, b: 1.5, delay: 0.3}
  - {to: 3, from: 4, w: 0.5, b: 0.7, delay: 0.3}
  - {to: 4, from: 2, w: 1.0, b: 1.2, delay: 0.2}
  - {to: 4, from: 3, w: 0.6, b: 0.9, delay: 0.2}
initial:
  qdot: [[1.0, 0.0], [0.0, 1.0], [0.5, 0.5], [-1.0, 0.2]]
simulation: {duration: 4.0}
"""

#: a 3 x 3 grid x 2 seeds, every delay drawn per task, everything computed
GRID_STUDY = """\
base: network.yaml
randomize: {delay: [0.1, 0.6], delay_step: 0.005}
axes:
  delay_scale: [0.5, 1.0, 2.0]
  gain: [0.5, 1.0, 2.0]
seeds: 2
seed: 7
compute: all
analyze: {roots: 4}
"""


@pytest.fixture(scope="session")
def network_text():
    """The 4-agent base scenario (NETWORK), for fixtures wider than one test."""
    return NETWORK


@pytest.fixture
def study_dir(tmp_path):
    """A folder with network.yaml; ``write(name, text)`` adds a study file and returns its path."""
    (tmp_path / "network.yaml").write_text(NETWORK)

    def write(name, text):
        path = tmp_path / name
        path.write_text(textwrap.dedent(text))
        return path
    write.folder = tmp_path
    return write


def _run_local(spec, out, workers=1):
    with open_executor("local", workers=workers) as (executor, engine):
        return run_study(spec, out, executor=executor, engine=engine, figures=False)


@pytest.fixture
def run_local():
    """``run_local(spec, out, workers=1)``: run a study on a local pool, without figures."""
    return _run_local


@pytest.fixture(scope="session")
def reference(tmp_path_factory):
    """The grid study run once on one local worker: (study path, its results.csv bytes, the run)."""
    folder = tmp_path_factory.mktemp("ref")
    (folder / "network.yaml").write_text(NETWORK)
    path = folder / "grid.yaml"
    path.write_text(GRID_STUDY)
    run = _run_local(read_study(path), folder / "one")
    return path, (folder / "one" / "results.csv").read_bytes(), run
