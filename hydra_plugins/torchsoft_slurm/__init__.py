"""torchsoft's SLURM launcher for Hydra (``hydra/launcher=slurm``, conf/hydra/launcher/).

A Hydra plugin, so that its config is registered at Hydra's plugin scan and its class can
be instantiated in the master and unpickled in the jobs. It builds on the ``cluster``
extra's hydra-submitit-launcher; without it this package offers nothing (the scan imports
it anyway, and skips the ``_``-prefixed modules that import submitit's launcher).
"""

from importlib.util import find_spec

if find_spec("hydra_plugins.hydra_submitit_launcher") is not None:
    from hydra_plugins.torchsoft_slurm._launcher import TorchsoftSlurmLauncher

    __all__ = ["TorchsoftSlurmLauncher"]
