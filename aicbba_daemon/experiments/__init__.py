"""The experiments: the paper's figures 3-5 and an optimality table (:mod:`.figures`), Table II
from real swarms (:mod:`.table2`) and the fault campaign (:mod:`.campaign`, checked by
:mod:`.campaign_check`; its insider and relay router set up by :mod:`.rigs`, the insider daemon
in :mod:`.insider`); :mod:`.plot` draws their optional PNG plots with matplotlib, :mod:`.mapplot`
the maps of an allocation (``--plot``) and of a live mission's events (:mod:`.live_frames`).
"""
