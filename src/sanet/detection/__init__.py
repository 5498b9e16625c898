"""Expert detection, buffered cropping, multi-expert masking and tracking.

Modules (import what you need; nothing heavy is imported here):

* :mod:`~sanet.detection.base` — :class:`Detection`, the :class:`Detector` protocol
  (``detect(rgb, depth)``, ``reset(background)``), box IoU, the ground-truth replay.
* :mod:`~sanet.detection.mog2` — background subtraction for the static observer.
* :mod:`~sanet.detection.centernet` — the stride-4 centre-heatmap detector for small,
  far robots (the default trained detector).
* :mod:`~sanet.detection.models` / :mod:`~sanet.detection.fit` — CenterNet, SSDlite or
  FCOS trained from scratch on label boxes (or pseudo-labels); checkpoints as
  safetensors + config.json.
* :mod:`~sanet.detection.pseudo` — teacher-student from few labels: MOG2 + tracking (+ a
  few-label verifier) labels recordings, a student trains on its boxes.
* :mod:`~sanet.detection.export` — ONNX export and an ONNX Runtime detector.
* :mod:`~sanet.detection.tracking` — Hungarian IoU tracking with constant velocity.
* :mod:`~sanet.detection.source` — which expert a detected box is (for the sample
  cache's box sources, :mod:`sanet.data.boxes`), detectors by name, and per-expert
  SA-Net inputs for inference (:func:`expert_inputs`, :class:`ExpertStream`).
* :mod:`~sanet.detection.metrics` — AP50 (per robot size too), mean IoU, false
  positives per frame (on people too), ms/frame on recordings.
* :mod:`~sanet.detection.report` — the one table of ``sanet detector evaluate``.
* :mod:`~sanet.detection.crop` — the buffered crop and masking (paper 3.4, 3.5).

Detection sits below the data layer and imports nothing of it: functions that take an
episode read it through its methods. Typical use, from the data layer::

    from sanet.data.boxes import box_source
    src, name = box_source("mog2")              # or "gt", or a checkpoint folder
    build_cache(root, sample_config, src, name)
"""
