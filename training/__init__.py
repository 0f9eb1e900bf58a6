"""RL and residual-RL agents for the uav-perception-env suite, and the benchmark against the NMPC.

Entry points: the ``uavpe`` command line (:mod:`training.cli`), :func:`training.config.default_config`
and :func:`training.train.train`, :func:`training.evaluate.evaluate` and
:func:`training.benchmark.run_benchmark`. See ``docs/training.md``.
"""
