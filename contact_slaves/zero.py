"""A slave that returns no wrench: the cost floor of the orchestrator and MBS (benchmarks)."""
from cosim.contract import StepResult, Wrench
from cosim.slave import ContactSlave


class ZeroSlave(ContactSlave):
    diagnostic_names = ()

    def do_step(self, t_s, step_s, state):
        return StepResult(Wrench())
