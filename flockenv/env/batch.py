"""Lock-step physics for several flock envs: one :class:`~flockenv.sim.BatchSimulation` call.

:class:`LockstepPhysics` gives each :class:`~flockenv.env.flock.FlockParallelEnv`
of a collector (:class:`flockenv.wrappers.sb3.FlockVecEnv`) a
:class:`LockstepFlock` as its ``env.sim``: a view of its flock in a shared batch.
Per vector step the collector sets every flock's speed forces and calls
:meth:`LockstepPhysics.advance`, which steps all flocks in one kernel call; then
each env runs its own ``step_array`` unchanged. Inside it, ``sim.step(substeps)``
only hands over the result of the batched step (or its instability error), and
the observations, rewards, ``xi`` refreshes and infos are the env's own code
reading the view. Since every flock of a batch is bitwise the flock stepped alone
(:mod:`flockenv.sim.batch`), the env's outputs are bitwise those of the per-env path.

Episode resets stay the env's own (``reset_array`` builds a ``Simulation``);
:meth:`LockstepPhysics.attach` then moves that state into the batch and installs
the view.

Vectorised bookkeeping (:class:`LockstepBookkeeping`): running each env's
``step_array`` after the batched physics costs a few tens of microseconds of
Python per flock, more than the physics of a small flock. The bookkeeping instead
does the env's post-physics part -- step and ``xi``-age counters, truncation,
speeds, group speed and polarisation, moving averages, neighbour features,
observations, team rewards -- for all flocks at once: one numba pass over the
shared buffer (:func:`observe_flocks`) writes the stacked ``(sum N, k)``
observations, and NumPy over per-flock arrays gives the rewards and the team
infos. Every value is computed with the env's own expressions in the env's order
(per-flock means of bird arrays with NumPy's own row means, which are bitwise its
1-D means), so the outputs are bitwise those of ``step_array``; the tests compare
them over many steps, episode ends and ``xi`` refreshes. ``xi`` itself is
refreshed by the env's own ``refresh_xi`` (every ``corr_every`` steps; never in a
state-only episode, whose rewards are NaN as the env's own step makes them). The
bookkeeping reads and writes the env through its lock-step interface only
(:mod:`flockenv.env.flock`, "Driving many envs in lock step"): its
:class:`~flockenv.env.flock.EpisodeState`, held from the start and written by plain
assignment, its :meth:`~flockenv.env.flock.FlockParallelEnv.step_constants`, and its
moving averages, kept in the bookkeeping's flat buffer.

It serves the flocks :func:`vectorised_support` accepts. The others -- difference
or impulse credit (per-bird counterfactual rewards), a ``render_mode`` (the env's
render reads the info of its own step), an observation feature the kernel lacks, a ``step_array``
replaced on the env instance (e.g. to record its calls) -- and any flock
whose env no longer runs on its view (reset outside the collector) or has no running
episode, take their env's own ``step_array`` on the view, as without the bookkeeping.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numba import prange

from flockenv.env import features as _features_module
from flockenv.env import rewards as R
from flockenv.env.features import COLUMNS, local_features_csr_serial, speed_summary
from flockenv.env.flock import FlockParallelEnv
from flockenv.env.spaces import NBR_COUNT_CAP
from flockenv.sim import (
    BatchSimulation,
    BatchSimulationUnstableError,
    Simulation,
    SimulationUnstableError,
)
from flockenv.sim import batch_kernels as _batch_kernels_module
from flockenv.sim.batch import FlockView
from flockenv.sim.batch_kernels import engine_stamp, first_mismatch
from flockenv.sim.jit import parallel_and_serial

__all__ = [
    "BATCH_MAX_N",
    "INFO_KEYS",
    "OBS_CODES",
    "LockstepBookkeeping",
    "LockstepFlock",
    "LockstepPhysics",
    "StepInfos",
    "observe_flocks",
    "vectorised_support",
]

#: ``FlockVecEnv(batched=None)`` batches its flocks when there are several and none
#: has more birds than this: each flock runs on one thread in a batch, which beats a
#: multi-threaded ``Simulation`` per flock only for small flocks.
BATCH_MAX_N = 256


class LockstepFlock(FlockView):
    """A flock of a :class:`LockstepPhysics` batch, installed as its env's ``sim``.

    :meth:`step` hands over the batched step prepared by
    :meth:`LockstepPhysics.advance`; called outside a prepared step it advances
    this flock alone (as a :class:`~flockenv.sim.batch.FlockView`).
    """

    def __init__(self, owner: LockstepPhysics, b: int) -> None:
        super().__init__(owner.batch, b)
        self._owner = owner

    def set_speed_force(self, force: np.ndarray | float) -> None:
        """Set the forces; during a prepared step, check they are those the batch used.

        The collector sets every flock's forces before the batched step (from the
        same actions and the env's own clip); the env sets them again in its
        ``step_array``. Should the env ever derive other forces from the actions,
        the batch would have stepped the wrong ones: that raises instead.

        Raises:
            RuntimeError: the env's forces differ from the batch's (naming the bird).
        """
        b = self.index
        f = np.asarray(force, dtype=np.float64)
        used = self._force
        if not self._owner.pending[b] or (f.ndim and f.shape != used.shape):
            super().set_speed_force(force)  # also its shape and finiteness errors
            return
        i = first_mismatch(f if f.ndim else np.full(used.shape, f), used)
        if i >= 0:
            raise RuntimeError(
                f"flock {b}: the env set speed force {float(f.reshape(-1)[min(i, f.size - 1)])!r} "
                f"for bird {i}, the batched step used {float(used[i])!r}: the env's "
                "step_array derives its forces from the actions otherwise than the vector "
                "env's clip; use FlockVecEnv(batched=False)"
            )

    def step(self, n: int = 1) -> LockstepFlock:
        """Take this flock's part of the prepared batched step (``n`` must match).

        Raises:
            SimulationUnstableError: the flock blew up in the batched step (the
                message ``Simulation.step`` gives; the state is the last good one).
            RuntimeError: ``n`` differs from the steps the batch took for this flock.
        """
        owner = self._owner
        b = self.index
        if not owner.pending[b]:
            super().step(n)
            return self
        owner.pending[b] = False
        if int(n) != int(owner.steps[b]):
            raise RuntimeError(
                f"flock {b}: sim.step({n}) after a batched step of {int(owner.steps[b])}; "
                "the env's substeps changed during the step"
            )
        message = owner.errors.pop(b, None)
        if message is not None:
            raise SimulationUnstableError(message)
        return self


class LockstepPhysics:
    """The physics of several flock envs in one batch (module doc).

    Args:
        envs: the flock envs.

    Attributes:
        batch: the :class:`~flockenv.sim.BatchSimulation` (``None`` until
            :meth:`attach_all`).
        pending: per flock, whether a batched step awaits its env's ``sim.step``.
        steps: per flock, the steps of the last batched step (``substeps``).
        errors: instability messages of the last batched step, by flock.
    """

    def __init__(self, envs: Sequence[FlockParallelEnv]) -> None:
        self.envs = list(envs)
        self.batch: BatchSimulation | None = None
        n = len(self.envs)
        self.pending = np.zeros(n, dtype=bool)
        self.steps = np.zeros(n, dtype=np.int64)
        self.errors: dict[int, str] = {}
        self._views: list[LockstepFlock] = []

    def attach_all(self) -> None:
        """Build the batch from every env's freshly reset ``sim`` and install the views."""
        self._rebuild()
        self.pending[:] = False
        self.errors.clear()

    def _rebuild(self) -> None:
        # A prepared step not yet taken by its env stays pending: its result is in the
        # state copied into the new batch.
        sims = [self._own_sim(j) for j in range(len(self.envs))]
        self.batch = BatchSimulation.from_simulations(sims)
        self._views = [LockstepFlock(self, j) for j in range(len(self.envs))]
        for env, view in zip(self.envs, self._views, strict=True):
            env.sim = view

    def attach(self, j: int) -> None:
        """Move env ``j``'s freshly reset ``sim`` into the batch (after an auto-reset)."""
        sim = self._own_sim(j)
        if self.batch is None or sim.config != self.batch.configs[j]:
            # Another physics for this flock (its config was replaced): rebuild the
            # batch around the other flocks' current states.
            self.envs[j].sim = sim
            self._rebuild()
            self.pending[j] = False
            self.errors.pop(j, None)
            return
        self.batch.set_state(j, sim.get_state())
        self.pending[j] = False
        self.errors.pop(j, None)
        self.envs[j].sim = self._views[j]

    def _own_sim(self, j: int) -> Simulation:
        sim = self.envs[j].sim
        if sim is None:
            raise RuntimeError(f"flock {j}: reset the env before attaching it to the batch")
        return sim.batch.simulation(sim.index) if isinstance(sim, FlockView) else sim

    def advance(self, forces: np.ndarray, running: np.ndarray | None = None) -> None:
        """Set every flock's speed forces (flat, batch order) and step each by its ``substeps``.

        The envs then take their parts with ``sim.step(substeps)`` (in ``step_array``).

        Args:
            forces: ``(sum N,)`` speed forces in batch order.
            running: ``(B,)`` bool, or ``None`` (all): a flock that is not running takes
                0 steps, so it costs nothing and reports no new instability (episodes
                that ended in a lock-step batch, :func:`flockenv.rollout.run_episodes_batched`).
        """
        batch = self.batch
        if batch is None:
            raise RuntimeError("advance: attach_all() first (after the envs' reset)")
        batch.set_speed_forces(forces)
        # One assignment, not one per flock (read every step: set_attr may change it).
        if running is None:
            self.steps[:] = [env.config.substeps for env in self.envs]
        else:
            self.steps[:] = [
                env.config.substeps if r else 0
                for env, r in zip(self.envs, running.tolist(), strict=True)
            ]
        self.errors.clear()
        try:
            batch.step(self.steps)
        except BatchSimulationUnstableError as exc:
            self.errors.update(exc.messages)
        self.pending[:] = True if running is None else running


# ------------------------------------------------------------------ bookkeeping
#: Observation column codes of :func:`observe_flocks`, by feature name: the two
#: mandatory columns, the neighbour features (``2 + COLUMNS.index``), then the
#: flock-level ones. A feature missing here is served by the env's own step.
OBS_CODES: dict[str, int] = {
    "speed": 0,
    "ref_speed": 1,
    **{name: 2 + k for k, name in enumerate(COLUMNS)},
    "mean_speed": 6,
    "polarization": 7,
    "time": 8,
}

#: The team-info keys of ``FlockParallelEnv.step_array`` under team credit, in its
#: order (``corr_norm="reference"`` appends ``xi_ref`` and ``xi_ratio``).
INFO_KEYS: tuple[str, ...] = (
    "t",
    "cycle",
    "mean_speed",
    "s_over_v0",
    "polarization",
    "xi",
    "xi_over_L",
    "xi_lower_bound",
    "xi_age",
    "drift_speed",
    "corr_term",
    "drift_penalty",
    "drift_term",
    "individual_term",
    "team_reward",
    "unstable",
)


def _kernel_stamp() -> int:
    # As engine_stamp: the observation kernel compiles in the feature kernels, so
    # an edit of them must recompile it (numba's cache keys on this file only).
    h = hashlib.sha256(engine_stamp().to_bytes(8, "little"))
    for module in (_features_module, _batch_kernels_module):
        h.update(Path(module.__file__).read_bytes())
    return int.from_bytes(h.digest()[:7], "little")


def _make_observe_flocks(stamp: int):
    def observe_flocks(
        flocks,
        pos,
        vel,
        v0,
        off,
        rows,
        nbrs,
        seg,
        box,
        r2,
        local,
        use_avg,
        avg_rate,
        v0_ref,
        cycle,
        max_cycles,
        cols,
        lo,
        hi,
        cap,
        speed,
        speed_avg,
        feat,
        s_out,
        phi_out,
        obs,
        fuse,
        step,
        nsum,
        nsum_step,
    ):
        """The post-physics observation pass of ``step_array`` for each flock in ``flocks``.

        Per flock ``b`` (rows ``off[b]:off[b + 1]`` of the flat arrays): speeds, mean
        speed and polarisation (the env's :func:`~flockenv.env.features.speed_summary`),
        the moving averages ``speed_avg += avg_rate (speed - speed_avg)`` where
        ``use_avg[b]``, the neighbour features from the flock's list in the batch
        (``rows``/``nbrs``/``seg`` of :mod:`flockenv.sim.batch_kernels`, squared
        radius ``r2[b]``: ``inf`` for a topological table) when ``local``, and the
        observation row of every bird: columns ``cols`` (:data:`OBS_CODES`), clipped
        to ``[lo, hi]`` with ``np.clip``'s rule, cast to ``obs``'s dtype.

        Writes ``speed``, ``speed_avg``, ``feat`` ``(N_tot, 4)``, ``s_out[b]``,
        ``phi_out[b]`` and ``obs`` rows; flocks on threads, bitwise the same either way.

        Where ``fuse[b]`` (the features' radius is the physics' own, ``r2[b]`` equal to
        the flock's ``r_cut2``), the neighbour pass also leaves the sums the flock's
        next step needs in the batch's ``nsum`` rows and marks them valid for its step
        counter (``nsum_step[b] = step[b]``): the batch's next step then skips its own
        pass over the list (``flockenv.sim.integrate.step_csr(..., sums=)``).
        """
        if stamp < 0:  # never: only ties numba's cache to the feature kernels' sources
            return
        n_cols = cols.shape[0]
        for q in prange(flocks.shape[0]):
            b = flocks[q]
            o0, o1 = off[b], off[b + 1]
            sp = speed[o0:o1]
            s, phi = speed_summary(vel[o0:o1], sp)
            s_out[b] = s
            phi_out[b] = phi
            if use_avg[b]:
                rate = avg_rate[b]
                for g in range(o0, o1):
                    speed_avg[g] += rate * (speed[g] - speed_avg[g])
            if local:
                local_features_csr_serial(
                    pos[o0:o1],
                    vel[o0:o1],
                    sp,
                    v0[o0:o1],
                    box[b],
                    r2[b],
                    rows[o0 + b : o1 + b + 1],
                    nbrs[seg[b] : seg[b + 1]],
                    cap,
                    feat[o0:o1],
                    nsum[o0:o1] if fuse[b] else nsum[o0:o0],
                )
                if fuse[b]:
                    nsum_step[b] = step[b]
            ref = v0_ref[b]
            t_frac = cycle[b] / max_cycles[b]
            for g in range(o0, o1):
                for k in range(n_cols):
                    c = cols[k]
                    if c == 0:
                        x = speed[g] / v0[g]
                    elif c == 1:
                        x = v0[g] / ref
                    elif c <= 5:
                        x = feat[g, c - 2]
                    elif c == 6:
                        x = s / ref
                    elif c == 7:
                        x = phi
                    else:
                        x = t_frac
                    # np.clip on floats: NaN passes, else max(x, lo) then min(., hi),
                    # each as "a > b ? a : b" (so a -0.0 at a 0.0 bound is NumPy's).
                    if not math.isnan(x):
                        x = x if x > lo[k] else lo[k]
                        x = x if x < hi[k] else hi[k]
                    obs[g, k] = x

    return parallel_and_serial(observe_flocks, "observe_flocks_serial")


observe_flocks, observe_flocks_serial = _make_observe_flocks(_kernel_stamp())


def vectorised_support(env: FlockParallelEnv) -> tuple[str, str] | None:
    """Why :class:`LockstepBookkeeping` cannot serve ``env`` exactly, or ``None``.

    Returns:
        ``(field, reason)``: the config field and what the vectorised step lacks.
    """
    c = env.config
    if type(env) is not FlockParallelEnv:
        return "type", f"{type(env).__name__} may override the step; only FlockParallelEnv"
    if "step_array" in vars(env):  # wrapped on the instance (e.g. to record its calls)
        return "step_array", "the env's step_array is replaced on the instance"
    if c.credit != "team":
        return "credit", f"credit={c.credit!r}: per-bird counterfactual rewards"
    if c.render_mode is not None:
        return "render_mode", f"render_mode={c.render_mode!r}: rendering reads the env's info"
    for name in env.layout.features:
        if name not in OBS_CODES:
            return "features", f"feature {name!r} is not implemented by observe_flocks"
    return None


class StepInfos:
    """The team infos of one vectorised step, as per-flock arrays (dicts on demand).

    Building ``B`` dicts of 17 entries per step would cost more than the step; the
    collector reads the columns and :meth:`info` builds a flock's dict, with the
    values (Python floats, ints, bools) and key order ``step_array``'s info has.

    Attributes:
        flocks: ``int64`` indices of the flocks this step served.
        mask: ``(B,)`` bool, ``True`` for those flocks.
        terminated, truncated: ``(B,)`` bool (meaningful for ``flocks``).
        reward_mean: ``(B,)`` mean reward over each flock's birds (NumPy's mean).
        columns: key -> ``(B,)`` array, for the keys of :data:`INFO_KEYS` (and
            ``xi_ref``, ``xi_ratio``).
        reference: ``(B,)`` bool: the flock's info has ``xi_ref`` and ``xi_ratio``.
    """

    def __init__(
        self,
        flocks: np.ndarray,
        terminated: np.ndarray,
        truncated: np.ndarray,
        reward_mean: np.ndarray,
        columns: dict[str, np.ndarray],
        reference: np.ndarray,
    ) -> None:
        self.flocks = flocks
        self.mask = np.zeros(terminated.shape, dtype=bool)
        self.mask[flocks] = True
        self.terminated = terminated
        self.truncated = truncated
        self.reward_mean = reward_mean
        self.columns = columns
        self.reference = reference
        self._lists: dict[str, list] | None = None

    def info(self, b: int) -> dict[str, Any]:
        """Flock ``b``'s team info, equal to the dict its ``step_array`` returns."""
        if self._lists is None:  # once per step, on first use: tolist gives Python scalars
            self._lists = {k: v.tolist() for k, v in self.columns.items()}
        q = self._lists
        info = {k: q[k][b] for k in INFO_KEYS}
        if self.reference[b]:
            info["xi_ref"] = q["xi_norm"][b]
            info["xi_ratio"] = q["corr"][b]
        return info


class LockstepBookkeeping:
    """The post-physics part of every served env's ``step_array``, for all flocks at once.

    See the module docstring. The env objects stay the source of their state: the
    counters (``env.episode.cycle``, ``xi_age``), ``xi`` refreshes
    (``env.refresh_xi()``), the moving averages (``env.share_speed_averages`` moves
    them into a flat buffer here), the unstable reason and the end of an episode
    (``env.end_episode``) are written to the env, so it continues exactly as after its
    own ``step_array``. Not written: the env's scratch of the step (group speed and
    polarisation, last info, feature buffer, per-bird penalties), which the env
    recomputes before any use -- the last info is read by ``render`` only, and
    rendering envs are not served.

    Args:
        physics: the batch of the envs (after :meth:`LockstepPhysics.attach_all`).

    Attributes:
        unsupported: per flock, ``(field, reason)`` from :func:`vectorised_support`
            or ``None`` (served).
    """

    def __init__(self, physics: LockstepPhysics) -> None:
        self.physics = physics
        self.envs = physics.envs
        n_flocks = len(self.envs)
        sizes = np.array([e.n_birds for e in self.envs], dtype=np.int64)
        self.sizes = sizes
        off = np.zeros(n_flocks + 1, dtype=np.int64)
        off[1:] = np.cumsum(sizes)
        self._off = off
        n_tot = int(off[-1])
        e0 = self.envs[0]
        # SHARED_FIELDS of the collector: one layout for every flock.
        self._cols = np.array([OBS_CODES.get(f, -1) for f in e0.layout.features], np.int64)
        k0 = e0.step_constants()
        self._lo = k0.obs_low
        self._hi = k0.obs_high
        self._local = bool(e0.layout.needs_neighbours)
        self._speed = np.zeros(n_tot)
        self._feat = np.zeros((n_tot, len(COLUMNS)))
        self._rew = np.zeros(n_tot)
        self._speed_avg = np.zeros(n_tot)
        for b, env in enumerate(self.envs):
            # The env's moving averages live in the flat buffer (the env updates them
            # in place, at its resets too), so the kernel reads and writes them there.
            env.share_speed_averages(self._speed_avg[int(off[b]) : int(off[b + 1])])
        # The envs' episode objects (never replaced), so that a step reads and writes
        # their counters by plain attribute access, without a call per flock.
        self._episodes = [env.episode for env in self.envs]
        f = np.zeros
        self._cfg: list[Any] = [None] * n_flocks
        self.unsupported: list[tuple[str, str] | None] = [None] * n_flocks
        self._max_cycles = f(n_flocks, np.int64)
        self._corr_every = f(n_flocks, np.int64)
        self._power = f(n_flocks, np.int64)
        self._use_avg = f(n_flocks, bool)
        self._reference = f(n_flocks, bool)
        (
            self._avg_rate,
            self._v0_ref,
            self._w_corr,
            self._w_drift,
            self._w_ind,
            self._penalty,
            self._length,
            self._xi_norm,
            self._r2,
        ) = (f(n_flocks) for _ in range(9))
        self._arrays_of: BatchSimulation | None = None
        # The env's dynamic values between steps (re-read after its resets).
        self._cycle = f(n_flocks, np.int64)
        self._xi_age = f(n_flocks, np.int64)
        self._xi = f(n_flocks)
        self._xi_lower = f(n_flocks, bool)
        self._state_only = f(n_flocks, bool)  # EpisodeState.state_only of the last reset
        self._v0_bar = f(n_flocks)
        self._s = f(n_flocks)
        self._phi = f(n_flocks)
        self._all = np.arange(n_flocks, dtype=np.int64)
        # Per-flock means with NumPy's own reduction: flocks grouped by size, each
        # group one (G, N) row mean (bitwise the 1-D means of its rows).
        groups: dict[int, list[int]] = {}
        for b, n in enumerate(sizes.tolist()):
            groups.setdefault(n, []).append(b)
        self._groups = [
            (
                n,
                np.array(fl, dtype=np.int64),
                np.concatenate([np.arange(off[b], off[b + 1]) for b in fl]),
            )
            for n, fl in groups.items()
        ]
        for b in range(n_flocks):
            self._load_params(b)
            self.sync(b)

    # ---------------------------------------------------------------- per flock
    def _load_params(self, b: int) -> None:
        env = self.envs[b]
        c = env.config
        self._cfg[b] = c
        self.unsupported[b] = vectorised_support(env)
        self._max_cycles[b] = c.max_cycles
        self._corr_every[b] = c.corr_every
        self._power[b] = c.drift_power
        self._use_avg[b] = c.drift_tau > 0
        self._reference[b] = c.corr_norm == "reference"
        k = env.step_constants()
        self._avg_rate[b] = k.avg_rate
        self._v0_ref[b] = c.v0
        self._w_corr[b] = c.w_corr
        self._w_drift[b] = c.w_drift
        self._w_ind[b] = c.w_ind
        self._penalty[b] = c.unstable_penalty
        self._length[b] = env.length
        self._xi_norm[b] = env.xi_norm
        # The env's feature radius (r_c of its init config); whether the list is a
        # topological table comes from the batch's physics (_batch_arrays).
        self._r2[b] = k.feature_r2 if k.feature_r2 is not None else math.inf
        self._v0_bar[b] = k.v0_bar  # the episode's (1.0 before the env's first reset)

    def sync(self, b: int) -> None:
        """Re-read env ``b``'s parameters, counters, ``xi`` and ``v0_bar``.

        Called after the env's reset (its physics or config may have changed) and after
        a step it took through its own ``step_array``.
        """
        self._load_params(b)
        ep = self._episodes[b]
        self._cycle[b] = ep.cycle
        self._xi_age[b] = ep.xi_age
        self._xi[b] = ep.xi
        self._xi_lower[b] = ep.xi_lower
        self._state_only[b] = ep.state_only

    def served(self) -> list[int]:
        """The flocks the next :meth:`step` serves (the others need their ``step_array``)."""
        physics = self.physics
        views = physics._views
        pending = physics.pending
        out = []
        cfgs, unsupported = self._cfg, self.unsupported
        cycles, pend = self._cycle.tolist(), pending.tolist()  # Python scalars: cheap reads
        for b, (env, view, ep) in enumerate(zip(self.envs, views, self._episodes, strict=True)):
            if env.config is not cfgs[b] or "step_array" in env.__dict__:
                # A new config (e.g. set_attr("max_cycles", ...)), or a step_array
                # wrapped on the instance: re-check what can be served.
                self._load_params(b)
            if ep.cycle != cycles[b]:  # the env stepped on its own (its step_array)
                self.sync(b)
            if unsupported[b] is None and env.sim is view and pend[b] and not ep.done:
                out.append(b)
        return out

    def _row_means(self, x: np.ndarray) -> np.ndarray:
        m = np.empty(len(self.envs))
        for n, fl, rows in self._groups:
            if len(fl) == len(self.envs):
                m[fl] = x.reshape(-1, n).mean(axis=1)
            else:
                m[fl] = x[rows].reshape(-1, n).mean(axis=1)
        return m

    # --------------------------------------------------------------------- step
    def step(self, flocks: Sequence[int], obs: np.ndarray) -> StepInfos:
        """Take the prepared batched step of ``flocks`` (from :meth:`served`) for their envs.

        Args:
            flocks: the served flocks, increasing.
            obs: ``(N_tot, k)`` output (the collector's observation array, obs dtype);
                the rows of ``flocks`` are written.

        Returns:
            The step's infos; the ``(N_tot,)`` float64 rewards are :attr:`rewards`
            (rows of ``flocks``).
        """
        physics = self.physics
        batch = physics.batch
        envs = self.envs
        fl = self._all if len(flocks) == len(envs) else np.array(flocks, dtype=np.int64)
        physics.pending[fl] = False
        term = np.zeros(len(envs), dtype=bool)
        errors = physics.errors
        if errors:
            served = set(flocks)
            failed = [b for b in errors if b in served]
        else:
            failed = []
        reasons: dict[int, str] = {}  # the envs' record of why (end_episode)
        for b in failed:
            term[b] = True
            reasons[b] = errors.pop(b)
        cycle, age = self._cycle, self._xi_age
        cycle[fl] += 1
        age[fl] += 1
        trunc = ~term & (cycle >= self._max_cycles)
        # A state-only episode (the env's reset option) refreshes no xi, as its own step.
        due = fl[(cycle[fl] % self._corr_every[fl] == 0) & ~self._state_only[fl]]
        episodes = self._episodes
        for b in due.tolist():  # the env's own xi (every corr_every steps)
            ep = episodes[b]
            ep.cycle = int(cycle[b])
            envs[b].refresh_xi()
            self._xi[b] = ep.xi
            self._xi_lower[b] = ep.xi_lower
            age[b] = ep.xi_age
        for b, c, a in zip(flocks, cycle[fl].tolist(), age[fl].tolist(), strict=True):
            ep = episodes[b]
            ep.cycle = c
            ep.xi_age = a
        if self._local:
            batch.refresh_neighbours(fl)  # what each env's sim.neighbours would build
        dt, r2, fuse = self._batch_arrays()
        kernel = observe_flocks_serial if batch._serial else observe_flocks
        kernel(
            fl, batch._pos, batch._vel, batch._v0, batch._off, batch._rows, batch._nbrs,
            batch._seg, batch._box, r2, self._local, self._use_avg, self._avg_rate,
            self._v0_ref, cycle, self._max_cycles, self._cols, self._lo, self._hi,
            float(NBR_COUNT_CAP), self._speed, self._speed_avg, self._feat, self._s,
            self._phi, obs, fuse, batch._step, batch._nsum, batch._nsum_step,
        )  # fmt: skip
        s, phi, v0_bar, xi = self._s, self._phi, self._v0_bar, self._xi
        drift_s = s
        if self._use_avg[fl].any():
            drift_s = np.where(self._use_avg, self._row_means(self._speed_avg), s)
        with np.errstate(all="ignore"):  # flocks not served hold stale values
            # _rewards of the env, term by term (R.drift_penalty, R.correlation_term,
            # R.team_reward), on arrays: the same IEEE operations in the same order.
            d = (drift_s - v0_bar) / v0_bar
            drift = np.where(self._power == 2, d * d, np.abs(d))
            finite = np.isfinite(xi)
            xi_l = np.where(finite, xi / self._length, 0.0)
            corr = np.where(finite, xi / self._xi_norm, 0.0)
            team = self._w_corr * corr - self._w_drift * drift
            team = np.where(term, team - self._penalty, team)
            team = np.where(self._state_only, np.nan, team)  # no rewards there (the env's)
            rew = self._rew
            rew[:] = np.repeat(team, self.sizes)
            ind_mean = np.zeros(len(envs))
            for b in fl[self._w_ind[fl] > 0].tolist():
                sl = slice(int(self._off[b]), int(self._off[b + 1]))
                ind = R.individual_penalty(self._speed[sl], batch._v0[sl])
                rew[sl] -= self._w_ind[b] * ind
                ind_mean[b] = float(ind.mean())
            columns = {
                "t": batch._step * dt,
                "cycle": cycle.copy(),
                "mean_speed": s.copy(),
                "s_over_v0": s / v0_bar,
                "polarization": phi.copy(),
                "xi": xi.copy(),
                "xi_over_L": xi_l,
                "xi_lower_bound": self._xi_lower.copy(),
                "xi_age": age.copy(),
                "drift_speed": drift_s.copy(),
                "corr_term": self._w_corr * corr,
                "drift_penalty": drift,
                "drift_term": -self._w_drift * drift,
                "individual_term": -self._w_ind * ind_mean,
                "team_reward": team,
                "unstable": term,
                "xi_norm": self._xi_norm.copy(),
                "corr": corr,
            }
        for b in fl[(term | trunc)[fl]].tolist():
            envs[b].end_episode(reasons.get(b))
        return StepInfos(fl, term, trunc, self._row_means(rew), columns, self._reference.copy())

    @property
    def rewards(self) -> np.ndarray:
        """``(N_tot,)`` float64 rewards of the last :meth:`step` (rows of its flocks)."""
        return self._rew

    def _batch_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        # Per flock of the current batch (rebuilt when a flock's physics changes): the
        # sim's dt (Simulation.t = step_count * config.dt), the features' squared
        # radius, inf for a topological table (every entry interacts, as the env's
        # NeighbourFeatures.compute treats a topological list), and whether that is
        # the physics' own radius, so that the feature pass's sums are the step's.
        batch = self.physics.batch
        if self._arrays_of is not batch:
            self._arrays_of = batch
            self._dt_of = np.array([c.dt for c in batch.configs])
            topo = np.array([c.interaction == "topological" for c in batch.configs])
            self._r2_of = np.where(topo, math.inf, self._r2)
            sim_r2 = np.array([c.kernel_params.r_cut2 for c in batch.configs])
            self._fuse_of = self._r2_of == sim_r2
        return self._dt_of, self._r2_of, self._fuse_of
