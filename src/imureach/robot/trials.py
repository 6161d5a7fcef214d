"""The rendezvous study's participants as the paper reports them (their simulated reaches are
``imureach.sim.reaches.study_reaches``)."""

from __future__ import annotations

# The paper's success rates within 60 mm, 15 reaches each (Table: demonstration).
PAPER_SUCCESS = {"p1": 0.933, "p2": 0.800, "p3": 0.866}
