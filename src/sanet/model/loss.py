"""Multi-task loss: the sum of per-head cross-entropies (Section 3 of the paper).

All heads are discrete classifications learned jointly. Optional per-class weights
(e.g. inverse frequency, as in the paper lab's port) counter the imbalance of, say, the
"forward" action over turns; optional per-class logit offsets (the log of the training
class prior: the logit-adjusted loss of Menon et al., ICLR 2021) train the network to give
the balanced posterior instead, its logits read without the offsets. Heads without a target are skipped, so a data set that
lacks relative labels can still train the other heads.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor


def multitask_loss(
    logits: dict[str, Tensor],
    targets: dict[str, Tensor],
    class_weights: dict[str, Tensor] | None = None,
    ignore_index: int = -100,
    logit_offsets: dict[str, Tensor] | None = None,
) -> tuple[Tensor, dict[str, float]]:
    """Sum of cross-entropies over the heads present in both ``logits`` and ``targets``.

    Args:
        logits: head -> (B, N) pre-softmax scores, as returned by ``SANet.forward``.
        targets: head -> (B,) class indices (LongTensor); ``ignore_index`` marks unknown.
        class_weights: optional head -> (N,) weights for that head's classes.
        ignore_index: target value that contributes nothing.
        logit_offsets: optional head -> (N,) added to that head's logits inside the loss
            only (for the logit-adjusted loss, ``tau * log prior``).

    Returns:
        ``(loss, loss_dict)``: the differentiable total, and the detached per-head values
        plus ``"loss"`` (the total) as floats for logging. A head whose targets are all
        ``ignore_index`` contributes 0 (not NaN).
    """
    class_weights, logit_offsets = class_weights or {}, logit_offsets or {}
    for name, given in (("class_weights", class_weights), ("logit_offsets", logit_offsets)):
        unknown = set(given) - set(logits)
        if unknown:
            raise ValueError(f"{name} for unknown heads {sorted(unknown)}; heads: {list(logits)}")
    heads = [h for h in logits if h in targets]
    if not heads:
        raise ValueError(f"no head has a target: logits {list(logits)}, targets {list(targets)}")

    total = next(iter(logits.values())).new_zeros(())
    loss_dict: dict[str, float] = {}
    for head in heads:
        out, tgt = logits[head], targets[head].to(device=logits[head].device, dtype=torch.long)
        weight = class_weights.get(head)
        if weight is not None:
            if weight.shape != (out.shape[1],):
                raise ValueError(
                    f"class_weights[{head!r}] must have shape ({out.shape[1]},), got {tuple(weight.shape)}"
                )
            weight = weight.to(device=out.device, dtype=out.dtype)
        offset = logit_offsets.get(head)
        if offset is not None:
            if offset.shape != (out.shape[1],):
                raise ValueError(
                    f"logit_offsets[{head!r}] must have shape ({out.shape[1]},), got {tuple(offset.shape)}"
                )
            out = out + offset.to(device=out.device, dtype=out.dtype)
        if bool((tgt != ignore_index).any()):
            loss = F.cross_entropy(out, tgt, weight=weight, ignore_index=ignore_index)
        else:
            loss = out.sum() * 0.0  # keeps the graph, avoids 0/0
        total = total + loss
        loss_dict[head] = loss.item()
    loss_dict["loss"] = total.item()
    return total, loss_dict
