"""The simulated foot pressure board: four cells and the centre of pressure it computes."""

from __future__ import annotations

from typing import TYPE_CHECKING, Callable

from darwind.sim.devices.base import Device, Mount
from protocol.tables import fsr as fsr_table

if TYPE_CHECKING:
    from darwind.sim.feet import FSRReading


class FSRBoard(Device):
    """A foot-pressure board: four cells in mN and a centre of pressure, from the foot model."""

    def __init__(self, mount: Mount, side: str, board_id: int,
                 reading: Callable[[str, float], FSRReading]) -> None:
        """`reading(side, t)` is what the foot on `side` presses on the board at bus time t."""
        super().__init__(mount, fsr_table.FSR, board_id)
        self.side = side
        self._reading = reading
        self._cells = ("fsr1", "fsr2", "fsr3", "fsr4")

    def refresh(self, t: float) -> None:
        super().refresh(t)
        reading = self._reading(self.side, t)
        for name, value in zip(self._cells, reading.cells):
            self.set(name, value)
        self.set("fsr_x", reading.x)
        self.set("fsr_y", reading.y)
