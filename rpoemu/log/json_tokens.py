"""The number tokens of many JSON texts in one compiled pass (:mod:`rpoemu.log.tables` turns
them into columns with Arrow's exact parser), and whether each text has the first's shape."""

from __future__ import annotations

import numpy as np

from rpoemu.kernel_cache import jit

KIND = np.zeros(256, np.uint8)      # 1 starts a JSON number, 2 continues one, 3 a quote
KIND[np.frombuffer(b"-0123456789", np.uint8)] = 1
KIND[np.frombuffer(b".eE+", np.uint8)] = 2
KIND[34] = 3


@jit(nopython=True, nogil=True, cache=True)
def _shape(shape, k, c, first, ok, shape_len):  # pragma: no cover (compiled)
    """Byte ``k`` of a text's shape: recorded for the first text, else compared with the
    first's; whether the text still has the first's shape."""
    if first:
        shape[k] = c
        return ok
    return ok and k < shape_len and shape[k] == c


# spelt jit(nopython=True) so that rpoemu.kernel_cache leaves this module out of its
# digest, which is for kernels that inline other modules' (this one calls none): counted
# in, every edit here would recompile the plant's kernels
@jit(nopython=True, nogil=True, cache=True)
def tokens(buf, ends, kind):  # pragma: no cover (compiled)
    """The number tokens of JSON texts laid end to end (text m ends at ``ends[m]``): their
    bytes packed, their offsets (int32, Arrow's), per text their count and whether its
    shape (every byte outside the numbers, a number as ``#``) is the first text's."""
    n = ends.size
    data = np.empty(buf.size, np.uint8)
    offs = np.empty(buf.size // 2 + 2, np.int32)
    count = np.zeros(n, np.int64)
    same = np.zeros(n, np.bool_)
    shape = np.empty(ends[0] + 1 if n else 1, np.uint8)
    shape_len = 0
    nt, nd, i = 0, 0, 0
    for m in range(n):
        e = ends[m]
        k = 0
        ok = True
        first = nt
        while i < e:
            c = buf[i]
            t = kind[c]
            if t == 1:
                offs[nt] = nd
                nt += 1
                while i < e and (kind[buf[i]] == 1 or kind[buf[i]] == 2):
                    data[nd] = buf[i]
                    nd += 1
                    i += 1
                c = 35
            elif t == 3:                            # a string, to its closing quote
                while True:
                    ok = _shape(shape, k, c, m == 0, ok, shape_len)
                    k += 1
                    i += 1
                    if i >= e:
                        break
                    c = buf[i]
                    if c == 92 and i + 1 < e:         # an escape: the next byte with it
                        ok = _shape(shape, k, c, m == 0, ok, shape_len)
                        k += 1
                        i += 1
                        c = buf[i]
                    elif c == 34:
                        break
                i += 1
            else:
                i += 1
            ok = _shape(shape, k, c, m == 0, ok, shape_len)
            k += 1
        if m == 0:
            shape_len = k
        same[m] = m == 0 or (ok and k == shape_len)
        count[m] = nt - first
    offs[nt] = nd
    return data[:nd], offs[:nt + 1], count, same
