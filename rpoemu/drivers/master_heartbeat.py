"""The master's own heartbeat (0x77F), as a dead man's switch on the cyclic exchange.

Every drive watches it (0x1016, three periods) and quick-stops itself when it stops (0x6007),
so the heartbeat must mean "the control loop is alive", not just "the process is". A timer
thread beating on its own would keep the drives on their last torque target while the loop
hangs (a stuck controller, a deadlock, a starved thread). So once the cyclic exchange has
begun, it beats only while the loop has sent a cycle within ``stall_s``; an orderly stop
(quick stop, the end of a session) disarms that check again.
"""

from __future__ import annotations

import threading
import time

import can

LOOP_STALL_S = 0.5
"""The loop sends a cycle every control period, or at the latest every lockstep wait
(0.2 s); half a second without one is a hung loop. The drives then stop within 3 heartbeat
periods more (0.8 s in all with the example rig's 100 ms)."""


class MasterHeartbeat:
    def __init__(self, bus: can.BusABC, cob_id: int, period_s: float,
                 stall_s: float = LOOP_STALL_S) -> None:
        self._bus = bus
        self._cob_id = cob_id
        self.period_s = period_s
        self.stall_s = stall_s
        self._last_cycle: float | None = None         # None: not in the cyclic exchange
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"heartbeat-{cob_id:03X}",
                                        daemon=True)
        self.silent_since: float | None = None
        """When it last fell silent because the loop stalled (for reports and tests)."""

    def start(self) -> None:
        self._thread.start()

    def cycle(self) -> None:
        """The loop sent a cycle (arms the check on the first call)."""
        self._last_cycle = time.monotonic()

    def disarm(self) -> None:
        """Out of the cyclic exchange on purpose: beat unconditionally again."""
        self._last_cycle = None

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(2 * self.period_s + 1.0)

    def _run(self) -> None:
        while True:
            last = self._last_cycle
            if last is not None and time.monotonic() - last > self.stall_s:
                if self.silent_since is None:
                    self.silent_since = time.monotonic()
            else:
                self.silent_since = None
                try:
                    self._bus.send(can.Message(arbitration_id=self._cob_id, data=b"\x05",
                                               is_extended_id=False))   # 0x05: operational
                except can.CanError:
                    pass                          # the master's bus watch reports bus errors
            if self._stop.wait(self.period_s):
                return
