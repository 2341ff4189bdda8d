"""The fast model: the gateware top compiled by Verilator into a library, bytes in, bytes out.

:class:`FastModel` has the golden device's interface (``feed(bytes) -> bytes``), so the ``sim``
transport and the simulated USB device run the gateware where they would run the golden model.
A small C++ harness (:data:`HARNESS`) clocks the model: it offers the next host byte every
cycle, takes every record byte, and returns once the bytes are all taken and the device asks
for more (nothing more can happen without input).

The library is built once per gateware version and :class:`~lanner.golden.build.Build`, into a
cache folder
(``~/.cache/lanner/fast/`` or ``$XDG_CACHE_HOME``), under a lock so parallel callers share it;
only the library, its Verilog and the build logs are kept there.
"""

import ctypes
import fcntl
import hashlib
import os
import shutil
import subprocess
from pathlib import Path

from amaranth.back import verilog
from amaranth.hdl import ClockDomain, Module
from amaranth.lib import fifo, stream, wiring
from amaranth.lib.wiring import In, Out

from ..golden.build import DEFAULT_BUILD, Build
from .frames import FrameMismatch
from .toolchain import cache_root, tool_environ, verilator_root

__all__ = ["FastModel", "ModelError", "build_library", "is_built", "first_difference",
           "check_device_bytes"]

NAME = "lanner_top"
MAX_CYCLES_PER_BYTE = 200_000       # more without taking a byte: the model hung

class _FastTop(wiring.Component):
    """The top as the fast model needs it.

    Verilator re-evaluates, on every ``eval``, all logic that a top-level input reaches. So
    the host's bytes enter through a small FIFO, the record output is always taken (no
    ``ready`` input), and there is no reset input (registers start at their initial values):
    then almost no logic depends on an input. ``hungry``: everything taken has been processed
    and the top asks for more.
    """

    def __init__(self, build):
        self._build = build
        super().__init__({"clk": In(1), "i": In(stream.Signature(8)), "o_valid": Out(1),
                          "o_payload": Out(8), "hungry": Out(1)})

    def elaborate(self, platform):
        from ..rtl.top import Top

        m = Module()
        m.domains.sync = sync = ClockDomain(reset_less=True)
        m.d.comb += sync.clk.eq(self.clk)
        m.submodules.top = top = Top(self._build)
        m.submodules.queue = queue = fifo.SyncFIFOBuffered(width=8, depth=4)
        m.d.comb += [
            queue.w_data.eq(self.i.payload), queue.w_en.eq(self.i.valid),
            self.i.ready.eq(queue.w_rdy),
            top.i.payload.eq(queue.r_data), top.i.valid.eq(queue.r_rdy),
            queue.r_en.eq(top.i.ready),
            self.hungry.eq(~queue.r_rdy & (queue.level == 0) & top.i.ready),
            top.o.ready.eq(1),
            self.o_valid.eq(top.o.valid), self.o_payload.eq(top.o.payload),
        ]
        return m


HARNESS = r"""
#include <vector>
#include "verilated.h"
#include "Vlanner_top.h"

// Verilator escapes the double underscores of Amaranth's port names.
#define I_VALID i___05Fvalid
#define I_READY i___05Fready
#define I_PAYLOAD i___05Fpayload
#define O_VALID o_valid
#define O_PAYLOAD o_payload

struct Model {
    VerilatedContext context;
    Vlanner_top *top;
    std::vector<unsigned char> out;
    unsigned long long cycles = 0;
    long max_backlog = 0;
};

static void edge(Model *m) {
    m->top->clk = 1;
    m->top->eval();
    m->top->clk = 0;
    m->top->eval();
    m->cycles++;
}

extern "C" {

void *lanner_create(void) {
    Model *m = new Model();
    m->top = new Vlanner_top(&m->context);
    m->top->clk = 0;
    m->top->I_VALID = 0;
    m->top->eval();
    return m;
}

void lanner_destroy(void *handle) {
    Model *m = static_cast<Model *>(handle);
    m->top->final();
    delete m->top;
    delete m;
}

/* Feed n bytes; returns how many were taken (fewer if the model stalls for max_idle cycles
   with a byte waiting), or -1 if, all taken, it neither sends a byte nor asks for more for
   max_quiet cycles. The bytes arrive as from a link of num/den bytes per cycle (1/1: one
   offered every cycle) into a queue; the queue's longest length is kept in max_backlog.
   The wrapper's outputs do not depend on its inputs within a cycle, so each cycle needs only
   the two clock edges' evaluations (Verilator evaluates all input logic on every eval). */
long lanner_feed(void *handle, const unsigned char *data, long n, long max_idle,
                 long max_quiet, long num, long den) {
    Model *m = static_cast<Model *>(handle);
    Vlanner_top *top = m->top;
    long taken = 0, idle = 0, arrived = 0, credit = 0, quiet = 0;
    for (;;) {
        if (taken >= n && top->hungry && !top->O_VALID)
            return taken;
        if (taken >= n) {
            quiet = top->O_VALID ? 0 : quiet + 1;
            if (quiet > max_quiet)
                return -1;
        }
        for (credit += num; credit >= den && arrived < n; credit -= den)
            arrived++;
        if (arrived - taken > m->max_backlog)
            m->max_backlog = arrived - taken;
        if (top->O_VALID)
            m->out.push_back(top->O_PAYLOAD);
        bool waiting = taken < arrived;
        bool took = waiting && top->I_READY;
        top->I_VALID = waiting;
        top->I_PAYLOAD = waiting ? data[taken] : 0;
        edge(m);
        if (took) {
            taken++;
            idle = 0;
        } else if (waiting && ++idle > max_idle) {
            return taken;
        }
    }
}

long lanner_max_backlog(void *handle) {
    return static_cast<Model *>(handle)->max_backlog;
}

/* Move up to cap record bytes into out; returns how many. */
long lanner_read(void *handle, unsigned char *out, long cap) {
    Model *m = static_cast<Model *>(handle);
    long count = (long)m->out.size() < cap ? (long)m->out.size() : cap;
    for (long k = 0; k < count; k++)
        out[k] = m->out[k];
    m->out.erase(m->out.begin(), m->out.begin() + count);
    return count;
}

unsigned long long lanner_cycles(void *handle) {
    return static_cast<Model *>(handle)->cycles;
}

}
"""


class ModelError(RuntimeError):
    """The fast model cannot be built or stopped working; one line for the user."""


def _cache_root():
    return cache_root() / "fast"


def prepare_cache(folder=None):
    """Make the cache folder (by default the fast model's root); a :class:`ModelError` when it
    cannot be made, before any build starts."""
    folder = Path(folder or _cache_root())
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise ModelError(f"cannot build the fast model in {folder}: {error.strerror} (the cache "
                         f"folder follows XDG_CACHE_HOME)") from None
    return folder


def _run(command, cwd, log):
    result = subprocess.run(command, cwd=cwd, env=tool_environ(), capture_output=True, text=True)
    log.write_text(result.stdout + result.stderr)
    if result.returncode != 0:
        raise ModelError(f"building the fast model failed: {command[0]} exited with "
                         f"{result.returncode} (log: {log})")


def _digest(params):
    """A key for a build: the gateware's sources (and the golden constants they use), this
    harness, Amaranth's version and the build parameters; cheaper than converting the top."""
    import amaranth

    from .. import golden, rtl
    key = hashlib.sha256(repr((params, amaranth.__version__)).encode())
    for package in (rtl, golden):
        for source in sorted(Path(package.__file__).parent.glob("*.py")):
            key.update(source.name.encode() + source.read_bytes())
    key.update(Path(__file__).read_bytes())
    return key.hexdigest()[:16]


def _check_build(build):
    if not isinstance(build, Build):
        raise ValueError(f"build must be a Build, not {build!r}")
    return build


def is_built(build=DEFAULT_BUILD):
    """Whether the library of this :class:`~lanner.golden.build.Build` is in the cache already."""
    return (_cache_root() / _digest(_check_build(build)) / f"lib{NAME}.so").is_file()


def build_library(build=DEFAULT_BUILD, cache=None):
    """Build (or find built) the fast model's library for a
    :class:`~lanner.golden.build.Build`; its path."""
    folder = Path(cache or _cache_root()) / _digest(_check_build(build))
    library = folder / f"lib{NAME}.so"
    if library.is_file():
        return library
    prepare_cache(folder)
    with open(folder / ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if library.is_file():
            return library
        source = verilog.convert(_FastTop(build), name=NAME, emit_src=False)
        (folder / f"{NAME}.v").write_text(source)
        (folder / "harness.cpp").write_text(HARNESS)
        jobs = str(max(1, min(os.cpu_count() or 1, 4)))
        _run(["verilator", "--cc", f"{NAME}.v", "--top-module", NAME, "--Mdir", "obj",
              "-O3", "--x-assign", "fast", "--x-initial", "fast", "--noassert", "-Wno-fatal",
              "-Wno-WIDTHEXPAND", "-Wno-WIDTHTRUNC", "-Wno-WIDTH", "--build", "-j", jobs,
              "-CFLAGS", "-fPIC", "-MAKEFLAGS", "OPT_FAST=-O2 OPT_GLOBAL=-O2"],
             folder, folder / "verilator.log")
        root = verilator_root()
        partial = folder / f"lib{NAME}.so.partial"
        _run(["c++", "-shared", "-fPIC", "-O2", "-std=c++17", "-I", "obj",
              "-I", str(root / "include"), "-I", str(root / "include" / "vltstd"),
              "harness.cpp", f"obj/libV{NAME}.a", "obj/libverilated.a", "-pthread",
              "-o", str(partial)], folder, folder / "link.log")
        partial.rename(library)
        # The library holds all it needs; Verilator's objects and precompiled headers (~150 MB)
        # would stay in the cache for every gateware version ever built.
        shutil.rmtree(folder / "obj")
    return library


class FastModel:
    """The gateware top in Verilator, driven from Python.

    Parameters
    ----------
    build : Build
        As for :class:`lanner.golden.top.Device`.
    quiet_limit : int, optional
        Cycles the device may work after the last byte without sending one; more, and it hung.
        By default four times the longest legitimate silence: 255 recall passes over the
        largest ROI after the frame's flush.

    Members
    -------
    build : Build
    quiet_limit : int
    """

    def __init__(self, build=DEFAULT_BUILD, quiet_limit=None):
        self.handle = None
        self.build = _check_build(build)
        self.quiet_limit = quiet_limit or 4 * (256 * build.max_roi ** 2
                                               + build.max_window * build.max_width + 100_000)
        path = build_library(build)
        self.lib = ctypes.CDLL(str(path))
        self.lib.lanner_create.restype = ctypes.c_void_p
        self.lib.lanner_destroy.argtypes = [ctypes.c_void_p]
        self.lib.lanner_feed.argtypes = [ctypes.c_void_p, ctypes.c_char_p, ctypes.c_long,
                                         ctypes.c_long, ctypes.c_long, ctypes.c_long,
                                         ctypes.c_long]
        self.lib.lanner_feed.restype = ctypes.c_long
        self.lib.lanner_read.argtypes = [ctypes.c_void_p, ctypes.c_char_p, ctypes.c_long]
        self.lib.lanner_read.restype = ctypes.c_long
        self.lib.lanner_cycles.argtypes = [ctypes.c_void_p]
        self.lib.lanner_cycles.restype = ctypes.c_ulonglong
        self.lib.lanner_max_backlog.argtypes = [ctypes.c_void_p]
        self.lib.lanner_max_backlog.restype = ctypes.c_long
        self.handle = self.lib.lanner_create()

    @property
    def cycles(self):
        """Clock cycles run so far."""
        return self.lib.lanner_cycles(self.handle)

    @property
    def max_backlog(self):
        """The most bytes that ever waited for the model in a paced :meth:`feed`: the buffer a
        link of that rate needs so that it is never throttled."""
        return self.lib.lanner_max_backlog(self.handle)

    def feed(self, data, rate=None):
        """Consume host bytes; return the record bytes they complete.

        ``rate``: the bytes arrive at this many per cycle, a fraction (``(num, den)``, at most
        1) as from a link; by default one is offered every cycle.
        """
        data = bytes(data)
        num, den = rate or (1, 1)
        if not 0 < num <= den:
            raise ValueError(f"rate must be a fraction in (0, 1], not {num}/{den}")
        taken = self.lib.lanner_feed(self.handle, data, len(data), MAX_CYCLES_PER_BYTE,
                                     self.quiet_limit, num, den)
        if taken < 0:
            raise ModelError(f"the simulated device took all {len(data)} bytes, then neither "
                             f"answered nor asked for more for {self.quiet_limit} cycles")
        if taken != len(data):
            raise ModelError(f"the simulated device stopped taking bytes after {taken} of "
                             f"{len(data)}")
        out = bytearray()
        chunk = ctypes.create_string_buffer(1 << 16)
        while True:
            count = self.lib.lanner_read(self.handle, chunk, len(chunk))
            if not count:
                return bytes(out)
            out += chunk.raw[:count]

    def close(self):
        if self.handle:
            self.lib.lanner_destroy(self.handle)
            self.handle = None

    def __del__(self):
        self.close()


def first_difference(expected, got):
    """Where two device byte streams first differ, in words (record, frame, field), or None.

    ``expected`` must be whole, valid records (a golden device's); ``got`` may be anything.
    """
    from ..golden.protocol import (RECORD_HEADER, RESULT, RecordError, RecordType,
                                   decode_record, split_records)

    if expected == got:
        return None
    want, _ = split_records(expected)
    offset = 0
    for n, (kind, seq, payload) in enumerate(want):
        size = RECORD_HEADER.size + len(payload) + 2
        mine, theirs = expected[offset:offset + size], got[offset:offset + size]
        if mine == theirs:
            offset += size
            continue
        if not theirs:
            return f"{len(want)} records expected, {n} received"
        where = f"record {n} (packet {seq})"
        try:
            have, _ = split_records(theirs)
        except RecordError as error:
            return f"{where}: expected {mine.hex()}, got {theirs.hex()} ({error})"
        if (have and kind == have[0][0] == RecordType.RESULT
                and len(payload) == len(have[0][2]) == RESULT.size):
            x, y = decode_record(payload), decode_record(have[0][2])
            for field in x._fields:
                if getattr(x, field) != getattr(y, field):
                    return (f"{where}, frame {x.frame}, field {field}: expected "
                            f"{getattr(x, field)}, got {getattr(y, field)}")
        return f"{where}: expected {mine.hex()}, got {theirs.hex()}"
    return f"{len(want)} records expected, more received"


def check_device_bytes(expected, got):
    """Compare a device's record bytes with the expected ones (a golden device's).

    Raises
    ------
    FrameMismatch
        Naming the :func:`first_difference`: the record, and the frame and the field of a
        result, or the count of records.
    """
    difference = first_difference(expected, got)
    if difference is not None:
        raise FrameMismatch(difference)
