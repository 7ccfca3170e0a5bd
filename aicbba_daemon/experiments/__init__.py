"""The experiments: the paper's figures 3-5 and an optimality table (:mod:`.figures`), Table II
from real swarms (:mod:`.table2`) and the fault campaign (:mod:`.campaign`, checked by
:mod:`.campaign_check`); :mod:`.plot` draws their optional PNG plots with matplotlib.
"""
