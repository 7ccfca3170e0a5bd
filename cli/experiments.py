"""``aicbba experiment``: the selector's figures and tables (learned.py), Table II (daemon.py) and
the fault campaigns (faults.py, live_faults.py) and the comparison with the reference (reference.py) in one group.
Imported by the root group when ``experiment`` runs."""

from __future__ import annotations

from .daemon import table2_command
from .faults import faults_command
from .learned import experiment_app
from .live_faults import live_faults_command
from .reference import live_command, reference_command

experiment_app.command("table2")(table2_command)
experiment_app.command("faults")(faults_command)
experiment_app.command("reference")(reference_command)
experiment_app.command("live")(live_command)
experiment_app.command("live-faults")(live_faults_command)

__all__ = ["experiment_app"]
