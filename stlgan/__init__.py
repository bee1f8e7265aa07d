"""stlgan: interpretable imitation learning via generative adversarial STL inference and control.

The package is layered one way (see ``docs/architecture`` in the README):
``formula`` (syntax and exact semantics, no torch) → ``data`` → ``nn`` (TLINet, compiler, policy)
→ ``envs`` → ``train`` → ``cli``. Importing :mod:`stlgan` itself is cheap: it does not import torch.
"""

__version__ = "0.1.0"
