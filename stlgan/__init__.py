"""stlgan: interpretable imitation learning via generative adversarial STL inference and control.

The package is layered one way, lowest first (README "Layout"; ``tests/test_project.py`` holds
the table and checks every import against it): ``errors`` → ``artifacts``/``progress`` →
``formula`` (syntax and exact semantics, no torch) → ``config`` → ``data`` → ``runs`` → ``nn``
(TLINet, compiler, objective, policy) → ``envs`` (systems, rollouts) → ``evaluate`` → ``train`` →
``plots``/``sweep`` → ``pipelines`` → ``cli``. Importing :mod:`stlgan` itself is cheap: it does not
import torch.
"""

__version__ = "0.1.0"
