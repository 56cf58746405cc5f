"""The frozen result of a simulation run: trajectories, the settings that produced them and run
statistics, with python-control, pandas and file outputs.

A result holds only what the run computed. Predictions (v̄ of eq. (5), decay rates) and the
comparison of the two live in the verification layer (``reports.verify``).
"""
from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from delaycons.files import OutputFolder

__all__ = ["LinkStatistics", "RUN_FILES", "RUN_KIND", "RunSettings", "RunStatistics", "SimulationResult",
           "check_run_folder"]

#: The files :meth:`SimulationResult.save` writes, as one set (with delaycons.files' manifest.json).
RUN_FILES = frozenset({"trajectories.npz", "trajectories.csv", "summary.json"})
#: What a saved run folder is, in its manifest.
RUN_KIND = "simulation run"


@dataclass(frozen=True)
class RunSettings:
    """How a run was computed.

    Attributes
    ----------
    mode : str
        The stepper ("sampled" or "continuous").
    step : float
        h (s): the sample period, or the RK4 step.
    substeps : int
        Plant RK4 steps per sample (1 in continuous mode).
    duration : float
        Simulated time (s), a whole number of steps.
    history : str
        What links delivered before t = T_ij ("zero" or "constant").
    interpolation : str
        How delayed values were read: "exact" (on stored points), "linear" or "cubic Hermite".
    record_every : int
        Steps between recorded points (the last step is always recorded).
    divergence_bound : float
        |state| or |τ| above it stopped the run.
    protocol : str
        The consensus protocol ("paper").
    seed : int or None
        The seed of the links' random draws (delays, losses), None when the run drew nothing.
    breakpoint_order : int or None
        Continuous mode: the highest order of input breakpoints its steps were split at (2 by
        default: fourth order for any delays); None in sampled mode.
    """

    mode: str
    step: float
    substeps: int
    duration: float
    history: str
    interpolation: str
    record_every: int
    divergence_bound: float
    protocol: str = "paper"
    seed: int | None = None
    breakpoint_order: int | None = None


@dataclass(frozen=True)
class RunStatistics:
    """What a run cost: ``steps`` taken, ``wall_time`` (s, the whole batch), right-hand-side
    evaluations (``rhs_evaluations``, the batch) and ``split_steps`` (continuous mode: steps cut
    at breakpoints)."""

    steps: int
    wall_time: float
    rhs_evaluations: int
    split_steps: int = 0


@dataclass(frozen=True, eq=False)
class LinkStatistics:
    """What the links of one run delivered, per link: the follower links in the network's order,
    then the leader links. Counts cover the samples sent at t_k = k h, k = 0 .. t_end / h.

    Attributes
    ----------
    receiver, sender : (L,) int arrays
        Agent labels (1..n; sender 0 is the leader).
    entry : tuple of str
        The scenario file's entry of each link (``edges[3]``, ``leader.edges[0]``).
    policy : tuple of str
        ``"ideal"`` (the paper's link: a constant delay read as is), ``"latest"`` or ``"buffer"``.
    virtual_delay : (L,) array
        The buffer's delay D (s), NaN without a buffer.
    assumed_delay : (L,) array
        T̂ the compensation term used (s).
    sent, lost, late, discarded : (L,) int arrays
        Samples sent; lost on the way; arrived after their buffer's playback time (so dropped);
        arrived after a newer sample had been used (out of order, so dropped).
    delay_min, delay_mean, delay_max : (L,) arrays
        Transport delays of the samples not lost (s; NaN when every sample was lost).
    age_mean, age_max : (L,) arrays
        How old the sample in use was at the controller's instants, once one had arrived (s):
        the delay the loop actually sees, holds through losses and late samples included.
    first_use : (L,) array
        When the receiver first had a sample (s; NaN if never).
    """

    receiver: np.ndarray
    sender: np.ndarray
    entry: tuple[str, ...]
    policy: tuple[str, ...]
    virtual_delay: np.ndarray
    assumed_delay: np.ndarray
    sent: np.ndarray
    lost: np.ndarray
    late: np.ndarray
    discarded: np.ndarray
    delay_min: np.ndarray
    delay_mean: np.ndarray
    delay_max: np.ndarray
    age_mean: np.ndarray
    age_max: np.ndarray
    first_use: np.ndarray

    def __post_init__(self):
        for name in ("receiver", "sender", "virtual_delay", "assumed_delay", "sent", "lost", "late", "discarded",
                     "delay_min", "delay_mean", "delay_max", "age_mean", "age_max", "first_use"):
            object.__setattr__(self, name, _readonly(np.asarray(getattr(self, name))))

    @property
    def late_fraction(self) -> np.ndarray:
        """(L,) late / (sent - lost): the fraction of arrived samples a buffer dropped."""
        arrived = self.sent - self.lost
        return np.where(arrived > 0, self.late / np.maximum(arrived, 1), 0.0)

    def to_list(self) -> list[dict]:
        """One plain dict per link (labels, counts, delays in s; NaN as None)."""
        def num(x):
            x = float(x)
            return x if math.isfinite(x) else None
        rows = []
        for e in range(self.receiver.size):
            rows.append({"entry": self.entry[e], "to": int(self.receiver[e]), "from": int(self.sender[e]),
                         "policy": self.policy[e], "virtual_delay": num(self.virtual_delay[e]),
                         "assumed_delay": num(self.assumed_delay[e]),
                         "sent": int(self.sent[e]), "lost": int(self.lost[e]), "late": int(self.late[e]),
                         "discarded_out_of_order": int(self.discarded[e]),
                         "delay_min": num(self.delay_min[e]), "delay_mean": num(self.delay_mean[e]),
                         "delay_max": num(self.delay_max[e]), "age_mean": num(self.age_mean[e]),
                         "age_max": num(self.age_max[e]), "first_use": num(self.first_use[e])})
        return rows


def _readonly(a):
    if a is None:
        return None
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """One scenario's trajectories, the settings that produced them and the run's statistics.

    Trajectories, recorded every ``settings.record_every`` steps and at the end (read-only):

    t : (T,) times (s).
    q, qdot : (T, n, m) positions and velocities of agents 1..n (row i - 1 is agent i).
    v : (T, n, m) observer states (eq. 4/21), or None for a protocol without an observer.
    tau : (T, n, m) control torques (eq. 10 / Remark 3); in sampled mode the value held on
        [t, t + h).
    ahat : (T, n, p) parameter estimates (eq. 11), or None when no agent adapts (rows of agents
        that do not adapt are zero).
    leader_q : (T, m) the leader's q_L(t) = q_L(0) + q̇_L t, or None without a leader.
    links : LinkStatistics or None
        What the links delivered, for a run with packet links (time-varying delays, losses,
        buffers; sampled mode); None when every link is the paper's.
    """

    scenario_name: str
    t: np.ndarray
    q: np.ndarray
    qdot: np.ndarray
    v: np.ndarray | None
    tau: np.ndarray
    ahat: np.ndarray | None
    leader_q: np.ndarray | None
    settings: RunSettings
    statistics: RunStatistics
    links: LinkStatistics | None = None

    def __post_init__(self):
        for name in ("t", "q", "qdot", "v", "tau", "ahat", "leader_q"):
            object.__setattr__(self, name, _readonly(getattr(self, name)))

    @property
    def n(self) -> int:
        return int(self.q.shape[1])

    @property
    def dof(self) -> int:
        return int(self.q.shape[2])

    @property
    def final_velocity(self) -> np.ndarray:
        """(n, m) q̇_i at the last recorded time."""
        return self.qdot[-1]

    # ------------------------------------------------------------------ interop
    def _columns(self) -> list[tuple[str, str, np.ndarray]]:
        """(csv name, python-control label, (T,) values) of every recorded signal."""
        cols = []
        blocks = [("q", self.q), ("qdot", self.qdot), ("v", self.v), ("tau", self.tau), ("ahat", self.ahat)]
        blocks = [(name, arr) for name, arr in blocks if arr is not None]
        for name, arr in blocks:
            for i in range(arr.shape[1]):
                for k in range(arr.shape[2]):
                    cols.append((f"{name}_{i + 1}_{k + 1}", f"{name}[{i + 1},{k + 1}]", arr[:, i, k]))
        if self.leader_q is not None:
            for k in range(self.leader_q.shape[1]):
                cols.append((f"qL_{k + 1}", f"qL[{k + 1}]", self.leader_q[:, k]))
        return cols

    def to_timeresponse(self):
        """The run as a python-control ``TimeResponseData`` (time last, as python-control has it).

        Outputs are the positions and velocities ``q[i,k]``, ``qdot[i,k]`` (agent label i,
        coordinate k) and, with a leader, ``qL[k]``; states are q, q̇, v and â; inputs the
        torques ``tau[i,k]``. Shapes: outputs (n_outputs, T), states (n_states, T), inputs
        (n m, T).
        """
        import control

        def stack(arr):
            return arr.reshape(arr.shape[0], -1).T

        def labels(name, arr):
            return [f"{name}[{i + 1},{k + 1}]" for i in range(arr.shape[1]) for k in range(arr.shape[2])]

        outputs = [stack(self.q), stack(self.qdot)]
        out_labels = labels("q", self.q) + labels("qdot", self.qdot)
        if self.leader_q is not None:
            outputs.append(self.leader_q.T)
            out_labels += [f"qL[{k + 1}]" for k in range(self.leader_q.shape[1])]
        states, st_labels = [], []
        for name, arr in (("q", self.q), ("qdot", self.qdot), ("v", self.v), ("ahat", self.ahat)):
            if arr is not None:
                states.append(stack(arr))
                st_labels += labels(name, arr)
        return control.TimeResponseData(
            np.array(self.t), np.vstack(outputs), states=np.vstack(states), inputs=stack(self.tau),
            output_labels=out_labels, state_labels=st_labels, input_labels=labels("tau", self.tau),
            sysname=self.scenario_name, title=f"{self.scenario_name} ({self.settings.mode} run)")

    def to_dataframe(self):
        """The trajectories as a pandas DataFrame, one row per recorded time, the columns of
        ``trajectories.csv`` (``t``, ``q_i_k``, ``qdot_i_k``, ``v_i_k``, ``tau_i_k``, ``ahat_i_k``,
        ``qL_k``). Needs pandas: ``pip install 'delaycons[tables]'``."""
        try:
            import pandas as pd
        except ImportError:
            raise ImportError("SimulationResult.to_dataframe needs pandas; install it with "
                              "pip install 'delaycons[tables]'") from None
        data = {"t": np.array(self.t)}
        data.update({name: np.array(values) for name, _, values in self._columns()})
        return pd.DataFrame(data)

    def summary(self) -> dict:
        """What produced the run and where it ended, as plain JSON values."""
        return {"scenario": self.scenario_name, "agents": self.n, "dof": self.dof,
                "settings": asdict(self.settings), "statistics": asdict(self.statistics),
                "t_end": float(self.t[-1]), "recorded_points": int(self.t.size),
                "final_velocity": self.final_velocity.tolist(),
                "final_observer": None if self.v is None else self.v[-1].tolist(),
                **({} if self.links is None else {"links": self.links.to_list()})}

    def save(self, directory, *, force: bool = False, summary: dict | None = None) -> list[Path]:
        """Write ``trajectories.npz``, ``trajectories.csv`` and ``summary.json`` (and the
        ``manifest.json`` of :mod:`delaycons.files`) into ``directory`` as one set.

        The set is written into a hidden sibling folder and swapped in by renaming, so an
        interrupted save (even kill -9) leaves either the earlier set or the new one, never a
        mix; the files get the user's umask (:class:`delaycons.files.OutputFolder`).

        Parameters
        ----------
        directory : path
            A new or empty folder, or (with ``force``) one holding exactly an earlier run's files
            as its manifest lists them.
        force : bool
            Replace an earlier run.
        summary : dict, optional
            Extra JSON-able entries for summary.json (e.g. the verification's comparison of the
            run with the predictions); they are added to :meth:`summary`'s.

        Returns
        -------
        list of Path: the three files written.

        Raises
        ------
        delaycons.files.OutputFolderError
            ``directory`` holds an earlier run and ``force`` is false, holds anything else, is a
            file or a link, or cannot be written.
        """
        target = Path(directory)
        out = check_run_folder(target, force=force)
        building = out.open()
        try:
            self._write_set(building, summary)
            out.commit()                              # re-checks the target right before the swap
        except BaseException:
            out.discard()
            raise
        return [target / name for name in sorted(RUN_FILES)]

    def _write_set(self, folder: Path, extra: dict | None) -> None:
        arrays = {name: arr for name, arr in (("t", self.t), ("q", self.q), ("qdot", self.qdot), ("v", self.v),
                                               ("tau", self.tau), ("ahat", self.ahat), ("leader_q", self.leader_q))
                  if arr is not None}
        with open(folder / "trajectories.npz", "wb") as fh:
            np.savez_compressed(fh, **arrays)
        cols = self._columns()
        header = ",".join(["t"] + [name for name, _, _ in cols])
        table = np.column_stack([self.t] + [values for _, _, values in cols])
        np.savetxt(folder / "trajectories.csv", table, delimiter=",", header=header, comments="", fmt="%.10g")
        doc = self.summary()
        if extra:
            doc.update(extra)
        (folder / "summary.json").write_text(json.dumps(_plain(doc), indent=2, allow_nan=False) + "\n",
                                             encoding="utf-8")


def _plain(value):
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        value = float(value)
        return value if math.isfinite(value) else None
    return value


def check_run_folder(directory, *, force: bool = False) -> OutputFolder:
    """The output folder :meth:`SimulationResult.save` writes, checked now: a new or empty folder,
    or (with ``force``) one holding exactly an earlier run (by its manifest). Lets a caller
    refuse before the work; raises :class:`delaycons.files.OutputFolderError`."""
    return OutputFolder(directory, kind=RUN_KIND, force=force, replace_existing=False)
