"""Sequence decoding of per-frame recognitions into consistent state-action trajectories.

See :mod:`sanet.decoding.hmm`. Depends on the task spec only: the network, the data set
and the runtime hand it per-head probabilities and track/frame indices.
"""

from sanet.decoding.hmm import (
    DECODE_MODES,
    DECODER_NAME,
    REPORT_DECODE,
    DecoderConfig,
    HMMDecoder,
    OnlineDecoder,
    TransitionModel,
    decode_samples,
    label_sequences,
    load_decoder,
)

__all__ = [
    "DECODE_MODES",
    "DECODER_NAME",
    "DecoderConfig",
    "HMMDecoder",
    "OnlineDecoder",
    "REPORT_DECODE",
    "TransitionModel",
    "decode_samples",
    "label_sequences",
    "load_decoder",
]
