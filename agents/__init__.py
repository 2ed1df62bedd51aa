"""Learned speed controllers: does learning find marginal control?

* :mod:`agents.laws` -- parametric speed laws (polynomial, small MLP) and their JSON files;
* :mod:`agents.policies` -- one loader for baselines, laws and PPO models (``load_policy``);
* :mod:`agents.train_ppo` -- PPO with one policy shared by every bird of several flocks
  (``flockenv train``); :mod:`agents.ctde` -- its optional centralised critic;
* :mod:`agents.search_law` -- CMA-ES search of a parametric law (``flockenv search-law``):
  :mod:`~agents.search_config` (config, episode plan, objective),
  :mod:`~agents.search_eval` (episodes in a job pool), :mod:`~agents.search_cma`
  (generations, checkpoint/resume), :mod:`~agents.search_report` (outputs);
* :mod:`agents.analyze` -- is a controller marginal? (``flockenv analyze``):
  :mod:`~agents.analyze_config`, :mod:`~agents.analyze_shape` (probe, fits, marginality
  index), :mod:`~agents.analyze_eval` (evaluation at unseen sizes),
  :mod:`~agents.analyze_report` (markdown, plots, JSON);
* :mod:`agents.experiment` -- all three under one config (``flockenv experiment``).

Every episode is run by :func:`flockenv.rollout.run_episode` and every batch of jobs by
:mod:`flockenv.parallel` (shared with ``baselines`` and the SB3 adapter).

Layering: ``agents`` imports ``flockenv`` (env, wrappers) and ``baselines``, never the
other way round.
"""

#: Marks this package as flockenv's (``flockenv.cli`` checks it: the name is generic).
FLOCKENV_PACKAGE = True
