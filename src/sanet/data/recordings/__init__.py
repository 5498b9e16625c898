"""Real recordings in: ROS 1 bags, ROS 2 bags (sqlite3, MCAP) and MCAP files, read with ``rosbags``.

* :mod:`~sanet.data.recordings.bagio` — opening a bag, topics, message decoders;
* :mod:`~sanet.data.recordings.scan` — the first pass (stamps, camera_info, poses, tf) and
  ``--list``;
* :mod:`~sanet.data.recordings.sync` — colour/depth pairing by stamp, episodes, frame rate;
* :mod:`~sanet.data.recordings.transforms` — quaternions, pose tracks, the tf buffer;
* :mod:`~sanet.data.recordings.camera` — intrinsics, calibration file or tf camera pose, world frame;
* :mod:`~sanet.data.recordings.geometry` — robot extents projected to boxes, masks, visibility;
* :mod:`~sanet.data.recordings.labels` — poses to labels with :func:`sanet.labeling.label_track`;
* :mod:`~sanet.data.recordings.writing` — the second pass that writes the episodes;
* :mod:`~sanet.data.recordings.importer` — :func:`import_recording`, behind ``sanet import``;
* :mod:`~sanet.data.recordings.bagwriter` — writing an episode (or any frames and poses) as a
  bag, for tests, benchmarks and replaying simulated sets in ROS tools.

Nothing is imported here, so ``import sanet.data`` stays free of ``rosbags``.
"""
