"""Exceptions of the harness. Messages are written for the user; the CLI prints them."""

from __future__ import annotations


class HelicosimError(Exception):
    """Base class: an error the user can act on (bad input, failed FMU call...)."""


class ScenarioError(HelicosimError):
    """A scenario CSV is malformed; the message names the file, row and column."""


class SystemFileError(HelicosimError):
    """A system description is malformed; the message names the file and key."""


class ContractError(HelicosimError):
    """The components do not fit together; ``problems`` lists every mismatch."""

    def __init__(self, problems: list[str], system=None):
        self.problems = list(problems)
        where = f" in {system}" if system is not None else ""  # the system file they were found in
        super().__init__(f"{len(self.problems)} contract problem(s){where}:\n  " + "\n  ".join(self.problems))


class SimulationError(HelicosimError):
    """An FMU call failed during a run; names component, function, time, status, last log."""

    def __init__(
        self,
        message: str,
        component: str = "",
        function: str = "",
        time: float | None = None,
        status: str = "",
        log: str = "",
    ):
        self.component, self.function, self.time = component, function, time
        self.status, self.log = status, log
        super().__init__(message)


class InterruptedAfterRun(KeyboardInterrupt):
    """Ctrl-C or SIGTERM came after a run's last step, while its metrics and files were made:
    they were finished first, and the run's whole record is in ``result.out``."""

    def __init__(self, result):
        self.result = result
        super().__init__("interrupted after the run; its record was written whole")
