"""Data sources and preprocessing: JRDB, SiT, trajectory and CLiFF-map files to scan records.

One concept per module: ``pcd`` (point-cloud files), ``odometry`` (robot poses), ``jrdb`` and
``sit`` (readers that produce a :class:`~egonemo.data.sequence.Sequence`), ``motion`` (tracks to
motion samples), ``grid`` (the crop and BEV grid), ``frequency``, ``visibility`` and ``ground``
(the per-scan maps), ``records`` (a scan record), ``cache`` and ``preprocess`` (the on-disk cache),
``dataset`` (the torch dataset), ``trajectories`` and ``cliff`` (THÖR/ATC and CLiFF-map CSVs).
"""
