"""The bit times of CAN frames as sent (ISO 11898-1), compiled: imported only when a log's
CAN side is analysed (numba costs ~0.4 s to import)."""

from __future__ import annotations

import numpy as np

from rpoemu.kernel_cache import jit

TAIL_BITS = 13
"""After the CRC, never stuffed: CRC delimiter, ACK slot and delimiter, 7 EOF, 3 IFS."""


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
        m = 0
        bits[m] = 0                                   # SOF
        m += 1
        ident = cob_id[k]
        if extended[k]:
            for b in range(28, 17, -1):
                bits[m] = (ident >> b) & 1
                m += 1
            bits[m] = 1                               # SRR
            bits[m + 1] = 1                           # IDE
            m += 2
            for b in range(17, -1, -1):
                bits[m] = (ident >> b) & 1
                m += 1
            bits[m] = 1 if rtr[k] else 0
            bits[m + 1] = 0                           # r1
            bits[m + 2] = 0                           # r0
            m += 3
        else:
            for b in range(10, -1, -1):
                bits[m] = (ident >> b) & 1
                m += 1
            bits[m] = 1 if rtr[k] else 0
            bits[m + 1] = 0                           # IDE
            bits[m + 2] = 0                           # r0
            m += 3
        for b in range(3, -1, -1):
            bits[m] = (dlc[k] >> b) & 1
            m += 1
        if not rtr[k]:
            for i in range(min(dlc[k], 8)):
                for b in range(7, -1, -1):
                    bits[m] = (data[k, i] >> b) & 1
                    m += 1
        crc = 0                                       # CRC-15, x^15+x^14+x^10+x^8+x^7+x^4+x^3+1
        for i in range(m):
            nxt = bits[i] ^ ((crc >> 14) & 1)
            crc = (crc << 1) & 0x7FFF
            if nxt:
                crc ^= 0x4599
        for b in range(14, -1, -1):
            bits[m] = (crc >> b) & 1
            m += 1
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
