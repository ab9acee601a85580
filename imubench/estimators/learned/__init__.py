"""Learned attitude estimators (torch; imported only when one is used).

- :mod:`.declarations`: one :class:`~.declarations.LearnedModel` per model (torch-free), read by
  the registry, the trainer and ``imubench train``.
- :mod:`.networks`: Models A, B, C and the RIANN-style GRU (``torch.nn.Module``).
- :mod:`.models`: the imubench estimators around them (``modela``, ``modelb``, ``modelc``,
  ``gru``) and the pretrained RIANN (``riann``, ONNX).
- :mod:`.losses`, :mod:`.tquat`, :mod:`.windows`, :mod:`.checkpoint`: losses, torch quaternion
  maths, windowing and checkpoint files. Training lives in :mod:`imubench.training`.

Nothing here is imported by ``import imubench``: the registry names the classes lazily.
"""
