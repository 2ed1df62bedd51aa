"""Learned speed controllers: does learning find marginal control?

* :mod:`agents.laws` -- parametric speed laws (polynomial, small MLP) and their JSON files;
* :mod:`agents.policies` -- one loader for baselines, laws and PPO models (``load_policy``);
* :mod:`agents.ctde` -- the PPO policy's optional centralised critic and masks.

Each workflow is a sub-package of the same shape: its command line in the package
(``main``, ``python -m agents.<name>``), ``config`` (its keys, ``load_config``), the
run, ``report`` (its outputs):

* :mod:`agents.train` -- PPO with one policy shared by every bird of several flocks
  (``flockenv train``): :mod:`~agents.train.config`, :mod:`~agents.train.run`;
* :mod:`agents.search` -- CMA-ES search of a parametric law (``flockenv search-law``):
  :mod:`~agents.search.config` (config, episode plan, objective),
  :mod:`~agents.search.eval` (episodes in a job pool), :mod:`~agents.search.cma`
  (generations, checkpoint/resume), :mod:`~agents.search.report` (outputs);
* :mod:`agents.es` -- group-level evolution strategies scored by the task's evaluation
  (``flockenv search-es``);
* :mod:`agents.analyze` -- is a controller marginal? (``flockenv analyze``):
  :mod:`~agents.analyze.config`, :mod:`~agents.analyze.shape` (probe, fits, marginality
  index), :mod:`~agents.analyze.eval` (evaluation at unseen sizes),
  :mod:`~agents.analyze.report` (markdown, plots, JSON);
* :mod:`agents.frontier` -- correlation against control of law families
  (``flockenv frontier``): :mod:`~agents.frontier.config`, :mod:`~agents.frontier.runs`,
  :mod:`~agents.frontier.report`;
* :mod:`agents.diagnostics` -- research diagnostics (:mod:`~agents.diagnostics.credit`);
* :mod:`agents.experiment` -- train, search and analyze under one config
  (``flockenv experiment``).

The flat modules of 0.2 (``agents.train_ppo``, ``agents.search_law``,
``agents.analyze_config``, ...) are aliases of their new homes until 0.4: importing one
warns (``DeprecationWarning``) and gives the new module.

Every episode is run by :func:`flockenv.rollout.run_episode` and every batch of jobs by
:mod:`flockenv.parallel` (shared with ``baselines`` and the SB3 adapter).

Layering: ``agents`` imports ``flockenv`` (env, wrappers) and ``baselines``, never the
other way round.
"""

#: Marks this package as flockenv's (``flockenv.cli`` checks it: the name is generic).
FLOCKENV_PACKAGE = True
