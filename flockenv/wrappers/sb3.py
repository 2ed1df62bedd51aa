"""Native Stable-Baselines3 ``VecEnv`` over one or more flocks (parameter sharing).

:class:`FlockVecEnv` turns every bird of every flock into one slot of an SB3
``VecEnv``, so a single-agent algorithm (PPO with ``"MlpPolicy"``) trains one policy
shared by all birds. It drives each flock through
:meth:`~flockenv.env.flock.FlockParallelEnv.step_array` (one call per flock and
step, no per-agent dicts), which is what makes it faster than the generic
SuperSuit path (``pettingzoo_env_to_vec_env_v1`` + ``concat_vec_envs_v1``), and it
has none of that path's SB3 pitfalls: ``PPO(seed=...)`` works, ``seed`` fixes the
whole stream of episode seeds, and ``TimeLimit.truncated`` is set. With several
small flocks their physics runs in one :class:`~flockenv.sim.BatchSimulation` call
per step (``batched``), and the rest of the step -- observations, rewards, infos,
episode sums -- for all flocks at once instead of one ``step_array`` per flock
(``vectorised``); same outputs bit for bit either way (:mod:`flockenv.env.batch`).

Example:
    >>> from flockenv.wrappers import FlockVecEnv
    >>> venv = FlockVecEnv([{"L": 3, "max_cycles": 2}, {"box": [4, 3, 3], "max_cycles": 3}], seed=0)
    >>> venv.num_envs, venv.flock_sizes, venv.slices[1]
    (63, (27, 36), slice(27, 63, None))
    >>> obs = venv.reset()
    >>> obs.shape, obs.dtype
    ((63, 5), dtype('float32'))
    >>> import numpy as np
    >>> for _ in range(2):
    ...     obs, rewards, dones, infos = venv.step(np.zeros((63, 1), np.float32))
    >>> bool(dones[:27].all()), bool(dones[27:].any()), infos[0]["TimeLimit.truncated"]
    (True, False, True)
    >>> [(e["flock"], e["length"]) for e in venv.pop_finished_episodes()]
    [(0, 2)]
"""

from __future__ import annotations

import copy
from collections import deque
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvStepReturn

from flockenv.env.batch import BATCH_MAX_N, LockstepBookkeeping, LockstepPhysics, StepInfos
from flockenv.env.config import FlockEnvConfig
from flockenv.env.features import clip_actions
from flockenv.env.flock import FlockParallelEnv
from flockenv.rollout import STEP_MEAN_KEYS, EpisodeMeans

__all__ = ["MAX_PENDING_EPISODES", "NO_INFO", "SHARED_FIELDS", "FlockVecEnv", "ScaledActions"]

#: Config fields that must agree between flocks (they define the shared spaces).
SHARED_FIELDS: tuple[str, ...] = ("features", "obs_dtype", "a_max", "speed_obs_max", "render_mode")

#: Finished-episode records kept until :meth:`FlockVecEnv.pop_finished_episodes`
#: (the oldest are dropped beyond this, so a run that never pops stays bounded).
MAX_PENDING_EPISODES = 10_000

# Exclusive upper bound of the episode seeds drawn from the adapter generator
# (the env draws its own unseeded resets from the same range).
_SEED_BOUND = 2**63 - 1


def _as_config(cfg: FlockEnvConfig | Mapping[str, Any], j: int) -> FlockEnvConfig:
    if isinstance(cfg, FlockEnvConfig):
        return cfg
    if isinstance(cfg, Mapping):
        return FlockEnvConfig.from_dict(cfg)
    raise TypeError(
        f"configs[{j}]: expected a FlockEnvConfig or a mapping, got {type(cfg).__name__}"
    )


class _EmptyInfo(dict):
    """An empty ``dict`` that refuses to be changed (the type of :data:`NO_INFO`).

    Reads are a plain dict's (``info.get(k)``, ``k in info``, ``info.copy()`` gives an
    ordinary dict); every method that would add, change or remove an item raises.
    """

    __slots__ = ()

    def _refuse(self, *args: Any, **kwargs: Any) -> None:
        raise TypeError(
            "FlockVecEnv infos: this slot's info is NO_INFO, the one read-only empty dict "
            "shared by every slot whose episode did not end on this step; copy it "
            "(dict(info)) before adding keys"
        )

    __setitem__ = __delitem__ = update = setdefault = pop = popitem = clear = __ior__ = _refuse

    def __reduce__(self) -> tuple:  # a copy or unpickled one is the shared instance
        return (_no_info, ())


def _no_info() -> _EmptyInfo:
    return NO_INFO


#: The info of every slot with nothing to report on a step (its flock's episode went
#: on): one shared, read-only empty ``dict``. Building a new dict per slot cost
#: ~70 ns each, 4.5 us per 64-bird flock and step, more than a third of the rest of
#: the vectorised step; Stable-Baselines3 only reads these (its wrappers copy or
#: write the infos of finished episodes, which are fresh dicts).
NO_INFO = _EmptyInfo()


class FlockVecEnv(VecEnv):
    r"""SB3 ``VecEnv`` in which each bird of one or more flocks is one slot.

    Slot layout:
        Flock ``j`` (``configs[j]``, ``N_j`` birds) owns the contiguous slots
        ``slices[j] = slice(S_j, S_j + N_j)`` with ``S_j = N_0 + ... + N_{j-1}``; slot
        ``S_j + i`` is ``bird_i`` of that flock, i.e. row ``i`` of its
        :meth:`~flockenv.env.flock.FlockParallelEnv.step_array` arrays.
        ``num_envs = sum_j N_j``. Flocks may differ in size (and in any physics,
        episode or reward field) but share the observation and action spaces
        (:data:`SHARED_FIELDS`). Observations are ``(num_envs, k)`` in the env's
        ``obs_dtype``, rewards ``(num_envs,)`` float32 (every bird's own reward:
        the team reward, minus its individual term when ``w_ind > 0``), actions
        ``(num_envs, 1)`` or ``(num_envs,)``.

    Seeds and resets:
        :meth:`reset` resets every flock. Flock ``j`` uses the SB3 seed of its first
        slot, ``_seeds[S_j]`` (``seed(s)`` sets ``_seeds[i] = s + i``; SB3 semantics:
        used by the next :meth:`reset` only, then cleared), and likewise the reset
        options of its first slot (``set_options``). A flock without a set seed
        gets one drawn from the adapter's generator, ``np.random.default_rng(seed)``
        of the constructor; ``seed(s)`` re-seeds that generator with ``s`` too, so
        ``PPO(seed=s)`` alone fixes every episode. When a flock's episode ends
        (truncated at ``max_cycles`` or terminated on an instability) it is reset
        at once (auto-reset, seed from the generator, no options): all its slots
        report ``done=True`` and the observation rows of the new episode's start.
        The physics noise is counter-based, so the same seeds give the same
        trajectories in any process.

    Infos:
        ``step_wait`` returns one new dict per slot whose flock has just finished an
        episode, holding ``"terminal_observation"`` (the bird's last observation row,
        a copy) and ``"TimeLimit.truncated"`` (``truncated and not terminated``); every
        other slot's info is :data:`NO_INFO`, one shared read-only empty dict (adding
        a key to it raises ``TypeError``: copy it first). The team info
        of each flock (keys ``team_reward, corr_term, drift_term, drift_penalty,
        xi_over_L, s_over_v0, polarization, unstable, cycle, ...``, see
        :mod:`flockenv.env.flock`) is in :attr:`last_infos` instead of being
        copied ``N`` times; ``reset_infos[i]`` is a copy of the reset info of slot
        ``i``'s flock.

    Args:
        configs: one :class:`~flockenv.env.config.FlockEnvConfig` or config mapping
            per flock (mappings are validated by ``FlockEnvConfig.from_dict``).
        seed: seed of the adapter generator that draws the episode seeds (``None``:
            fresh entropy).
        batched: step the physics of all flocks in one
            :class:`~flockenv.sim.BatchSimulation` call per vector step
            (:mod:`flockenv.env.batch`; each env's ``sim`` is then a view of its
            flock), instead of one ``Simulation.step`` per flock.
            Observations, rewards, infos and episode records are bitwise the same
            either way; only the speed differs. ``None`` (default): batched when
            there are several flocks, none above
            :data:`flockenv.env.batch.BATCH_MAX_N` birds.
        vectorised: with batched physics, do the post-physics part of the step
            (counters, speeds, observations, team rewards, infos, episode sums) for
            all flocks at once (:class:`~flockenv.env.batch.LockstepBookkeeping`)
            instead of one ``step_array`` per flock; bitwise the same outputs.
            ``None`` (default): vectorise every flock it serves exactly
            (:func:`~flockenv.env.batch.vectorised_support`); the others --
            ``credit`` other than ``"team"``, a ``render_mode``, an unknown feature, a
            ``step_array`` replaced on the env instance -- run their env's
            ``step_array`` on their view (so do, for one step, a flock whose env no
            longer runs on its view or has no episode running), listed in
            :attr:`per_env_flocks`. ``True``: every flock must be served, else a
            ``ValueError`` names the first flock and field that is not (and it needs
            batched physics). ``False``: every flock runs its ``step_array``.

    Attributes:
        envs: the flock envs, one per config.
        physics: the :class:`~flockenv.env.batch.LockstepPhysics` stepping all flocks
            in one batch (each env's ``sim`` is then a view of its flock), or
            ``None`` (each env steps its own ``Simulation``).
        bookkeeping: the :class:`~flockenv.env.batch.LockstepBookkeeping` of the
            vectorised step, or ``None`` (``vectorised=False`` or no batch).
        per_env_flocks: the flocks that run their env's ``step_array`` although the
            step is vectorised (``{flock: (field, reason)}``; empty without
            bookkeeping).
        flock_sizes: ``N_j`` of each flock.
        slices: ``slices[j]`` are the slots of flock ``j``.
        slot_flocks: ``(num_envs,)`` int64, read-only: the flock of each slot.
        num_envs: number of slots, ``sum_j N_j``.
        last_infos: per flock, the team info of its latest step (before any
            auto-reset: the final step of a finished episode), or of its reset.
        episode_stats: per flock, the current episode so far (a fresh dict on each
            access): ``seed`` (its reset seed), ``length`` (steps) and the running
            :class:`flockenv.rollout.EpisodeMeans` record (``return``, episode
            means, ``xi_over_L``, ...).

    Raises:
        TypeError: ``configs`` is a single config instead of a sequence.
        ValueError: no config, or two flocks differ in a :data:`SHARED_FIELDS`
            field (the message names it); ``vectorised=True`` without batched
            physics or with a flock it cannot serve (naming the flock and field).
        flockenv.sim.ConfigError: an invalid config mapping.
    """

    def __init__(
        self,
        configs: Sequence[FlockEnvConfig | Mapping[str, Any]],
        seed: int | None = None,
        *,
        batched: bool | None = None,
        vectorised: bool | None = None,
    ) -> None:
        if isinstance(configs, FlockEnvConfig | Mapping | str):
            raise TypeError(
                "configs: expected a sequence of configs (one per flock), got a single "
                f"{type(configs).__name__}; wrap it in a list"
            )
        cfgs = [_as_config(c, j) for j, c in enumerate(configs)]
        if not cfgs:
            raise ValueError("configs: need at least one flock")
        for j, c in enumerate(cfgs[1:], start=1):
            for name in SHARED_FIELDS:
                a, b = getattr(cfgs[0], name), getattr(c, name)
                if a != b:
                    raise ValueError(
                        f"configs[{j}].{name}={b!r} differs from configs[0].{name}={a!r}: "
                        "all flocks must share the observation and action spaces"
                    )
        self.envs: list[FlockParallelEnv] = [FlockParallelEnv(c) for c in cfgs]
        self.flock_sizes: tuple[int, ...] = tuple(e.n_birds for e in self.envs)
        starts = np.concatenate([[0], np.cumsum(self.flock_sizes)]).astype(int)
        self.slices: tuple[slice, ...] = tuple(
            slice(int(a), int(b)) for a, b in zip(starts[:-1], starts[1:], strict=True)
        )
        self._starts = tuple(int(s) for s in starts[:-1])
        n = int(starts[-1])
        # Slot -> flock index, looked up when mapping SB3 indices and naming bad actions.
        self._slot_flock = np.repeat(np.arange(len(self.envs)), self.flock_sizes)
        self._slot_flock.flags.writeable = False
        e0 = self.envs[0]
        agent = e0.possible_agents[0]
        # Own copies: SB3 seeds the action space, which must not touch flock 0's.
        obs_space = copy.deepcopy(e0.observation_space(agent))
        act_space = copy.deepcopy(e0.action_space(agent))
        for j, e in enumerate(self.envs[1:], start=1):
            if e.observation_space(e.possible_agents[0]) != obs_space:
                raise ValueError(f"configs[{j}]: observation space differs from configs[0]'s")
        self._obs_dtype = obs_space.dtype
        self._k = int(obs_space.shape[0])
        super().__init__(n, obs_space, act_space)
        self._rng = np.random.default_rng(seed)
        self._actions: np.ndarray | None = None
        self._running = False
        # Per flock: its latest team info, or the StepInfos of a vectorised step that
        # builds it when read (last_infos).
        self._last_infos: list[Any] = [{} for _ in self.envs]
        # The project's one definition of an episode's statistics (flockenv.rollout),
        # driven here step by step because the flocks advance in lock step.
        self._episodes: list[EpisodeMeans | None] = [None for _ in self.envs]
        self._episode_seeds: list[int | None] = [None for _ in self.envs]
        self._finished: deque[dict[str, Any]] = deque(maxlen=MAX_PENDING_EPISODES)
        self._closed = False
        if batched is None:
            batched = len(self.envs) > 1 and max(self.flock_sizes) <= BATCH_MAX_N
        self.physics: LockstepPhysics | None = LockstepPhysics(self.envs) if batched else None
        self._a_max = float(e0.config.a_max)  # a SHARED_FIELD
        self._forces = np.zeros(n)
        if vectorised and self.physics is None:
            raise ValueError(
                "vectorised=True needs batched physics (batched=True, or batched=None "
                "with several flocks of at most BATCH_MAX_N birds)"
            )
        self.bookkeeping: LockstepBookkeeping | None = None
        if self.physics is not None and vectorised is not False:
            self.bookkeeping = LockstepBookkeeping(self.physics)
            if vectorised:
                for j, why in enumerate(self.bookkeeping.unsupported):
                    if why is not None:
                        raise ValueError(
                            f"configs[{j}].{why[0]}: the vectorised step cannot serve this "
                            f"flock exactly ({why[1]}); use vectorised=None (it then runs its "
                            "own step_array) or vectorised=False"
                        )
        # The vectorised step keeps the running episode sums of its flocks in arrays
        # (EpisodeMeans.step, one flock per row); _vec_owned[j]: flock j's EpisodeMeans
        # is behind the arrays (brought up to date before it is read or stepped).
        n_flocks = len(self.envs)
        self._ep_steps = np.zeros(n_flocks, dtype=np.int64)
        self._ep_reward = np.zeros(n_flocks)
        self._ep_sums = np.zeros((n_flocks, len(STEP_MEAN_KEYS)))
        self._ep_s_sq = np.zeros(n_flocks)
        self._ep_xi_in_force = np.zeros(n_flocks)
        self._vec_owned = np.zeros(n_flocks, dtype=bool)
        self._rew64 = np.zeros(n)

    @property
    def per_env_flocks(self) -> dict[int, tuple[str, str]]:
        """Flocks the vectorised step does not serve (see the class docstring)."""
        if self.bookkeeping is None:
            return {}
        return {j: w for j, w in enumerate(self.bookkeeping.unsupported) if w is not None}

    @property
    def last_infos(self) -> list[dict[str, Any]]:
        """Per flock, the team info of its latest step or reset (class docstring)."""
        infos = self._last_infos
        for j, x in enumerate(infos):
            if isinstance(x, StepInfos):  # a vectorised step's: its dict on first read
                infos[j] = x.info(j)
        return infos

    @last_infos.setter
    def last_infos(self, value: list[dict[str, Any]]) -> None:
        self._last_infos = list(value)

    # ---------------------------------------------------------- episode sums
    def _pull_episode(self, j: int) -> None:
        # EpisodeMeans -> arrays: the vectorised step continues this episode.
        acc = self._episodes[j]
        self._ep_steps[j] = acc.steps
        self._ep_reward[j] = acc.reward_sum
        self._ep_sums[j] = [acc.sums[k] for k in STEP_MEAN_KEYS]
        self._ep_s_sq[j] = acc.s_sq
        self._ep_xi_in_force[j] = acc.xi.in_force
        self._vec_owned[j] = True

    def _push_episode(self, j: int) -> EpisodeMeans:
        # Arrays -> EpisodeMeans (the very numbers its step would have summed), so its
        # result() or own step continues from them.
        acc = self._episodes[j]
        if self._vec_owned[j]:
            acc.steps = int(self._ep_steps[j])
            acc.reward_sum = float(self._ep_reward[j])
            acc.sums = dict(zip(STEP_MEAN_KEYS, self._ep_sums[j].tolist(), strict=True))
            acc.s_sq = float(self._ep_s_sq[j])
            acc.xi.in_force = float(self._ep_xi_in_force[j])
            self._vec_owned[j] = False
        return acc

    def _sum_episodes(self, res: StepInfos) -> None:
        # EpisodeMeans.step of every served flock, as array operations in its order.
        fl = res.flocks
        for j in fl[~self._vec_owned[fl]].tolist():
            self._pull_episode(j)
        cols = res.columns
        self._ep_steps[fl] += 1
        self._ep_reward[fl] += res.reward_mean[fl]
        for k, key in enumerate(STEP_MEAN_KEYS):
            self._ep_sums[fl, k] += cols[key][fl]
        s = cols["s_over_v0"][fl]
        self._ep_s_sq[fl] += s * s
        xi_l = cols["xi_over_L"]
        for j in fl[cols["xi_age"][fl] == 0].tolist():  # xi refreshed on this step
            self._episodes[j].xi.values.append(float(xi_l[j]))
        self._ep_xi_in_force[fl] = xi_l[fl]

    # ------------------------------------------------------------------ layout
    @property
    def slot_flocks(self) -> np.ndarray:
        """``(num_envs,)`` int64, read-only: the flock that owns each slot."""
        return self._slot_flock

    def flock_of(self, slot: int) -> int:
        """Index of the flock that owns ``slot`` (``0 <= slot < num_envs``)."""
        if not 0 <= int(slot) < self.num_envs:
            raise IndexError(f"slot {slot} out of range [0, {self.num_envs})")
        return int(self._slot_flock[int(slot)])

    def _flocks_of(self, indices: VecEnvIndices) -> list[int]:
        slots: Iterable[int] = self._get_indices(indices)
        return [self.flock_of(int(i)) for i in slots]

    # ------------------------------------------------------------------- seeds
    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Set the seeds of the next :meth:`reset` (slot ``i``: ``seed + i``), SB3 2.x style.

        Also re-seeds the adapter generator with the same value, so that the
        auto-reset seeds that follow are fixed as well.

        Returns:
            The per-slot seeds (flock ``j`` uses ``seed + S_j``, its first slot's).
        """
        seeds = super().seed(seed)
        self._rng = np.random.default_rng(int(seeds[0]))
        return seeds

    def _draw_seed(self) -> int:
        return int(self._rng.integers(_SEED_BOUND))

    # ------------------------------------------------------------------- reset
    def reset(self) -> np.ndarray:
        """Reset every flock; returns the ``(num_envs, k)`` first observations."""
        obs = np.empty((self.num_envs, self._k), dtype=self._obs_dtype)
        for j, sl in enumerate(self.slices):
            first = self._starts[j]
            seed = self._seeds[first]
            seed = self._draw_seed() if seed is None else int(seed)
            obs[sl] = self._reset_flock(j, seed, self._options[first] or None)
            self._last_infos[j] = self.reset_infos[first]
        if self.physics is not None:
            self.physics.attach_all()
        if self.bookkeeping is not None:
            for j in range(len(self.envs)):
                self.bookkeeping.sync(j)
        # SB3 semantics: seeds and options apply to one reset only.
        self._reset_seeds()
        self._reset_options()
        self._actions = None
        self._running = True
        return obs

    @property
    def episode_stats(self) -> list[dict[str, Any]]:
        """Per flock, the current episode so far (see the class docstring)."""
        out = []
        for j, seed in enumerate(self._episode_seeds):
            acc = self._push_episode(j) if self._episodes[j] is not None else None
            rec = acc.result() if acc is not None else {}
            out.append({**rec, "length": rec.get("steps", 0), "seed": seed})
        return out

    def _reset_flock(self, j: int, seed: int, options: dict | None) -> np.ndarray:
        env = self.envs[j]
        obs, info = env.reset_array(seed=seed, options=options)
        acc = EpisodeMeans()
        acc.reset(env, obs, info)
        self._episodes[j] = acc
        self._vec_owned[j] = False
        self._episode_seeds[j] = seed
        sl = self.slices[j]
        self.reset_infos[sl] = [dict(info) for _ in range(self.flock_sizes[j])]
        return obs

    # -------------------------------------------------------------------- step
    def step_async(self, actions: np.ndarray) -> None:
        """Check and store the actions of the next :meth:`step_wait`.

        Args:
            actions: ``(num_envs, 1)`` or ``(num_envs,)`` speed forces (clipped to
                ``a_max`` by the env).

        Raises:
            ValueError: a wrong shape, or a non-finite action (naming the slot,
                its flock and bird); nothing is stepped then.
            RuntimeError: :meth:`reset` was not called.
        """
        if not self._running:
            raise RuntimeError("step: no episode is running; call reset() first")
        n = self.num_envs
        a = np.asarray(actions)
        if a.shape not in ((n,), (n, 1)):
            raise ValueError(
                f"actions: expected shape ({n},) or ({n}, 1) (one per slot), got {a.shape}"
            )
        try:
            # A copy: the caller may reuse its buffer before step_wait.
            a = a.reshape(n).astype(np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"actions: not numbers (dtype {a.dtype})") from exc
        finite = np.isfinite(a)
        if not finite.all():
            i = int(np.flatnonzero(~finite)[0])
            j = int(self._slot_flock[i])
            raise ValueError(
                f"action of slot {i} (flock {j}, bird_{i - self._starts[j]}) is not finite: "
                f"{a[i]!r}"
            )
        self._actions = a

    def step_wait(self) -> VecEnvStepReturn:
        """Step every flock once; auto-reset the flocks whose episode ended.

        Returns:
            ``(obs (num_envs, k), rewards (num_envs,) float32, dones (num_envs,) bool,
            infos)``: a new dict for each slot whose episode ended, :data:`NO_INFO` for
            the others (see the class docstring).
        """
        a = self._actions
        if a is None:
            raise RuntimeError("step_wait: call step_async(actions) first")
        self._actions = None
        n = self.num_envs
        obs = np.empty((n, self._k), dtype=self._obs_dtype)
        rewards = np.empty(n, dtype=np.float32)
        dones = np.zeros(n, dtype=bool)
        infos: list[dict[str, Any]] = [NO_INFO] * n  # fresh dicts for ended episodes below
        if self.physics is not None:
            # All flocks' physics in one call (the env's own clip of the actions); the
            # bookkeeping, or an env's step_array below, then takes each flock's result.
            clip_actions(a, self._a_max, self._forces)
            self.physics.advance(self._forces)
        book = self.bookkeeping
        res: StepInfos | None = None
        if book is not None:
            served = book.served()
            if served:
                # The post-physics part of the served flocks' step_array, all at once.
                res = book.step(served, obs)
                if len(served) == len(self.envs):
                    rewards[:] = book.rewards
                else:
                    for j in served:
                        rewards[self.slices[j]] = book.rewards[self.slices[j]]
                self._sum_episodes(res)
                for j in served:
                    self._last_infos[j] = res
                ended = res.terminated | res.truncated
                # In flock order (auto-reset seeds are drawn in that order): the
                # served flocks whose episode ended, and the flocks not served.
                todo = np.flatnonzero(ended & res.mask | ~res.mask).tolist()
            else:
                todo = list(range(len(self.envs)))
        else:
            todo = range(len(self.envs))
        for j in todo:
            env, sl = self.envs[j], self.slices[j]
            if res is not None and res.mask[j]:
                o = obs[sl]
                terminated, truncated = bool(res.terminated[j]), bool(res.truncated[j])
            else:
                acc = self._push_episode(j)
                try:
                    o, r, terminated, truncated, info = env.step_array(a[sl])
                except ValueError as exc:  # pragma: no cover - step_async checked the actions
                    raise ValueError(f"flock {j}: {exc}") from exc
                rewards[sl] = r
                self._last_infos[j] = info
                acc.step(acc.steps, o, r, info)
                if book is not None:
                    book.sync(j)
            if terminated or truncated:
                dones[sl] = True
                final = np.array(o, dtype=self._obs_dtype, copy=True)
                time_limit = bool(truncated and not terminated)
                for i, row in zip(range(sl.start, sl.stop), final, strict=True):
                    infos[i] = {"terminal_observation": row, "TimeLimit.truncated": time_limit}
                self._finish_episode(j, bool(terminated), time_limit)
                o = self._reset_flock(j, self._draw_seed(), None)
                if self.physics is not None:
                    self.physics.attach(j)
                if book is not None:
                    book.sync(j)
            obs[sl] = o
        return obs, rewards, dones, infos

    def _finish_episode(self, j: int, terminated: bool, truncated: bool) -> None:
        acc = self._push_episode(j)
        acc.end(terminated, truncated)
        rec = acc.result()
        self._finished.append(
            {
                "flock": j,
                **rec,
                "length": rec["steps"],
                "terminated": terminated,
                "truncated": truncated,
                "seed": self._episode_seeds[j],
            }
        )

    def pop_finished_episodes(self) -> list[dict[str, Any]]:
        """Summaries of the episodes finished since the last call (oldest first).

        Each record is the episode's :class:`flockenv.rollout.EpisodeMeans` record
        (the same numbers :func:`flockenv.rollout.run_episode` gives for the same
        episode): ``N``, ``L`` (longest box side), ``return`` (per-bird mean return,
        sum over steps of the mean reward over birds), ``reward`` (its mean per
        step), the episode means of ``s_over_v0``, ``polarization``,
        ``drift_penalty``, ``drift_term``, ``corr_term`` and ``team_reward``,
        ``s_std``, ``xi_over_L`` (mean over the ``xi`` refreshes during the
        episode; the value in force, i.e. the reset value, if there were none) and
        ``n_xi``; plus ``flock`` (index), ``length`` (steps), ``terminated`` (ended
        on an instability), ``truncated`` (time limit) and ``seed`` (the episode's
        reset seed).
        """
        out = list(self._finished)
        self._finished.clear()
        return out

    # ---------------------------------------------------------- env plumbing
    def close(self) -> None:
        """Close the flock envs (idempotent)."""
        if not self._closed:
            for env in self.envs:
                env.close()
            self._closed = True

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """Attribute ``attr_name`` of the flock env of each slot in ``indices``."""
        return [getattr(self.envs[j], attr_name) for j in self._flocks_of(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set ``attr_name`` on the flock env of each slot (once per flock)."""
        for j in dict.fromkeys(self._flocks_of(indices)):
            setattr(self.envs[j], attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs
    ) -> list[Any]:
        """Call ``method_name`` once per flock env of the slots; one result per slot.

        A flock is one env, so a method is not called ``N`` times on it: its result
        is repeated for each of its slots in ``indices``.
        """
        flocks = self._flocks_of(indices)
        results = {
            j: getattr(self.envs[j], method_name)(*method_args, **method_kwargs)
            for j in dict.fromkeys(flocks)
        }
        return [results[j] for j in flocks]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        """``False`` for every slot: the flocks are PettingZoo envs, not Gymnasium wrappers."""
        return [False for _ in self._get_indices(indices)]

    def render(self, mode: str | None = None) -> np.ndarray | None:
        """Render flock 0 (its ``render_mode``; ``None`` without one)."""
        if self.render_mode is None:
            return None
        return self.envs[0].render()

    def __repr__(self) -> str:
        return (
            f"FlockVecEnv(flock_sizes={self.flock_sizes}, num_envs={self.num_envs}, "
            f"batched={self.physics is not None}, vectorised={self.bookkeeping is not None})"
        )


class ScaledActions(VecEnvWrapper):
    r"""Policy actions in units of ``scale``: the env receives ``force = scale * action``.

    A Gaussian policy starts with outputs of order ``0.01`` (SB3's orthogonal init of
    the action layer) and explores with ``exp(log_std_init)``. The paper's speed
    forces near ``v0`` are ``1e-3``--``1e-1`` and a constant bias of ``0.01`` shifts
    every bird's speed by ``0.5 v0`` in 50 time units, so raw force units make the
    untrained policy a strong speed controller of its own. Rescaling the actions
    puts the policy's natural output range on the forces that matter. The action
    space becomes ``Box(-a_max / scale, a_max / scale)``.

    Args:
        venv: the vec env (e.g. :class:`FlockVecEnv`).
        scale: force per unit action (> 0).
    """

    def __init__(self, venv: VecEnv, scale: float) -> None:
        scale = float(scale)
        if not np.isfinite(scale) or scale <= 0:
            raise ValueError(f"scale={scale!r}: must be a finite number > 0")
        space = venv.action_space
        action_space = spaces.Box(
            low=(space.low / scale).astype(space.dtype),
            high=(space.high / scale).astype(space.dtype),
            shape=space.shape,
            dtype=space.dtype,
        )
        super().__init__(venv, action_space=action_space)
        self.scale = scale

    def step_async(self, actions: np.ndarray) -> None:
        """Forward ``scale * actions``."""
        self.venv.step_async(np.asarray(actions, dtype=np.float64) * self.scale)

    def reset(self) -> np.ndarray:
        """Reset the wrapped env."""
        return self.venv.reset()

    def step_wait(self) -> VecEnvStepReturn:
        """Step the wrapped env."""
        return self.venv.step_wait()
