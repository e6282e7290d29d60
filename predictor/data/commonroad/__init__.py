"""CommonRoad scenarios (``commonroad-io``) -> highD-format recordings (``highd_writer``).

One scenario file becomes one recording: ``reading`` opens the file and an obstacle's states,
``reference_line`` and ``lanes`` turn the lanelet network into a road frame per direction of
travel, ``tracks`` turns the trajectories into checked tracks, ``importer`` writes a folder of
recordings. The method and its measurements on NGSIM US-101: docs/data.md, "CommonRoad import".
"""
