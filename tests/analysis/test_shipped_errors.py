"""Named failures raised in a pool worker reach the parent whole.

An error whose constructor takes other arguments than its message unpickled by calling it with
the message alone, which failed in the pool's result thread and broke the pool: a chart's
CrossingRefinementError in a worker ended in BrokenProcessPool (an internal error) instead of
its one-line named failure."""
import pickle
from concurrent.futures import ProcessPoolExecutor

import pytest

from delaycons.analysis.frequency import ExtrapolationFailed
from delaycons.analysis.margins import CrossingRefinementError
from delaycons.analysis.spectrum.contour import OnRootError
from delaycons.analysis.spectrum.krylov import CoverError
from delaycons.analysis.spectrum.locate import TooManyRoots
from delaycons.analysis.spectrum.refine import RootRefinementError
from delaycons.analysis.spectrum.roots import SpectrumIncompleteError

ERRORS = [ExtrapolationFailed(1e-3, 1e-8, 1e-4), CrossingRefinementError(2.35, 1.29, 0.055), OnRootError(0.5 + 1j),
          CoverError(-1.0, 3.0, 10.0, 40), TooManyRoots(-2.0, 900), RootRefinementError(1 + 2j, 1.1 + 2j, 1e-3, 50),
          SpectrumIncompleteError(-3.0, 12, 10, "block 2")]


@pytest.mark.parametrize("error", ERRORS, ids=lambda e: type(e).__name__)
def test_a_named_error_survives_pickling(error):
    back = pickle.loads(pickle.dumps(error))
    assert type(back) is type(error) and str(back) == str(error) and back.args == error.args
    assert vars(back) == vars(error)


def _raise(index):
    raise ERRORS[index]


def test_a_named_error_crosses_a_process_pool():
    with ProcessPoolExecutor(max_workers=1) as pool:
        future = pool.submit(_raise, 1)
        with pytest.raises(CrossingRefinementError, match="did not refine") as info:
            future.result(timeout=60)
    assert info.value.omega == 1.29
