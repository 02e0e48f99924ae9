"""The energy ledger carried in an environment's `info`, decoded lazily.

Decoding `mjData.userdata` into a `crawler.robot.ledger.EnergyLedger` costs several
microseconds, a large share of an env step; `LedgerSnapshot` copies the raw
ledger vector (a fraction of a microsecond) and decodes it on first use. It
answers every EnergyLedger attribute and property (works in J, done on the
robot), e.g. ``info["ledger"].actuation_work_positive``; ``.ledger`` is the
decoded EnergyLedger itself. Snapshots pickle (AsyncVectorEnv infos).
"""

from __future__ import annotations

import numpy as np

from crawler.robot.ledger import EnergyLedger


class LedgerSnapshot:
    """The energy ledger of one simulation at one instant (see the module docstring).

    Args:
        userdata: a finalised copy of mjData.userdata (crawler.robot.ledger.USERDATA layout).
        actuator_names: the scene's actuator names, in model order.
    """

    __slots__ = ("_userdata", "_names", "_ledger")

    def __init__(self, userdata: np.ndarray, actuator_names: tuple[str, ...]) -> None:
        self._userdata = userdata
        self._names = actuator_names
        self._ledger: EnergyLedger | None = None

    @property
    def ledger(self) -> EnergyLedger:
        """The decoded EnergyLedger."""
        if self._ledger is None:
            self._ledger = EnergyLedger.from_userdata(self._userdata, self._names)
        return self._ledger

    def __getattr__(self, name: str):
        if name.startswith("_"):
            raise AttributeError(name)
        return getattr(self.ledger, name)

    def __dir__(self) -> list[str]:
        return sorted(set(object.__dir__(self)) | set(dir(self.ledger)))

    def __eq__(self, other: object) -> bool:
        """Equal when both hold the same ledger vector (bit for bit) of the same actuators."""
        if not isinstance(other, LedgerSnapshot):
            return NotImplemented
        return self._names == other._names and np.array_equal(self._userdata, other._userdata)

    __hash__ = None  # mutable-array payload: not hashable

    def __repr__(self) -> str:
        return f"LedgerSnapshot({self.ledger!r})"
