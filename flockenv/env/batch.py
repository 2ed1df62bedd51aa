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
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from flockenv.env.flock import FlockParallelEnv
from flockenv.sim import (
    BatchSimulation,
    BatchSimulationUnstableError,
    Simulation,
    SimulationUnstableError,
)
from flockenv.sim.batch import FlockView
from flockenv.sim.batch_kernels import first_mismatch

__all__ = ["BATCH_MAX_N", "LockstepFlock", "LockstepPhysics"]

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

    def advance(self, forces: np.ndarray) -> None:
        """Set every flock's speed forces (flat, batch order) and step each by its ``substeps``.

        The envs then take their parts with ``sim.step(substeps)`` (in ``step_array``).
        """
        batch = self.batch
        if batch is None:
            raise RuntimeError("advance: attach_all() first (after the envs' reset)")
        batch.set_speed_forces(forces)
        for j, env in enumerate(self.envs):
            self.steps[j] = env.config.substeps
        self.errors.clear()
        try:
            batch.step(self.steps)
        except BatchSimulationUnstableError as exc:
            self.errors.update(exc.messages)
        self.pending[:] = True
