"""The bit times of CAN frames as sent (ISO 11898-1), compiled: imported only when a log's
CAN side is analysed (numba costs ~0.4 s to import)."""

from __future__ import annotations

import numpy as np

from rpoemu.kernel_cache import jit

TAIL_BITS = 13
"""After the CRC, never stuffed: CRC delimiter, ACK slot and delimiter, 7 EOF, 3 IFS."""


@jit(nopython=True, nogil=True, cache=True)
def _put(bits, m, value, width):  # pragma: no cover (compiled)
    """``value``'s ``width`` low bits into ``bits`` from ``m``, most significant first."""
    for b in range(width - 1, -1, -1):
        bits[m] = (value >> b) & 1
        m += 1
    return m


# spelt jit(nopython=True): see rpoemu/log/tables.py (kept out of the plant kernels' digest)
@jit(nopython=True, nogil=True, cache=True)
def stuffed_bits(cob_id, extended, rtr, dlc, data):  # pragma: no cover (compiled)
    """Bit times of each frame as sent (ISO 11898-1): SOF to CRC with their stuff bits (a
    complement after five equal bits, the stuff bit counted in the next run), then the
    13-bit unstuffed tail with the interframe space."""
    n = cob_id.size
    out = np.empty(n, np.int64)
    bits = np.empty(160, np.uint8)
    for k in range(n):
        ident, r = cob_id[k], 1 if rtr[k] else 0
        m = _put(bits, 0, 0, 1)                                     # SOF
        if extended[k]:
            m = _put(bits, m, ident >> 18, 11)                      # base identifier
            m = _put(bits, m, 0b11, 2)                              # SRR, IDE
            m = _put(bits, m, ident & 0x3FFFF, 18)                  # extension
            m = _put(bits, m, r << 2, 3)                            # RTR, r1, r0
        else:
            m = _put(bits, m, ident, 11)
            m = _put(bits, m, r << 2, 3)                            # RTR, IDE, r0
        m = _put(bits, m, dlc[k], 4)
        if not rtr[k]:
            for i in range(min(dlc[k], 8)):
                m = _put(bits, m, data[k, i], 8)
        crc = 0                                       # CRC-15, x^15+x^14+x^10+x^8+x^7+x^4+x^3+1
        for i in range(m):
            nxt = bits[i] ^ ((crc >> 14) & 1)
            crc = (crc << 1) & 0x7FFF
            if nxt:
                crc ^= 0x4599
        m = _put(bits, m, crc, 15)
        stuff, run, last = 0, 0, 2
        for i in range(m):
            if bits[i] == last:
                run += 1
            else:
                last, run = bits[i], 1
            if run == 5:                              # the stuff bit starts the next run
                stuff += 1
                last, run = 1 - last, 1
        out[k] = m + stuff + TAIL_BITS
    return out
