"""A slave that returns no wrench: the cost floor of the orchestrator and MBS (benchmarks)."""
from cosim.contract import StepResult, Wrench
from cosim.slave import ContactSlave


class ZeroSlave(ContactSlave):
    def do_step(self, step):
        return StepResult(Wrench())
