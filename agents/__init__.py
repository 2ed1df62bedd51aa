"""Learned speed controllers: does learning find marginal control?

* :mod:`agents.laws` -- parametric speed laws (polynomial, small MLP) and their JSON files;
* :mod:`agents.policies` -- one loader for baselines, laws and PPO models (``load_policy``);
* :mod:`agents.rollout` -- whole-episode rollouts (the episode reward of a controller);
* :mod:`agents.train_ppo` -- PPO with one policy shared by every bird of several flocks
  (``flockenv train``);
* :mod:`agents.search_law` -- CMA-ES search of a parametric law (``flockenv search-law``);
* :mod:`agents.analyze` -- is a controller marginal? (``flockenv analyze``);
* :mod:`agents.experiment` -- all three under one config (``flockenv experiment``).

Layering: ``agents`` imports ``flockenv`` (env, wrappers) and ``baselines``, never the
other way round.
"""
