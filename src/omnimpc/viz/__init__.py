"""Foxglove views of omnimpc's logs: MCAP files and a live WebSocket server (``omnimpc[viz]``).

Everything goes through the Foxglove SDK (``foxglove-sdk``): its MCAP writer and its
WebSocket server, fed by the one log writer :class:`omnimpc.log.CsvLog`.

=============  ==========================================================
module         job
=============  ==========================================================
``sink``       a log's rows as Foxglove channels (the table, the pose, the scene)
``scene``      the goals, the reference path and the robot's body, for the 3D view
``live``       the WebSocket server of ``--live [HOST:PORT]``
``convert``    ``omnimpc log convert``: CSV, MCAP and Parquet, nothing lost
=============  ==========================================================

Channels (docs/foxglove.md):

* ``/run``, ``/robot``, ``/faults``: one message per row of the table of
  :data:`omnimpc.log.TABLES` (JSON, schema derived from the declared columns, each
  column's unit and meaning in its description);
* ``/tf`` (``foxglove.FrameTransform``, ``world`` -> ``base_link``), ``/pose``
  (``foxglove.PoseInFrame`` in ``world``): the logged pose (REP-103: x forward, z up);
* ``/pose_true`` (``foxglove.PoseInFrame``): the robot's own reported pose (supervisor);
* ``/scene`` (``foxglove.SceneUpdate``): goals, reference path, robot body;
* an MCAP metadata record ``omnimpc``: the run's parameters and tuning.

Log and publish times are the run's own time (the table's time column).
"""
