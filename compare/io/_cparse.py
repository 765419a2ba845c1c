"""Optional compiled kernel for the text dumps' rows: whitespace-separated numbers to a column-major array.

pandas' C parser spends most of its time in generic tokenising and conversion; LIGGGHTS rows are plain
numbers written by ``%g`` (at most 6 significant digits), which this kernel converts exactly with the
Clinger fast path (an integer mantissa below 2^53 times or divided by an exact power of ten <= 1e22 is
one correctly rounded operation, the same double as ``strtod``), falling back to ``strtod`` for longer
mantissas or exponents. Measured several times faster than pandas on dump custom and dump local.

The source is compiled once with the system C compiler (``cc``) into a per-user cache directory keyed by
its hash and loaded with ctypes. Without a compiler, or with ``STZ_DEM_PURE_PYTHON=1``, ``available()``
is False and the readers use pandas; the results are identical (tests run both).
The kernel only says "well-formed or not": any failure sends the frame to the exact line-by-line pass
that names the bad line.
"""
from __future__ import annotations

import ctypes
import hashlib
import os
import subprocess
import tempfile
import threading
from pathlib import Path

import numpy as np

_SRC = r"""
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

static const double P10[23] = {1e0,1e1,1e2,1e3,1e4,1e5,1e6,1e7,1e8,1e9,1e10,1e11,1e12,1e13,1e14,1e15,
                               1e16,1e17,1e18,1e19,1e20,1e21,1e22};

static inline int is_sep(char c) { return c == ' ' || c == '\t' || c == '\r'; }

/* one number starting at *pp; 0 on success (value in *v, *pp past it), 1 if not a finite number */
static inline int parse_num(const char **pp, const char *end, double *v) {
    const char *p = *pp, *start = p;
    int neg = 0, nd = 0, any = 0, long_mant = 0;
    long dexp = 0;
    uint64_t m = 0;
    if (p < end && (*p == '-' || *p == '+')) { neg = (*p == '-'); p++; }
    while (p < end && (unsigned)(*p - '0') < 10u) {
        if (nd < 19) { m = m * 10 + (uint64_t)(*p - '0'); if (m) nd++; } else { dexp++; long_mant = 1; }
        p++; any = 1;
    }
    if (p < end && *p == '.') {
        p++;
        while (p < end && (unsigned)(*p - '0') < 10u) {
            if (nd < 19) { m = m * 10 + (uint64_t)(*p - '0'); if (m) nd++; dexp--; } else { long_mant = 1; }
            p++; any = 1;
        }
    }
    if (!any) return 1;
    if (p < end && (*p == 'e' || *p == 'E')) {
        int eneg = 0; long ex = 0; int eany = 0;
        p++;
        if (p < end && (*p == '-' || *p == '+')) { eneg = (*p == '-'); p++; }
        while (p < end && (unsigned)(*p - '0') < 10u) { if (ex < 100000) ex = ex * 10 + (*p - '0'); p++; eany = 1; }
        if (!eany) return 1;
        dexp += eneg ? -ex : ex;
    }
    if (p < end && !is_sep(*p) && *p != '\n') return 1;
    if (!long_mant && nd <= 15 && dexp >= -22 && dexp <= 22) {
        double x = (double)m;
        x = dexp >= 0 ? x * P10[dexp] : x / P10[-dexp];
        *v = neg ? -x : x;
    } else {
        char tmp[128];
        size_t len = (size_t)(p - start);
        char *e;
        if (len >= sizeof tmp) return 1;
        memcpy(tmp, start, len); tmp[len] = 0;
        *v = strtod(tmp, &e);
        if (e != tmp + len) return 1;
        if (!(*v - *v == 0.0)) return 1;   /* inf or nan */
    }
    *pp = p;
    return 0;
}

/* n rows of ncol numbers from buf[0:len] into out (column-major: out[c * n + r]).
   Returns 0 if every row is well formed and the block holds exactly n rows, else 1. */
int parse_rows(const char *buf, int64_t len, int64_t n, int64_t ncol, double *out) {
    const char *p = buf, *end = buf + len;
    for (int64_t r = 0; r < n; r++) {
        for (int64_t c = 0; c < ncol; c++) {
            while (p < end && is_sep(*p)) p++;
            if (p >= end || *p == '\n') return 1;          /* short row */
            if (parse_num(&p, end, &out[c * n + r])) return 1;
        }
        while (p < end && is_sep(*p)) p++;
        if (p >= end || *p != '\n') return 1;              /* long row, or the last row cut */
        p++;
    }
    while (p < end) { if (!is_sep(*p) && *p != '\n') return 1; p++; }   /* more rows than declared */
    return 0;
}
"""

_lib = None
_tried = False


def _cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "stz-dem"


def _load():
    global _lib, _tried
    if _tried:
        return _lib
    _tried = True
    if os.environ.get("STZ_DEM_PURE_PYTHON"):
        return None
    key = hashlib.sha256(_SRC.encode()).hexdigest()[:12]
    so = _cache_dir() / f"cparse-{key}.so"
    try:
        if not so.is_file():
            so.parent.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryDirectory(dir=so.parent) as tmp:
                src = Path(tmp) / "cparse.c"
                src.write_text(_SRC)
                out = Path(tmp) / "cparse.so"
                cc = os.environ.get("CC", "cc")
                subprocess.run([cc, "-O2", "-shared", "-fPIC", "-o", str(out), str(src)], check=True,
                               capture_output=True, timeout=60)
                os.replace(out, so)          # atomic: parallel first uses never load a half-written file
        lib = ctypes.CDLL(str(so))
        lib.parse_rows.restype = ctypes.c_int
        lib.parse_rows.argtypes = [ctypes.c_void_p, ctypes.c_int64, ctypes.c_int64, ctypes.c_int64,
                                   ctypes.c_void_p]
        _lib = lib
    except (OSError, subprocess.SubprocessError):
        _lib = None       # no compiler or no writable cache: the pandas path does the same job
    return _lib


def available() -> bool:
    return _load() is not None


def parse_rows(block, n: int, ncol: int, length: int | None = None):
    """(n, ncol) float64 view of a column-major array, or None if the first ``length`` bytes of block
    (bytes or bytearray) are not n well-formed rows (or the kernel is unavailable)."""
    lib = _load()
    if lib is None:
        return None
    raw = np.frombuffer(block, dtype=np.uint8, count=len(block) if length is None else length)
    out = np.empty((ncol, n))
    if lib.parse_rows(raw.ctypes.data, raw.size, n, ncol, out.ctypes.data):
        return None
    return out.T


_buf = bytearray()
_buf_lock = threading.Lock()


def parse_file_range(fh, start: int, end: int, n: int, ncol: int):
    """Like parse_rows on the bytes [start, end) of an open file, read into one reused buffer (a fresh
    40 MB bytes object per frame costs its page faults every time: measured ~15 % of a local frame)."""
    global _buf
    size = end - start
    with _buf_lock:
        if len(_buf) < size:
            _buf = bytearray(size)
        fh.seek(start)
        got = fh.readinto(memoryview(_buf)[:size])
        if got != size:
            return None
        return parse_rows(_buf, n, ncol, size)
