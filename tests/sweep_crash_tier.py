"""A test-only contact tier that kills the process it runs in: a worker dying mid-case, as a segfault in a native
solver or the kernel's OOM killer would make it, without a race against a test that sends the signal.

The penalty tier until ``crash_at_s`` of simulated time, then SIGKILL to its own process (no Python clean-up, no
reply to the Dask scheduler). Named in a scenario as ``contact.type: sweep_crash_tier:CrashingPenalty``
with this file beside the scenario (a user's own tier: imported from the scenario's folder). With ``SWEEP_CRASH_LOG``
in the environment, each crash first appends its process id to that file: the test counts the attempts.
"""
from __future__ import annotations

import os
import signal
from dataclasses import dataclass, field

from contact_slaves.penalty import PenaltyParameters, PenaltySlave


@dataclass(frozen=True)
class CrashingPenaltyParameters(PenaltyParameters):
    crash_at_s: float = field(default=0.05, metadata={"min": 0.0})


class CrashingPenalty(PenaltySlave):
    Parameters = CrashingPenaltyParameters

    def do_step(self, step):
        if step.t_s >= self.params.crash_at_s:
            log = os.environ.get("SWEEP_CRASH_LOG")
            if log:
                with open(log, "a") as f:
                    f.write(f"{os.getpid()}\n")
            os.kill(os.getpid(), signal.SIGKILL)
        return super().do_step(step)
