"""The commands: parse, check the config, read the settings once, call one function. ``train``, ``eval``,
``predict`` (the console scripts ``drpose-train``, ``drpose-eval``, ``drpose-predict``), their one error path
(:mod:`~drpose.cli.user_errors`), the config checks made before anything is built and what Hydra needs before
it composes (:mod:`~drpose.cli.hydra_config`). Only commands import this package."""
