r"""Flock (``flock_v0``): speed control of a 3D self-propelled-particle flock.

==================  ==================================================================
Import              ``from flockenv import flock_v0`` (``flock_v1``, ``flock_v2``: tasks)
Actions             continuous, one scalar per bird
Parallel API        yes (``flock_v0.parallel_env``); AEC via ``flock_v0.env``
Manual control      no
Agents              ``agents = ["bird_0", ..., "bird_{N-1}"]``, ``N = L**3``
Action shape        ``(1,)``
Action values       ``[-a_max, a_max]`` (default ``a_max = 5``)
Observation shape   ``(k,)``, ``k = 2 + len(features)`` (default 5)
Observation values  bounded, see the index table
Gymnasium           ``flockenv/Flock-v0``, ``-v1``, ``-v2`` (centralised view)
==================  ==================================================================

``flock_v2`` is the task as it is evaluated and trained (``flock_v1``'s physics and
reward, a warm start, ten physics steps per decision, episodes per flock size): the
``flock_v2`` column of the Arguments table and the Version History.

Description
-----------
``N`` birds fly in a periodic cube at density 1 with the dynamics of Cavagna et
al., *Marginal speed confinement* (Methods, eq. 18)::

    v_i(t+dt) = v_i + dt [F_int + F_sc] + sqrt(2 T dt) zeta_i,   x_i(t+dt) = x_i + dt v_i(t)
    F_int     = -J sum_j n_ij (v_i - v_j)

with ``n_ij = 1`` iff ``r_ij < r_c`` (metric) or ``j`` is one of the ``n_c`` nearest.

Alignment and noise are the environment; each bird (agent) controls only its
speed, through the speed-control force ``F_sc = f_i v_hat_i``. The paper's laws
are policies in this action space (``baselines/``): linear ``f = 2 g (v0 - |v|)``,
marginal ``f = 8 lam |v| (v0^2 - |v|^2)^3 / v0^6``. The team is rewarded for what
real starling flocks achieve: scale-free speed correlations (``xi ~ L``) *and*
a group speed that stays at ``v0`` whatever the flock size -- the pair of traits
linear control cannot have at once (weak ``g``: the mean speed drifts up in small
flocks, eq. 7; stiff ``g``: ``xi`` saturates at ``sqrt(J n_c / g)``, eq. 5).

Action Space
------------
``Box(-a_max, a_max, (1,), float32)`` per bird: the scalar force ``f_i`` along the
bird's own velocity, in the units of the paper's ``F_sc`` (speed per time).
Out-of-range values are clipped to ``[-a_max, a_max]``. NaN/inf values, a shape
other than ``(1,)`` (a 0-d scalar is accepted), and missing or unknown agents raise
``ValueError`` naming the agent. The force is held for ``substeps`` physics
steps (sample-and-hold); its direction follows ``v_hat_i`` at every substep. A
force larger than ``|v_i| / dt`` reverses the bird (no error).

Observation Space
-----------------
``Box(low, high, (k,), obs_dtype)`` per bird, dimensionless (speeds in units of
the bird's own ``v0_i``). Columns 0 and 1 are always ``speed`` and ``ref_speed``;
the rest are ``features`` in the order given (default
``("nbr_speed", "alignment", "nbr_count")``):

======  ==============  ===============================================  =======================
index   feature         definition                                       bounds
======  ==============  ===============================================  =======================
[0, 1)  ``speed``       ``|v_i| / v0_i``                                 ``[0, speed_obs_max]``
[1, 2)  ``ref_speed``   ``v0_i / v0``                                    ``[0, 4]``
[2, 3)  ``nbr_speed``   ``mean_j |v_j| / v0_i`` over the neighbours      ``[0, speed_obs_max]``
[3, 4)  ``alignment``   cosine between ``v_i`` and ``sum_j v_j``         ``[-1, 1]``
[4, 5)  ``nbr_count``   ``min(n_i, 64) / 64``                            ``[0, 1]``
======  ==============  ===============================================  =======================

Further optional features: ``speed_diff`` ``(|v_i| - mean_j |v_j|) / v0_i``,
``mean_speed`` ``s / v0``, ``polarization`` ``Phi``, ``time`` ``cycle / max_cycles``
(see :mod:`flockenv.env.spaces`). Values are clipped to the bounds. The
neighbour features read ``env.sim.neighbours``, the list the physics step itself
uses (:mod:`flockenv.sim.neighbour_list`): observing builds no list of its own.

Rewards
-------
Every bird receives the shared team reward, minus an optional individual term:

.. math::

    r_i = w_\mathrm{corr}\,\frac{\xi}{L}
          - w_\mathrm{drift}\left(\frac{s_t - \bar v_0}{\bar v_0}\right)^2
          - w_\mathrm{ind}\left(\frac{|v_i| - v_{0,i}}{v_{0,i}}\right)^2

``s_t`` is the group mean speed after this step, ``xi`` the eq. (17) correlation
length of the speed fluctuations (``C(r)`` of eq. 15 over all pairs, bins
``corr_dr``; bins with fewer than ``corr_min_pairs * N`` ordered pairs count as
empty) refreshed every ``corr_every`` steps, ``L`` the longest box side.

Three options change the two terms (``flock_v1`` sets all three):

* ``corr_norm="reference"``: the correlation term is ``xi / xi_ref`` instead of
  ``xi / L``, with ``xi_ref`` the massless reference of the box (eq. 17 on the
  expected ``C(r)`` of the lattice speed field without speed control,
  :func:`flockenv.theory.massless_correlation_length`). 1 means "as correlated as
  an uncontrolled flock", in every box, so sizes weigh alike (``xi / L`` of even
  the massless field falls with ``L`` at these sizes).
* ``drift_tau > 0``: the drift penalty is charged on ``s_avg``, the moving average
  ``s_avg += alpha (s_t - s_avg)``, ``alpha = 1 - exp(-substeps dt / drift_tau)``,
  started at the reset speed. The average keeps a fraction
  ``~ tau_s / (tau_s + drift_tau)`` of the variance of ``s`` (``tau_s`` its
  correlation time), so the penalty charges the *drift* of the mean speed plus that
  much of the width of ``P(s)``, instead of the whole width. It is small only where
  ``s`` relaxes faster than ``drift_tau``: marginal control at ``N = 27`` relaxes
  slowly, and there ``E|s_avg - v0| / v0`` measured 7-8 % at a mean ``s / v0`` of
  0.99-1.004 (``drift_tau = 50``).
* ``drift_power=1``: the penalty is ``|s - v0| / v0``, proportional to the drift
  (``2``: its square).

What it does to the optimum: under ``flock_v0``'s reward (``xi / L``, per-step
squared penalty) a law that pins the mean speed but lets ``s`` fluctuate widely is
charged the whole ``Var(s)``; under ``flock_v1``'s it is scored nearer to the
frontier's two axes, ``xi / xi_ref`` at its box and the drift of its mean speed, at
the exchange rate of the regime map's tolerances (5 % of correlation = 2 % of drift),
plus the part of the speed width the 50-unit average keeps.
Defaults ``w_corr = 1, w_drift = 3, w_ind = 0``: under them, averaged over flock
sizes, the marginal law earns more than the linear law at every
``g in {1e-3, 1e-2, 1e-1, 1}`` (README, ``flockenv evaluate``). A step that ends
on a numerical instability also subtracts ``unstable_penalty``. ``infos[agent]``
(one dict object shared by all birds when ``w_ind = 0``) holds every term:
``corr_term, drift_term, drift_penalty, individual_term`` (mean over birds),
``team_reward, xi, xi_over_L, xi_lower_bound, xi_age, mean_speed, s_over_v0,
polarization, t, cycle, unstable``, ``drift_speed`` (the speed the penalty is
charged on: ``s_t`` or ``s_avg``) and,
with ``corr_norm="reference"``, ``xi_ref`` and ``xi_ratio`` (``xi / xi_ref``). Every
value is a number (``float``, ``int``, ``bool``) or a numeric array, so clients that
stack infos into tensors (TorchRL's ``PettingZooWrapper``, SuperSuit's vector envs)
take them; the credit in use is ``env.config.credit``.

**Credit** (``credit``). ``"team"`` (default): every bird gets the team reward ``G``
as above. ``"difference"``: bird ``i`` instead receives the scaled difference reward
(Wolpert & Tumer)

.. math::

    r_i = N\,[G(z) - G(z_{-i})]
          - w_\mathrm{ind}\left(\frac{|v_i| - v_{0,i}}{v_{0,i}}\right)^2

with ``G`` the team reward and ``z_-i`` the counterfactual flock *without bird i*
(removal: the others keep their positions and velocities, same box, ``L`` and
``xi_ref``; the group speed (or its moving average: averaging is linear, so the
average without bird ``i`` is exact from per-bird averages) and, with
``v0_spread > 0``, the reference speed ``v0_bar`` are the others' means; ``xi`` is the
exact eq. (17) value of the ``N - 1`` birds, their fluctuations about their own mean,
pair threshold ``corr_min_pairs * (N - 1)``).
``G`` moves by ``O(1/N)`` when one bird acts; ``N D_i`` is ``O(1)``, on the scale of
``G``, and depends on bird ``i``'s own velocity exactly as ``N G`` does (factored).
Both terms are exact (one O(N^2) pair pass, :mod:`flockenv.observables.leave_one_out`);
the correlation part is refreshed with ``xi`` and held in between, the drift part
is per step. An unstable step charges every bird ``unstable_penalty``. It needs the
exact ``C(r)``: ``corr_method="fast"`` (or ``"auto"`` above ``N = 8192``) raises
``ConfigError``. The info then also holds ``credit_corr`` and ``credit_drift``, the
``(N,)`` arrays (bird order) of the two parts of ``N D_i`` (the reward is their sum,
less the penalties); ``team_reward`` and the terms above are still ``G``'s. See
:mod:`flockenv.env.rewards` for the formulas and the smoothness of ``D_i``.

``"impulse"``: the same correlation part; the drift part is charged against the
flock without bird ``i``'s *control impulse* ``J_i = sum_t f_i h`` (``h`` the env
step, ``f_i`` the applied force): group speed ``s - J_i / N`` (moving averages with
``drift_tau > 0``), ``N D_i^drift = -N w_drift [d(s) - d(s - J_i / N)]``. Why: the
alignment term conserves ``sum_j v_j``, so a bird's speed kick leaves its own offset
``|v_i| - s`` within about half a time unit but stays in the group speed for tens
of time units (under marginal control on ``flock_v1`` flocks, 93 % of ``N`` times
the kick after 1 time unit, 35 % after 30); the removal counterfactual sees only
the first part. First order in the forces (the others' response to the kick is not
subtracted); a bird whose force has been zero since the reset gets no drift part.
``J_i`` restarts at 0 on every reset.

Starting State
--------------
``init="lattice"`` (default of ``flock_v0`` and ``flock_v1``): the paper's start, a
cubic lattice of spacing 1 with every velocity ``v0_i x_hat``. ``init="random"``:
uniform positions, isotropic directions. ``warm_start="marginal"`` (or ``"linear"``,
``"quartic"``, ``"zero"``): a state thermalised for ``warm_start_time`` under that
built-in law, computed once per ``(physics, law, seed)`` and cached on disk
(:mod:`flockenv.env.snapshots`); a reset draws one of ``n_snapshots`` and gives it a
fresh noise stream from the reset seed (``flock_v2``'s default: the marginal law
``lam = 0.01`` for 200 time units). ``reset(options={"state": SimState})`` starts from
a given state, ``options={"snapshot_index": k}`` picks a snapshot; any other option key
raises ``ValueError`` naming it and the valid keys (:data:`RESET_OPTIONS`; only the key
``"options"`` of PettingZoo's API-test probe is accepted and ignored).

``options={"state_only": True}`` (with any of the others) starts a *state-only* episode,
one run for its trajectory and end state alone (the burn-in of a policy's evaluation:
:func:`flockenv.rollout.run_episode` with ``state_only=True``): ``xi`` is neither computed
at the reset nor refreshed (it reads NaN) and the step assembles no reward. Why: the
``O(N^2)`` pair pass of ``xi`` is about a fifth of a 1024-bird episode's time, and
nothing of the dynamics or the observations reads it. The physics, observations,
counters, truncation and termination are the ordinary episode's bit for bit (so are the
moving averages and the impulses); the rewards are NaN and the info holds only ``t``,
``cycle`` and ``unstable``. A reset asks for it each time, and every reset recomputes
what a state-only episode left out (``xi``, the averages, the impulses, the counters),
so an episode continued from its end state (``options={"state": ...}``) is the same.

Episode End
-----------
Truncation after ``max_cycles`` env steps (``flock_v2``: per flock size, note 2 of the
Arguments). Termination when the integration
becomes unstable (a speed above ``max_speed_factor * max(v0)`` or non-finite);
``infos[agent]["unstable"]`` is then ``True`` and the state is the last good one.
All agents leave together.

Arguments:
----------
``parallel_env(**kwargs)``, ``env(**kwargs)``, ``raw_env(**kwargs)``; every argument
is a field of :class:`~flockenv.env.config.FlockEnvConfig` and a YAML key
(``configs/env/*.yaml``). Physics units: lengths in lattice spacings, time in
``1/J``. Column ``default``: ``flock_v0``'s; column ``flock_v2``: the task's
(:data:`~flockenv.env.config.FLOCK_V2_DEFAULTS`). ``flock_v1`` has ``flock_v2``'s values
except ``substeps = 1``, ``corr_every = 100``, ``corr_method = "auto"``, ``warm_start =
"none"`` (the lattice start) and ``max_cycles = 20000`` for every size.

1. With a ``box``, ``L`` reads the box's longest side (the ``L`` of ``xi / L``), whatever
   ``L`` was given; the physics ignores ``L`` then.
2. ``flock_v2``'s ``max_cycles`` follows the flock unless given: ``clip(round(2.05e6 / N),
   2000, 20000)`` env steps (:data:`~flockenv.env.config.FLOCK_V2_EPISODE`), 20000 (2000
   time units) at ``N = 27``, 2002 (200.2 time units) at ``N = 1024``.

=====================  =============  ================  ============================================
argument               default        flock_v2          meaning
=====================  =============  ================  ============================================
``L`` / ``box``        8 / None       64 / (64, 4, 4)   cube side / box ``(L1, L2, L3)`` (note 1)
``J``                  1.0            1.0               alignment strength
``interaction``        "metric"       "metric"          or "topological" (``n_c`` nearest)
``r_c``, ``n_c``       1.2, 6         1.2, 6            metric radius, topological count
``v0``, ``v0_spread``  1.0, 0.0       0.1, 0.0          reference speed, spread of the ``v0_i``
``T``                  0.01           5e-4              effective temperature
``dt``                 0.01           0.01              physics time step
``init``               "lattice"      "lattice"         "random" or "snapshot" (``init_file``)
``neighbours``         "auto"         "auto"            neighbour method (speed only)
``max_speed_factor``   20.0           20.0              instability threshold
``substeps``           1              10                physics steps per env step (sample-and-hold)
``max_cycles``         1000           per size          env steps per episode (note 2)
``a_max``              5.0            0.5               action clip
``features``           see above      see above         optional observation features
``speed_obs_max``      4.0            4.0               clip of speed-like observations
``obs_dtype``          "float32"      "float32"         or "float64"
``w_corr``             1.0            1.0               weight of ``xi / L``
``w_drift``            3.0            2.5               weight of ``((s - v0)/v0)^2``
``w_ind``              0.0            0.0               weight of ``((|v_i| - v0_i)/v0_i)^2``
``corr_norm``          "L"            "reference"       ``xi / L`` or "reference": ``xi / xi_ref``
``drift_tau``          0.0            50.0              averaging time of the drift (0: ``s_t``)
``drift_power``        2              1                 penalty ``|drift|^p``, ``p`` = 1 or 2
``corr_every``         50             10                env steps between ``xi`` refreshes
``corr_dr``            0.25           0.25              ``C(r)`` bin width
``corr_method``        "auto"         "exact"           all pairs up to N = 8192, FFT above
``credit``             see above      see above         "team" (default), "difference" or "impulse"
``unstable_penalty``   1.0            1.0               reward subtracted on an unstable step
``warm_start``         "none"         "marginal"        thermalising law of the snapshots
``warm_start_time``    100.0          200.0             thermalisation time
``warm_start_g/lam``   1.0 / 1.0      1.0 / 0.01        parameters of the thermalising law
``warm_start_seed``    0              0                 seed of snapshot 0
``n_snapshots``        1              1                 snapshot pool size
``snapshot_dir``       None           None              cache folder
``render_mode``        None           None              "human" or "rgb_array"
``render_size``        320            320               image side (pixels)
=====================  =============  ================  ============================================

Driving many envs in lock step
------------------------------
A collector that steps many flocks at once (:class:`flockenv.wrappers.sb3.FlockVecEnv`,
:func:`flockenv.rollout.run_episodes_batched`) runs their physics in one
:class:`~flockenv.sim.BatchSimulation` call and, for the flocks it can serve, does the rest
of ``step_array`` for all of them at once (:mod:`flockenv.env.batch`). Such a driver uses
the env through this interface only (``tests/env/test_batch_interface.py`` holds those
modules to it), and the env continues exactly as after its own ``step_array``:

* ``env.sim``: the driver may install a view of its batch (after each reset, which builds
  the env a fresh ``Simulation``).
* ``env.episode`` (:class:`EpisodeState`): the counters ``cycle``, ``xi_age``, ``done``
  and ``xi``, one object for the env's life. The driver holds it from the start and
  advances ``cycle`` and ``xi_age`` by plain assignment: sharing costs no call per step.
* :meth:`~FlockParallelEnv.step_constants`: clip bounds, averaging rate, feature radius
  and ``v0_bar``, read after each reset.
* :meth:`~FlockParallelEnv.share_speed_averages`: the moving averages move into the
  driver's flat buffer once; the env and the driver update them there in place.
* :meth:`~FlockParallelEnv.refresh_xi` on the steps due, and
  :meth:`~FlockParallelEnv.end_episode` on the step that ends the episode.

The step's scratch (group speed and polarisation, last info, feature buffer, per-bird
penalties) is not shared: the env recomputes it before any use.

Version History
---------------
* v0: initial release (flockenv 0.1.0).
* v0 (unreleased): unknown ``reset(options=...)`` keys raise ``ValueError`` (they
  were ignored); local features read the simulation's own neighbour list, so a
  topological observation no longer builds a second ``n_c`` table (same values);
  NumPy integer seeds are accepted and bad seeds (negative, non-integer) raise a
  ``ValueError`` naming the value; a ``None`` action is reported as ``None`` (not
  as NaN); the Gymnasium view takes ``(N, 1)`` actions like ``step_array``;
  ``render_mode="human"`` without a display logs a warning (logger ``flockenv.env``)
  instead of doing nothing.
* v0 (unreleased): ``credit="difference"``: exact difference rewards ``N D_i``
  (bird removal); infos gain ``credit`` (and, under difference credit,
  ``credit_corr``, ``credit_drift``). The default ``credit="team"`` is unchanged.
* v0 (unreleased): ``credit="impulse"`` (drift part against the bird's control
  impulse, correlation part as ``"difference"``).
* v0 (unreleased): reward options ``corr_norm``, ``drift_tau``, ``drift_power``
  (defaults: the v0 reward, unchanged); infos gain ``drift_speed`` (and ``xi_ref``,
  ``xi_ratio``).
* v1 (unreleased, ``flockenv.flock_v1``): the same env with the task moved to where
  linear and marginal control separate (:data:`flockenv.env.config.FLOCK_V1_DEFAULTS`,
  each value with its reason): ``tau = T / v0^2 = 0.05`` (``v0 = 0.1``,
  ``T = 5e-4``), box ``64 x 4 x 4``, ``a_max = 0.5``, reward
  ``xi / xi_ref - 2.5 |s_avg / v0 - 1|`` (``drift_tau = 50``), ``corr_every = 100``,
  ``max_cycles = 20000``. Its evaluation and training mix add the drift end, ``N = 27``
  (``configs/eval/flock_v1.yaml``).
* v0, v1 (unreleased): the engine's noise is an exact ziggurat instead of Box–Muller:
  the same law, other normals, so a seed gives another (equally distributed)
  episode than in earlier releases. Spaces, rewards and infos are unchanged.
* v0, v1 (unreleased): infos hold numbers only: ``credit`` left them (it is
  ``env.config.credit``), so TorchRL's ``PettingZooWrapper`` accepts the env.
* v0, v1 (unreleased): the physics' Verlet list picks its skin at each rebuild
  (``SimConfig.adaptive_skin``, on in the env; ``skin`` is its largest value):
  faster steps, the same episodes bit for bit.
* v2 (unreleased, ``flockenv.flock_v2``): ``flock_v1``'s physics, observations, reward
  and weights with the protocol the task is evaluated and trained under as its defaults
  (:data:`flockenv.env.config.FLOCK_V2_DEFAULTS`), so that ``flock_v2.parallel_env()`` with
  no arguments is the task: ``substeps = 10`` (a decision every 0.1 time units),
  ``corr_every = 10`` (``xi`` every time unit), ``corr_method = "exact"``, a warm start
  from a flock thermalised under the reference law (``warm_start = "marginal"``,
  ``warm_start_lam = 0.01``, 200 time units) instead of the lattice, and ``max_cycles``
  following the flock (2000 time units at ``N = 27``, 200.2 at ``N = 1024``; note 2 of
  the Arguments). ``flock_v1``'s defaults are unchanged (they alter what an existing call
  returns: a new version, not an edit). Gymnasium ids ``flockenv/Flock-v1`` and
  ``flockenv/Flock-v2`` (:data:`flockenv.env.gym_env.ENV_IDS`).
* v0, v1, v2 (unreleased): with a ``box``, ``config.L`` reads the box's longest side (it
  read the cube side default, 8, for ``flock_v1``'s ``64 x 4 x 4``). The physics ignores
  ``L`` when a box is given: observations and rewards are bit for bit unchanged; the
  snapshot cache keys of box configs change (their snapshots are recomputed once, the same
  states).
* v0, v1, v2 (unreleased): reset option ``state_only`` (Starting State): an episode run
  for its state alone, with no ``xi`` and NaN rewards; the evaluation burns a policy in
  this way. Episodes without the option are unchanged.

Fast path
---------
Trainers should use :meth:`FlockParallelEnv.reset_array` and
:meth:`FlockParallelEnv.step_array` (``(N,)`` actions in, ``(N, k)`` observations
and ``(N,)`` rewards out); the dict API is a thin edge over them. For
Stable-Baselines3, :class:`flockenv.wrappers.sb3.FlockVecEnv` makes every bird of
one or more flocks (of different sizes) one slot of a native ``VecEnv`` over this
path (parameter sharing; seeding, ``terminal_observation`` and
``TimeLimit.truncated`` as SB3 expects; the slots with nothing to report share one
read-only empty info dict); ``agents/train_ppo.py`` trains on it.

Example:
    >>> from flockenv.env.flock import parallel_env
    >>> env = parallel_env(L=4, max_cycles=3)
    >>> obs, infos = env.reset(seed=0)
    >>> len(env.agents), obs["bird_0"].shape
    (64, (5,))
    >>> actions = {a: env.action_space(a).sample() for a in env.agents}
    >>> obs, rewards, terms, truncs, infos = env.step(actions)
    >>> sorted(infos["bird_0"])[:3]
    ['corr_term', 'cycle', 'drift_penalty']
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from typing import Any, NamedTuple

import numpy as np
from gymnasium.utils import EzPickle, seeding
from numpy.typing import NDArray
from pettingzoo import ParallelEnv
from pettingzoo.utils import parallel_to_aec, wrappers

from flockenv.env import rewards as R
from flockenv.env.config import EXACT_XI_MAX_N as _EXACT_XI_MAX_N
from flockenv.env.config import FlockEnvConfig
from flockenv.env.features import COLUMNS, NeighbourFeatures, clip_actions, speed_summary
from flockenv.env.inputs import actions_from_dict, check_seed, reject_none
from flockenv.env.render import HumanViewer, render_frame
from flockenv.env.snapshots import thermalised_state
from flockenv.env.spaces import action_space
from flockenv.observables.correlation import (
    ExactCorrelationLength,
    correlation_length,
    speed_correlation_counts,
)
from flockenv.sim import SimState, Simulation, SimulationUnstableError
from flockenv.sim.rng import noise_key

#: ``corr_method="auto"`` computes C(r) over all pairs up to this many birds
#: (defined in :mod:`flockenv.env.config`, which checks ``credit`` against it).
EXACT_XI_MAX_N = _EXACT_XI_MAX_N

#: The keys ``reset(options=...)`` understands; any other raises ``ValueError``
#: (a misspelt key would otherwise silently give a different start) ...
RESET_OPTIONS = ("snapshot_index", "state", "state_only")
#: ... except these, accepted and ignored: PettingZoo's conformance tests (``api_test``,
#: ``parallel_api_test``) call ``reset(seed=0, options={"options": 1})`` to probe that
#: reset takes options, and a conforming env must survive it.
PROBE_OPTIONS = ("options",)

AgentID = str
ObsArray = NDArray[np.floating]
_LOG = logging.getLogger("flockenv.env")


__all__ = ["EpisodeState", "FlockParallelEnv", "StepConstants", "env", "parallel_env", "raw_env"]


class EpisodeState:
    """The counters and ``xi`` of an env's episode (:attr:`FlockParallelEnv.episode`).

    One object per env, created with it and updated in place by its resets and steps,
    never replaced: a lock-step driver (:class:`flockenv.env.batch.LockstepBookkeeping`,
    behind :class:`flockenv.wrappers.sb3.FlockVecEnv` and
    :func:`flockenv.rollout.run_episodes_batched`) holds it from the start and reads
    and writes plain attributes, so that sharing it costs no call per step. The values
    are Python scalars (they go into the infos as they are).

    Attributes:
        cycle: env steps taken in the episode (``info["cycle"]``). A driver that does
            the env's post-physics step in its stead advances it, with ``xi_age``.
        done: no episode is running (before the first reset, and once the episode
            has ended); written by the env only (:meth:`FlockParallelEnv.end_episode`).
        xi: the correlation length in force (``info["xi"]``), written by
            :meth:`FlockParallelEnv.refresh_xi`.
        xi_lower: ``xi`` is only a lower bound (``info["xi_lower_bound"]``).
        xi_age: env steps since ``xi`` was computed (0 on the step that refreshed it).
        state_only: the episode is run for its state only (reset option ``state_only``,
            module doc): ``xi`` stays NaN and is not refreshed, a driver computes no
            rewards that mean anything. Written by the env's reset only.
    """

    __slots__ = ("cycle", "done", "state_only", "xi", "xi_age", "xi_lower")

    def __init__(self) -> None:
        self.cycle = 0
        self.done = True
        self.xi = 0.0
        self.xi_lower = False
        self.xi_age = 0
        self.state_only = False

    def __repr__(self) -> str:
        return (
            f"EpisodeState(cycle={self.cycle}, done={self.done}, xi={self.xi!r}, "
            f"xi_lower={self.xi_lower}, xi_age={self.xi_age}, state_only={self.state_only})"
        )


class StepConstants(NamedTuple):
    """What the env's post-physics step reads that stays fixed within an episode.

    :meth:`FlockParallelEnv.step_constants` returns it; a lock-step driver reads it
    after every reset and whenever the env's config object changes. The arrays are the
    env's own (read them, do not write them).

    Attributes:
        obs_low: ``(k,)`` float64 lower clip of the observation columns.
        obs_high: ``(k,)`` float64 upper clip.
        avg_rate: ``alpha = 1 - exp(-substeps dt / drift_tau)`` of the moving averages
            (from the config the env was built with; 1.0 without averaging).
        feature_r2: squared radius of the neighbour features (``r_c`` of the config
            the env was built with), ``None`` when the observation has none.
        v0_bar: the flock's mean reference speed ``v0_bar`` of the drift penalty (1.0
            before the first reset).
    """

    obs_low: np.ndarray
    obs_high: np.ndarray
    avg_rate: float
    feature_r2: float | None
    v0_bar: float


class FlockParallelEnv(ParallelEnv[AgentID, ObsArray, ObsArray], EzPickle):
    """PettingZoo parallel env over one flock (the module docstring is its doc page).

    Args:
        config: a :class:`~flockenv.env.config.FlockEnvConfig` (optional).
        **kwargs: fields of :class:`~flockenv.env.config.FlockEnvConfig`; they
            override ``config``. Unknown names raise ``ConfigError``.

    Attributes:
        config: the validated configuration.
        layout: the observation layout (:class:`~flockenv.env.spaces.ObservationLayout`).
        sim: the running :class:`~flockenv.sim.Simulation` (after ``reset``); a
            lock-step driver may install a view of its batch instead
            (:class:`~flockenv.env.batch.LockstepFlock`).
        n_birds: ``N``.
        episode: the episode's counters and ``xi`` (:class:`EpisodeState`), one
            object for the env's life, shared with lock-step drivers.
    """

    metadata: dict[str, Any] = {
        "name": "flock_v0",
        "render_modes": ["human", "rgb_array"],
        "is_parallelizable": True,
        "render_fps": 15,
    }

    def __init__(self, config: FlockEnvConfig | None = None, **kwargs: Any) -> None:
        EzPickle.__init__(self, config, **kwargs)
        base = config.to_dict() if config is not None else {}
        self.config = FlockEnvConfig.from_dict({**base, **kwargs})
        c = self.config
        self.render_mode = c.render_mode
        self._sim_config = c.sim_config()
        self.layout = c.layout
        self.n_birds = self._sim_config.N
        self.box = self._sim_config.box_array
        self.length = float(np.max(self.box))
        #: What xi is divided by in the correlation term: L, or (corr_norm="reference")
        #: the massless reference xi_ref of this box (it depends on the box and bins only).
        self.xi_norm = R.correlation_norm(self.box, c)
        self.possible_agents: list[AgentID] = [f"bird_{i}" for i in range(self.n_birds)]
        self._possible_set = frozenset(self.possible_agents)
        self.agents: list[AgentID] = []
        # One space object for every bird, built once: PettingZoo checks identity.
        self._obs_space = self.layout.bird_space()
        self._act_space = action_space(c.a_max)
        self.observation_spaces = dict.fromkeys(self.possible_agents, self._obs_space)
        self.action_spaces = dict.fromkeys(self.possible_agents, self._act_space)
        self._cols = self.layout.features
        self._lo = self.layout.low.astype(np.float64)
        self._hi = self.layout.high.astype(np.float64)
        self._features = (
            NeighbourFeatures(self.box, c.r_c, c.skin, self.n_birds)
            if self.layout.needs_neighbours
            else None
        )
        self.sim: Simulation | None = None
        # The episode's counters and xi: one object for the env's life, updated in
        # place, so that a lock-step driver may hold it (module doc, "Driving many
        # envs in lock step").
        self.episode = EpisodeState()
        self._xi_loo = np.zeros(self.n_birds)  # credit="difference": xi without bird i
        self._xi_plan: tuple | None = None  # (geometry, ExactCorrelationLength) of _refresh_xi
        # credit="impulse": the speed each bird's control has put into the flock since the
        # reset, sum_t f_i h (length/time), and its moving average (drift_tau > 0).
        self._impulse = np.zeros(self.n_birds)
        self._impulse_avg = np.zeros(self.n_birds)
        self._force = np.zeros(self.n_birds)
        # drift_tau > 0: per-bird moving averages of |v_i| (their mean is the group's);
        # alpha = 1 - exp(-h / drift_tau) per env step of length h (sample-and-hold).
        self._speed_avg = np.zeros(self.n_birds)
        h = c.substeps * c.dt
        self._avg_rate = -math.expm1(-h / c.drift_tau) if c.drift_tau > 0 else 1.0
        self._v0_bar = 1.0  # the flock's mean v0_i, set by every reset
        self._viewer: HumanViewer | None = None
        self._np_random: np.random.Generator | None = None
        self._last_info: dict[str, Any] = {}

    # ------------------------------------------------------------------ spaces
    def observation_space(self, agent: AgentID):
        """The (shared) observation space of ``agent``."""
        return self.observation_spaces[agent]

    def action_space(self, agent: AgentID):
        """The (shared) action space of ``agent``."""
        return self.action_spaces[agent]

    @property
    def max_cycles(self) -> int:
        """Env steps per episode (settable: PettingZoo's API test assigns it)."""
        return self.config.max_cycles

    @max_cycles.setter
    def max_cycles(self, value: int) -> None:
        self.config = self.config.replace(max_cycles=int(value))

    @property
    def np_random(self) -> np.random.Generator:
        """The env's generator (seeded by ``reset(seed=...)``)."""
        if self._np_random is None:
            self._np_random, _ = seeding.np_random()
        return self._np_random

    # ------------------------------------------------------------------- reset
    def reset(
        self, seed: int | None = None, options: dict | None = None
    ) -> tuple[dict[AgentID, ObsArray], dict[AgentID, dict]]:
        """Start an episode; returns per-agent observations and infos."""
        obs, info = self.reset_array(seed=seed, options=options)
        return dict(zip(self.agents, obs, strict=True)), dict.fromkeys(self.agents, info)

    def reset_array(
        self, seed: int | None = None, options: dict | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Array form of :meth:`reset`: ``(obs (N, k), team info)``.

        Args:
            seed: seeds the env generator and the physics; the trajectory of the
                lattice start equals ``Simulation(config, seed)``.
            options: optional ``{"state": SimState}`` or ``{"snapshot_index": k}``, and
                ``{"state_only": True}``: a state-only episode (module doc, Starting
                State): no ``xi`` (NaN), no rewards, the same trajectory.

        Raises:
            ValueError: an option key outside :data:`RESET_OPTIONS` (and
                :data:`PROBE_OPTIONS`), or a bad value.
        """
        c = self.config
        seed = check_seed(seed)
        options = dict(options or {})
        unknown = sorted(
            str(k) for k in options if k not in RESET_OPTIONS and k not in PROBE_OPTIONS
        )
        if unknown:
            raise ValueError(
                f"reset: unknown option key(s) {unknown}; valid keys: {list(RESET_OPTIONS)}"
            )
        state_only = options.get("state_only", False)
        if not isinstance(state_only, bool | np.bool_):
            raise ValueError(
                f"options['state_only']: expected a bool, got {type(state_only).__name__}"
            )
        if seed is not None:
            self._np_random, _ = seeding.np_random(seed)
            sim_seed = int(seed)
        else:
            sim_seed = int(self.np_random.integers(2**63 - 1))
        state = options.get("state")
        if state is not None:
            if not isinstance(state, SimState):
                raise ValueError(
                    f"options['state']: expected a SimState, got {type(state).__name__}"
                )
            self.sim = Simulation(self._sim_config, state=state.copy())
        elif c.warm_start != "none":
            k = options.get("snapshot_index")
            if k is None:
                k = int(self.np_random.integers(c.n_snapshots)) if c.n_snapshots > 1 else 0
            if not 0 <= int(k) < c.n_snapshots:
                raise ValueError(f"options['snapshot_index']={k}: must be in [0, {c.n_snapshots})")
            snap = self.snapshot(int(k))
            key = noise_key(np.random.SeedSequence(sim_seed).spawn(2)[1])
            fresh = SimState(snap.pos, snap.vel, snap.v0, np.zeros(self.n_birds), 0, key)
            self.sim = Simulation(self._sim_config, state=fresh)
        else:
            self.sim = Simulation(self._sim_config, seed=sim_seed)
        self._sim_seed = sim_seed
        self._v0 = np.array(self.sim.v0)
        self._v0_bar = float(self._v0.mean())
        self._force[:] = 0.0
        self._impulse[:] = 0.0
        self._impulse_avg[:] = 0.0
        ep = self.episode
        ep.cycle = 0
        ep.done = False
        ep.state_only = bool(state_only)
        self.agents = list(self.possible_agents)
        if self._features is not None:
            self._features.invalidate()
        speed = self._speeds()
        self._speed_avg[:] = speed
        if ep.state_only:
            # Nothing of the dynamics or the observations reads xi: left out, NaN.
            ep.xi, ep.xi_lower, ep.xi_age = math.nan, False, 0
        else:
            self._refresh_xi()
        obs = self._observe(speed)
        info = self._state_info(False) if ep.state_only else self._rewards(speed, False)[1]
        self._last_info = info
        return obs, info

    def snapshot(self, index: int = 0) -> SimState:
        """Warm-start snapshot ``index`` (computed on first use, then read from the cache)."""
        c = self.config
        if c.warm_start == "none":
            raise ValueError("snapshot: this env has warm_start='none'")
        return thermalised_state(
            c.warm_sim_config(), c.warm_start_steps, c.warm_start_seed + index, c.snapshot_dir
        )

    # -------------------------------------------------------------------- step
    def step(
        self, actions: Mapping[AgentID, Any]
    ) -> tuple[
        dict[AgentID, ObsArray],
        dict[AgentID, float],
        dict[AgentID, bool],
        dict[AgentID, bool],
        dict[AgentID, dict],
    ]:
        """Advance one env step with one action per live agent (see the doc page)."""
        force = self._actions_from_dict(actions)
        agents = self.agents
        obs, rew, term, trunc, info = self.step_array(force)
        obs_d = dict(zip(agents, obs, strict=True))
        rew_d = dict(zip(agents, rew.tolist(), strict=True))
        term_d = dict.fromkeys(agents, term)
        trunc_d = dict.fromkeys(agents, trunc)
        if self.config.w_ind > 0:
            ind = self._last_individual.tolist()
            info_d = {
                a: {**info, "individual_penalty": x} for a, x in zip(agents, ind, strict=True)
            }
        else:
            info_d = dict.fromkeys(agents, info)
        return obs_d, rew_d, term_d, trunc_d, info_d

    def step_array(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, bool, bool, dict[str, Any]]:
        """Array form of :meth:`step`.

        Args:
            actions: ``(N,)`` or ``(N, 1)`` speed forces (clipped to ``a_max``).

        Returns:
            ``(obs (N, k), rewards (N,) float64, terminated, truncated, team info)``.

        Raises:
            ValueError: wrong shape or a non-finite action (naming the bird).
            RuntimeError: no episode running (call ``reset``).
        """
        ep = self.episode
        if self.sim is None or ep.done:
            raise RuntimeError("step: no episode is running; call reset() first")
        reject_none(actions, self.possible_agents)
        a = np.asarray(actions, dtype=np.float64)
        n = self.n_birds
        if a.shape not in ((n,), (n, 1)):
            raise ValueError(f"actions: expected shape ({n},) or ({n}, 1), got {a.shape}")
        bad = clip_actions(a.reshape(n), float(self.config.a_max), self._force)
        if bad >= 0:
            raise ValueError(
                f"action of {self.possible_agents[bad]} is not finite: {a.reshape(n)[bad]!r}"
            )
        self.sim.set_speed_force(self._force)
        terminated = False
        try:
            self.sim.step(self.config.substeps)
        except SimulationUnstableError as exc:
            terminated = True
            self._unstable_reason = str(exc)
        ep.cycle += 1
        truncated = not terminated and ep.cycle >= self.config.max_cycles
        speed = self._speeds()
        if self.config.credit == "impulse":
            # The held force f_i changed |v_i| by f_i h over the step (F = f_i v_hat_i); the
            # alignment term conserves sum_j v_j, so that speed stays in the flock.
            self._impulse += self._force * (self.config.substeps * self.config.dt)
            if self.config.drift_tau > 0:
                self._impulse_avg += self._avg_rate * (self._impulse - self._impulse_avg)
        if self.config.drift_tau > 0:
            self._speed_avg += self._avg_rate * (speed - self._speed_avg)
        ep.xi_age += 1
        if ep.state_only:
            # A state-only episode (module doc): no xi, no rewards; the rest as below.
            obs = self._observe(speed)
            rew, info = np.full(self.n_birds, math.nan), self._state_info(terminated)
        else:
            if ep.cycle % self.config.corr_every == 0:
                self._refresh_xi()
            obs = self._observe(speed)
            rew, info = self._rewards(speed, terminated)
        self._last_info = info
        if terminated or truncated:
            ep.done = True
            self.agents = []
        return obs, rew, terminated, truncated, info

    def _actions_from_dict(self, actions: Mapping[AgentID, Any]) -> np.ndarray:
        if self.episode.done and isinstance(actions, Mapping):
            raise RuntimeError("step: no episode is running; call reset() first")
        return actions_from_dict(actions, self.agents, self._possible_set)

    # ----------------------------------------------------------- observations
    def _speeds(self) -> np.ndarray:
        # One pass gives |v_i| (with the engine's rounding, so controllers acting on
        # it reproduce the built-in laws bit for bit), s and Phi.
        speed = np.empty(self.n_birds)
        self._s, self._phi = speed_summary(self.sim.vel, speed)
        return speed

    def _observe(self, speed: np.ndarray) -> np.ndarray:
        n = self.n_birds
        c = self.config
        out = np.empty((n, self.layout.size), dtype=np.float64)
        local = None
        if self._features is not None:
            # The simulation's own list, current for these positions: the next step
            # reuses it, so observing costs no neighbour build (a topological table is
            # built once per step, a Verlet list only when the step's rule says so).
            nbrs = self.sim.neighbours
            local = self._features.compute(self.sim.pos, self.sim.vel, speed, self._v0, nbrs)
        for k, name in enumerate(self._cols):
            if name == "speed":
                out[:, k] = speed / self._v0
            elif name == "ref_speed":
                out[:, k] = self._v0 / c.v0
            elif name in COLUMNS:
                out[:, k] = local[:, COLUMNS.index(name)]
            elif name == "mean_speed":
                out[:, k] = self._s / c.v0
            elif name == "polarization":
                out[:, k] = self._phi
            elif name == "time":
                out[:, k] = self.episode.cycle / c.max_cycles
        np.clip(out, self._lo, self._hi, out=out)
        return out.astype(self.layout.dtype, copy=False)

    # ----------------------------------------------------------------- reward
    def _refresh_xi(self) -> None:
        c = self.config
        if c.credit in ("difference", "impulse"):
            # Exact all pairs (the config rules out the FFT estimator): xi and, from the
            # same pair pass, xi of the flock without each bird.
            cc = R.correlation_credit(
                self.sim.pos, self.sim.vel, self.box, c.corr_dr, c.corr_min_pairs
            )
            ep = self.episode
            ep.xi, ep.xi_lower, self._xi_loo = cc.xi, cc.xi_lower_bound, cc.xi_loo
            ep.xi_age = 0
            return
        method = c.corr_method
        if method == "auto":
            # All pairs beat the FFT estimator here up to ~10^4 birds (0.06 s vs 0.45 s
            # at N = 4096 on 2 cores) and are exact.
            method = "exact" if self.n_birds <= EXACT_XI_MAX_N else "fast"
        # Bins holding fewer than corr_min_pairs ordered pairs per bird (r below the
        # nearest-neighbour distance) are treated as empty: their C(r) is noise, and a
        # negative first bin would make eq. (17) return xi = 0 for the whole snapshot.
        min_pairs = max(1, math.ceil(c.corr_min_pairs * self.n_birds))
        if method == "exact":
            # Set up once per geometry: the same bits as the general functions below,
            # without their per-call checks (~90 % of a 27-bird flock's refresh).
            plan = self._xi_plan
            key = (self.n_birds, tuple(self.box.tolist()), c.corr_dr, min_pairs)
            if plan is None or plan[0] != key:
                plan = self._xi_plan = (
                    key,
                    ExactCorrelationLength(self.n_birds, self.box, c.corr_dr, min_pairs),
                )
            xi, r0 = plan[1].compute(self.sim.pos, self.sim.vel)
        else:
            edges, num, cnt = speed_correlation_counts(
                self.sim.pos, self.sim.vel, self.box, dr=c.corr_dr, method=method
            )
            C = np.full(num.shape, np.nan)
            np.divide(num, cnt, out=C, where=cnt > 0)
            xi, r0 = correlation_length(0.5 * (edges[:-1] + edges[1:]), C, cnt, min_pairs)
        ep = self.episode
        ep.xi = float(xi) if math.isfinite(xi) else 0.0
        ep.xi_lower = bool(not math.isfinite(r0))
        ep.xi_age = 0

    def _state_info(self, terminated: bool) -> dict[str, Any]:
        # The info of a state-only episode: what says where it is and how it ended.
        return {"t": self.sim.t, "cycle": self.episode.cycle, "unstable": bool(terminated)}

    def _rewards(self, speed: np.ndarray, terminated: bool) -> tuple[np.ndarray, dict[str, Any]]:
        c = self.config
        ep = self.episode
        s = self._s
        # The speeds the drift penalty is charged on: instantaneous, or moving averages.
        drift_speed, drift_s = speed, s
        if c.drift_tau > 0:
            drift_speed = self._speed_avg
            drift_s = float(drift_speed.mean())
        drift = R.drift_penalty(drift_s, self._v0_bar, c.drift_power)
        xi_l = R.correlation_term(ep.xi, self.length)
        corr = R.correlation_term(ep.xi, self.xi_norm)
        team = R.team_reward(corr, drift, c.w_corr, c.w_drift)
        if terminated:
            team -= c.unstable_penalty
        # Numbers only (TorchRL and SuperSuit stack infos into arrays): the credit's name
        # is env.config.credit.
        extra: dict[str, Any] = {}
        if c.corr_norm == "reference":
            extra["xi_ref"] = self.xi_norm
            extra["xi_ratio"] = corr
        if c.credit in ("difference", "impulse"):
            if c.credit == "impulse":
                imp = self._impulse_avg if c.drift_tau > 0 else self._impulse
                drift_loo = R.impulse_drift_credit(drift_s, imp, self._v0_bar, c.drift_power)
            else:
                _, drift_loo = R.drift_credit(drift_speed, drift_s, self._v0, c.drift_power)
            corr_d, drift_d = R.difference_terms(
                self.n_birds,
                corr,
                self._xi_loo / self.xi_norm,
                drift,
                drift_loo,
                c.w_corr,
                c.w_drift,
            )
            rew = corr_d + drift_d
            if terminated:
                rew -= c.unstable_penalty
            extra["credit_corr"] = corr_d
            extra["credit_drift"] = drift_d
        else:
            rew = np.full(self.n_birds, team)
        ind_mean = 0.0
        if c.w_ind > 0:
            ind = R.individual_penalty(speed, self._v0)
            self._last_individual = ind
            rew -= c.w_ind * ind
            ind_mean = float(ind.mean())
        info = {
            "t": self.sim.t,
            "cycle": ep.cycle,
            "mean_speed": s,
            "s_over_v0": s / self._v0_bar,
            "polarization": self._phi,
            "xi": ep.xi,
            "xi_over_L": xi_l,
            "xi_lower_bound": ep.xi_lower,
            "xi_age": ep.xi_age,
            "drift_speed": drift_s,
            "corr_term": c.w_corr * corr,
            "drift_penalty": drift,
            "drift_term": -c.w_drift * drift,
            "individual_term": -c.w_ind * ind_mean,
            "team_reward": team,
            "unstable": bool(terminated),
            **extra,
        }
        return rew, info

    # ------------------------------------------------------ lock-step drivers
    def step_constants(self) -> StepConstants:
        """The values of the post-physics step that stay fixed within the episode.

        For lock-step drivers (module doc, "Driving many envs in lock step"): read
        after every reset (``v0_bar`` is the episode's) and when :attr:`config` is
        replaced; the other fields are fixed at construction.
        """
        feats = self._features
        return StepConstants(
            self._lo,
            self._hi,
            self._avg_rate,
            feats.r_c2 if feats is not None else None,
            self._v0_bar,
        )

    def share_speed_averages(self, buffer: np.ndarray | None) -> None:
        """Keep the per-bird moving averages of ``|v_i|`` (``drift_tau > 0``) in ``buffer``.

        For lock-step drivers: ``buffer`` (typically this flock's slice of a flat
        buffer over all flocks) receives the current averages and from then on is
        the env's own storage, which its steps and resets update in place. A driver
        that does the env's step in its stead
        (:class:`~flockenv.env.batch.LockstepBookkeeping`) updates the same memory,
        and the env continues from it. Call it once per driver, not per step.

        Args:
            buffer: ``(N,)`` float64 array, or ``None``: the env takes back storage
                of its own, a copy of the current values (so it no longer aliases a
                driver's buffer once the driver is done with it).

        Raises:
            ValueError: ``buffer`` is not an ``(N,)`` float64 array.
        """
        if buffer is None:
            self._speed_avg = np.array(self._speed_avg)
            return
        if (
            not isinstance(buffer, np.ndarray)
            or buffer.shape != (self.n_birds,)
            or buffer.dtype != np.float64
        ):
            raise ValueError(
                f"share_speed_averages: expected an ({self.n_birds},) float64 array, got "
                f"{getattr(buffer, 'shape', None)} {getattr(buffer, 'dtype', type(buffer))}"
            )
        buffer[:] = self._speed_avg
        self._speed_avg = buffer

    def refresh_xi(self) -> None:
        """Recompute ``xi`` from the current flock, as the step does every ``corr_every`` steps.

        Writes :attr:`episode`'s ``xi``, ``xi_lower`` and ``xi_age`` (0). For lock-step
        drivers, on the steps where :attr:`episode`'s ``cycle`` (already advanced)
        is a multiple of ``corr_every``.
        """
        self._refresh_xi()

    def end_episode(self, unstable_reason: str | None = None) -> None:
        """End the running episode as the env's own step does: every agent leaves.

        For lock-step drivers, on the step that terminated or truncated the episode;
        :meth:`step_array` raises until the next reset.

        Args:
            unstable_reason: the instability that terminated it (the message of the
                :class:`~flockenv.sim.SimulationUnstableError`), kept as the env's
                record of why; ``None`` for a truncation.
        """
        if unstable_reason is not None:
            self._unstable_reason = unstable_reason
        self.episode.done = True
        self.agents = []

    # -------------------------------------------------------------- rendering
    def frame(self) -> np.ndarray:
        """``(H, W, 3)`` uint8 image of the current flock (whatever ``render_mode``)."""
        if self.sim is None:
            raise RuntimeError("render: call reset() first")
        return render_frame(self.sim.pos, self.sim.vel, self.box, self.config.render_size)

    def render(self) -> np.ndarray | None:
        """``rgb_array``: the frame; ``human``: show it (no-op without a display); else None."""
        if self.render_mode is None:
            return None
        if self.render_mode == "rgb_array":
            return self.frame()
        if self._viewer is None:
            self._viewer = HumanViewer()
            if not self._viewer.available:
                # A log record, not a Python warning: Gymnasium's and PettingZoo's
                # conformance checks render every mode with warnings as errors.
                _LOG.warning(
                    "render_mode='human': no interactive matplotlib backend (no display?), "
                    "so frames are not shown; use render_mode='rgb_array' or "
                    "flockenv.env.render.record_episode to save them"
                )
        if self._viewer.available and self.sim is not None:
            info = self._last_info
            self._viewer.show(
                self.frame(),
                f"t = {self.sim.t:.2f}   s/v0 = {info.get('s_over_v0', 1.0):.4f}   "
                f"xi/L = {info.get('xi_over_L', 0.0):.3f}",
            )
        return None

    def close(self) -> None:
        """Close the viewer (if any)."""
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None

    # ---------------------------------------------------------------- pickling
    def __getstate__(self) -> dict[str, Any]:
        # Rebuilt from the current config (which includes a reassigned max_cycles),
        # then the running episode, if any, is restored exactly.
        d = {"_ezpickle_args": (self.config,), "_ezpickle_kwargs": {}}
        if self.sim is not None:
            e = self.episode
            d["_episode"] = {
                "state": self.sim.get_state(),
                "np_random": self._np_random,
                "cycle": e.cycle,
                "done": e.done,
                "agents": list(self.agents),
                "xi": (e.xi, e.xi_lower, e.xi_age),
                "state_only": e.state_only,
                "xi_loo": self._xi_loo.copy(),
                "speed_avg": self._speed_avg.copy(),
                "impulse": (self._impulse.copy(), self._impulse_avg.copy()),
                "sim_seed": self._sim_seed,
            }
        return d

    def __setstate__(self, d: dict[str, Any]) -> None:
        EzPickle.__setstate__(self, d)
        ep = d.get("_episode")
        if ep is None:
            return
        self.sim = Simulation(self._sim_config, state=ep["state"])
        self._np_random = ep["np_random"]
        e = self.episode
        e.cycle, e.done, self.agents = ep["cycle"], ep["done"], ep["agents"]
        e.xi, e.xi_lower, e.xi_age = ep["xi"]
        e.state_only = bool(ep.get("state_only", False))
        self._xi_loo = np.array(ep.get("xi_loo", np.zeros(self.n_birds)))
        self._sim_seed = ep["sim_seed"]
        if "speed_avg" in ep:
            self._speed_avg[:] = ep["speed_avg"]
        if "impulse" in ep:
            self._impulse[:], self._impulse_avg[:] = ep["impulse"]
        self._v0 = np.array(self.sim.v0)
        self._v0_bar = float(self._v0.mean())
        self._force[:] = ep["state"].speed_force

    def __repr__(self) -> str:
        c = self.config
        return (
            f"FlockParallelEnv(N={self.n_birds}, T={c.T}, substeps={c.substeps}, "
            f"features={self._cols})"
        )


def parallel_env(**kwargs: Any) -> FlockParallelEnv:
    """The parallel env (see the module doc page for the arguments)."""
    return FlockParallelEnv(**kwargs)


def raw_env(**kwargs: Any):
    """The AEC env without wrappers (``parallel_to_aec`` of :func:`parallel_env`)."""
    return parallel_to_aec(parallel_env(**kwargs))


def env(**kwargs: Any):
    """The AEC env with PettingZoo's order-enforcing wrapper."""
    return wrappers.OrderEnforcingWrapper(raw_env(**kwargs))
