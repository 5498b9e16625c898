"""Auxiliary heads: outputs of a sanet+ model beside the task's heads, one definition each.

An :class:`AuxHead` says everything every layer needs of one head: its class names (the
result schema's labels, the prediction files'), how its per-sample target is read from
the sample cache (``-1``: unknown, not trained on), which tasks have it, and how the model
builds it. The model builds every head its ``PlusConfig`` names, the data set gives each
its target, the loss trains it (cross-entropy, unknown targets ignored), the ONNX export
names it, the runtime returns its probabilities and the schema its label; the sequence
decoder reads the heads it knows (``moving``, ``prev_action``) by name. Adding a head is one
file that calls :func:`register` and one import here (or, in a test, the call alone).

Imports nothing of sanet: the target reads the cache it is given, the module is built by
the model layer's call of ``build``.
"""

from sanet.heads import moving, prev_action  # noqa: F401  (the built-in heads register)
from sanet.heads.registry import AuxHead, get, names, register, small_mlp, unregister

__all__ = ["AuxHead", "get", "names", "register", "small_mlp", "unregister"]
