"""Connected components with per-blob moments, and the acquisition candidate among them.

The twin of :mod:`lanner.golden.blobs` (``blobs`` then ``select``): one streaming pass, no label
image. A run detector cuts each line of the gated binary stream into runs of set pixels and
queues them; a labeller joins each run to the runs of the line above it touches (8-connected)
through a union-find table of open blobs, and at each line's end completes the blobs no run
continued, keeping the best candidate by :func:`lanner.golden.blobs.select`'s total order.
Only that candidate leaves the kernel: its choice does not depend on completion order. With
``score_bits``, each pixel brings a score and each blob keeps its peak, the highest peak being
the first key of the order (:func:`lanner.golden.blobs.select` with ``Scored`` blobs).

Sizes (``docs/system.md``): a line holds at most ``(max_width + 1) // 2`` runs, and a label is
alive only while a run of this line or the line above refers to it, so ``max_width + 1`` labels
never run out. The labeller takes a few cycles per run and per run of the line above; the queue
between detector and labeller absorbs busy lines, and the input stalls only on lines much busier
than a sky image's (``docs/system.md``, throughput).
"""

from amaranth.hdl import *
from amaranth.lib import data, enum, fifo, memory, stream, wiring
from amaranth.lib.wiring import In, Out
from amaranth.utils import bits_for, ceil_log2

from .centroid import gate_layout, moments_layout
from .frame import FramePosition, follow
from .stream import pixel_layout
from .window import check_max_width, check_positive

__all__ = ["Blobs", "SkyStepLimit"]


class _Return(enum.Enum, shape=2):
    MERGE = 0       # a run of the line above touches the current run
    COMPLETE = 1    # line end: a run of the line above, is its blob complete?
    FIXUP = 2       # line end: a run of this line gets its blob's final label


class _State(enum.Enum, shape=4):
    IDLE = 0
    SKIP_READ = 1
    SKIP_CHECK = 2
    SCAN_READ = 3
    SCAN_CHECK = 4
    FIND = 5
    FIND_CHECK = 6
    FINISH = 7
    COMPLETE_READ = 8
    COMPLETE_CHECK = 9
    FIXUP_READ = 10
    FIXUP_CHECK = 11
    RELEASE = 12
    NEXT_LINE = 13
    OUTPUT = 14
    JUDGE = 15


def _merge(m, target, a, b):
    """``target`` = the moments of the union of two disjoint pixel sets."""
    m.d.comb += [
        target.count.eq(a.count + b.count), target.sum_x.eq(a.sum_x + b.sum_x),
        target.sum_y.eq(a.sum_y + b.sum_y),
        target.xmin.eq(Mux(b.xmin < a.xmin, b.xmin, a.xmin)),
        target.xmax.eq(Mux(b.xmax > a.xmax, b.xmax, a.xmax)),
        target.ymin.eq(Mux(b.ymin < a.ymin, b.ymin, a.ymin)),
        target.ymax.eq(Mux(b.ymax > a.ymax, b.ymax, a.ymax)),
    ]


def _better(a, b, peaks=()):
    """``a`` comes before ``b`` in :func:`lanner.golden.blobs.select`'s order (the highest peak,
    ``peaks`` = (a's, b's) when the blobs have scores, then the largest)."""
    keys = [(*peaks, True)] if peaks else []
    keys += [(a.count, b.count, True), (a.ymin, b.ymin, False), (a.xmin, b.xmin, False),
            (a.ymax, b.ymax, False), (a.xmax, b.xmax, False), (a.sum_y, b.sum_y, False),
            (a.sum_x, b.sum_x, False)]
    result = C(0)
    for x, y, larger in reversed(keys):
        result = Mux(x == y, result, (x > y) if larger else (x < y))
    return result


class Blobs(wiring.Component):
    """The acquisition candidate of each binary frame: the best blob of ``blobs(gated frame)``.

    Bit-exact with ``select(blobs(gated), max_side, min_count)`` of :mod:`lanner.golden.blobs`
    (all zeros when no blob qualifies), gate as in :class:`~lanner.rtl.centroid.Centroid`. A
    malformed frame gives no record, only an ``error`` pulse (``docs/malformed.md``).

    Parameters
    ----------
    max_width, max_height : int
        Largest frame accepted.
    queue : int
        Runs the detector may queue ahead of the labeller.
    score_bits : int
        Bits of each pixel's score above its mark (0: no scores, every peak 0).
    well_formed : bool
        The input is well-formed by construction (inside the top): the malformed-frame checks
        are left out (:class:`~lanner.rtl.frame.FramePosition`).

    Members
    -------
    i : ``In(stream.Signature(pixel_layout(1 + score_bits)))``
        Binary pixels (bit 0), each with its score above.
    o : ``Out(stream.Signature(moments_layout(max_width, max_height)))``
        One record per frame, after its last pixel.
    gate : ``In(gate_layout(max_width, max_height))``
    gate_en : ``In(1)``
        As for :class:`~lanner.rtl.centroid.Centroid`; sampled with each frame's first pixel.
    max_side : ``In(8)``
        A candidate's bounding box is less than this wide and tall (``blob_max``).
    min_count : ``In(16)``
        A candidate has at least this many pixels (``blob_min``). Both sampled with each
        frame's first pixel.
    error : ``Out(1)``
        Pulse: one cycle for each malformed frame.
    """

    def __init__(self, *, max_width=4096, max_height=4096, queue=16, score_bits=0,
                 well_formed=False):
        self._well_formed = well_formed
        self._max_width = check_max_width(max_width, 1)
        self._max_height = check_positive(max_height, "Maximum height")
        self._queue = check_positive(queue, "Queue depth")
        if not isinstance(score_bits, int) or isinstance(score_bits, bool) or score_bits < 0:
            raise ValueError(f"Score width must be a non-negative integer, not {score_bits!r}")
        self._score_bits = score_bits
        super().__init__({
            "i": In(stream.Signature(pixel_layout(1 + score_bits))),
            "o": Out(stream.Signature(moments_layout(max_width, max_height))),
            "gate": In(gate_layout(max_width, max_height)),
            "gate_en": In(1),
            "max_side": In(8),
            "min_count": In(16),
            "error": Out(1),
        })

    def elaborate(self, platform):
        m = Module()
        width, height = self._max_width, self._max_height
        moments = moments_layout(width, height)
        column = unsigned(bits_for(width))              # 0 .. width: run ends are exclusive
        line = unsigned(bits_for(height))               # 0 .. height: the flush line
        labels = width + 1
        label = unsigned(ceil_log2(labels))
        max_runs = (width + 1) // 2
        run_layout = data.StructLayout({"start": column, "stop": column, "label": label})
        scored = self._score_bits > 0
        peak = {"peak": unsigned(self._score_bits)} if scored else {}
        # A root's entry was last written on the line whose end is checked or the one before,
        # so the line's parity tells them apart (a table of 126 bits fits one EBR fewer).
        entry_layout = data.StructLayout({"moments": moments, "parent": label, "line": 1, **peak})
        event_layout = data.StructLayout({
            "first": 1, "run": 1, "start": column, "stop": column, "eol": 1, "eof": 1,
            "y": line, "max_side": 8, "min_count": 16,      # these two: the frame's, at sof
            **peak})                                        # the run's

        # --- Run detector: one pixel per clock into the event queue -----------------------------
        i = self.i
        m.submodules.position = position = FramePosition(max_beats=width, max_lines=height,
                                                         well_formed=self._well_formed)
        m.submodules.events = events = fifo.SyncFIFOBuffered(width=event_layout.size,
                                                             depth=self._queue)
        m.d.comb += i.ready.eq(events.w_rdy)
        follow(m, position, i)
        m.d.comb += self.error.eq(position.error)
        accept = i.valid & i.ready
        start_frame = accept & i.p.sof
        gate = Signal.like(self.gate)
        gate_en = Signal()
        max_side = Signal(8)
        min_count = Signal(16)
        with m.If(start_frame):
            m.d.sync += [gate.eq(self.gate), gate_en.eq(self.gate_en), max_side.eq(self.max_side),
                         min_count.eq(self.min_count)]
        cur_gate = data.View(gate_layout(width, height),
                             Mux(start_frame, self.gate.as_value(), gate.as_value()))
        cur_gate_en = Mux(start_frame, self.gate_en, gate_en)
        x, y = position.x, position.y
        inside = ((y >= cur_gate.y) & (y < cur_gate.y + cur_gate.h)
                  & (x >= cur_gate.x) & (x < cur_gate.x + cur_gate.w))
        pixel = i.p.data[0] & (~cur_gate_en | inside)
        in_run = Signal()
        run_start = Signal(column)
        run_peak = Signal(self._score_bits)     # of the run so far
        fresh = Signal()            # no event of this frame queued yet
        was_in_run = in_run & ~start_frame
        event = Signal(event_layout)
        m.d.comb += [
            event.first.eq(fresh | start_frame),
            event.run.eq((pixel & i.p.eol) | (~pixel & was_in_run)),
            event.start.eq(Mux(was_in_run, run_start, x)),
            event.stop.eq(Mux(pixel, x + 1, x)),
            event.eol.eq(i.p.eol),
            event.eof.eq(i.p.eof),
            event.y.eq(y),
            event.max_side.eq(Mux(start_frame, self.max_side, max_side)),
            event.min_count.eq(Mux(start_frame, self.min_count, min_count)),
            events.w_data.eq(event),
            events.w_en.eq(position.ok & (i.p.eol | (~pixel & was_in_run))),
        ]
        if scored:
            # The run's peak with this pixel in it (a run's event comes at its first clear
            # pixel, or at its line's end with its last pixel).
            score = i.p.data[0][1:]
            peak_now = Mux(was_in_run & (run_peak > score), run_peak, score)
            m.d.comb += event.peak.eq(Mux(pixel, peak_now, run_peak))
            with m.If(position.ok & pixel):
                m.d.sync += run_peak.eq(peak_now)
        with m.If(start_frame):
            m.d.sync += fresh.eq(1)
        with m.If(events.w_en):
            m.d.sync += fresh.eq(0)
        with m.If(position.ok):
            m.d.sync += in_run.eq(pixel & ~i.p.eol)
            with m.If(pixel & ~was_in_run):
                m.d.sync += run_start.eq(x)

        # --- Labeller ---------------------------------------------------------------------------
        m.submodules.runs = runs_mem = memory.Memory(shape=run_layout, depth=2 * max_runs, init=[])
        m.submodules.table = table_mem = memory.Memory(shape=entry_layout, depth=labels, init=[])
        runs_r, runs_w = runs_mem.read_port(), runs_mem.write_port()
        table_r, table_w = table_mem.read_port(), table_mem.write_port()
        clear = Signal()
        # Buffered FIFOs read synchronously, so their storage is block RAM, not LUTs; a label
        # written is readable two cycles later, which FINISH and RELEASE wait for.
        m.submodules.free = free = ResetInserter(clear)(
            fifo.SyncFIFOBuffered(width=label.width, depth=labels))
        m.submodules.merged = merged = ResetInserter(clear)(
            fifo.SyncFIFOBuffered(width=label.width, depth=max_runs))

        ev = Signal(event_layout)
        bank = Signal()                         # the line above's runs are in bank `bank`
        run_index = range(max_runs + 1)
        above = Signal(run_index)               # runs of the line above
        here = Signal(run_index)                # runs of this line so far
        j = Signal(run_index)                   # first run above that may touch the current run
        k = Signal(run_index)
        fresh_label = Signal(label)            # labels never taken yet start here
        acc = Signal(moments)
        acc_peak = Signal(self._score_bits)
        root = Signal(label)
        have_root = Signal()
        find = Signal(label)
        ret = Signal(_Return)
        mark = Signal(line)                     # the line whose end is being processed
        flushed = Signal()
        best = Signal(moments)
        best_peak = Signal(self._score_bits)
        completed = Signal(moments)             # a finished blob, to JUDGE
        completed_peak = Signal(self._score_bits)
        limits = Signal(event_layout)           # `max_side`, `min_count` of this frame
        run = runs_r.data
        found = table_r.data
        joined = Signal(moments)
        _merge(m, joined, acc, found.moments)
        found_peak = found.peak if scored else C(0, 0)
        joined_peak = Mux(found_peak > acc_peak, found_peak, acc_peak)
        fixing = Signal(run_layout)             # the run of this line being fixed up

        def base(which):
            return which * max_runs

        with m.FSM():
            with m.State(_State.IDLE):
                m.d.comb += events.r_en.eq(1)
                with m.If(events.r_rdy):
                    new = data.View(event_layout, events.r_data)
                    m.d.sync += ev.eq(new)
                    with m.If(new.first):
                        m.d.comb += clear.eq(1)
                        m.d.sync += [limits.eq(new), bank.eq(0), above.eq(0), here.eq(0), j.eq(0),
                                     fresh_label.eq(0), best.eq(0), best_peak.eq(0),
                                     flushed.eq(0)]
                    with m.If(new.run):
                        m.next = _State.SKIP_READ
                    with m.Else():
                        m.d.sync += [mark.eq(new.y), k.eq(0)]
                        m.next = _State.COMPLETE_READ
                    # The run's own moments.
                    count = new.stop - new.start
                    m.d.sync += [
                        acc.count.eq(count),
                        acc.sum_x.eq((count * (new.start + new.stop - 1)) >> 1),
                        acc.sum_y.eq(count * new.y),
                        acc.xmin.eq(new.start), acc.xmax.eq(new.stop - 1),
                        acc.ymin.eq(new.y), acc.ymax.eq(new.y),
                        acc_peak.eq(new.peak if scored else 0),
                        have_root.eq(0),
                    ]

            # Skip the runs above that end left of this run (they touch no later run either).
            with m.State(_State.SKIP_READ):
                m.d.comb += runs_r.addr.eq(base(bank) + j)
                m.next = _State.SKIP_CHECK
            with m.State(_State.SKIP_CHECK):
                # j, k only count up to their bounds: != is < without a carry chain.
                with m.If((j != above) & (run.stop < ev.start)):
                    m.d.sync += j.eq(j + 1)
                    m.next = _State.SKIP_READ
                with m.Else():
                    m.d.sync += k.eq(j)
                    m.next = _State.SCAN_READ

            # Every run above from j on that starts at most one column past this run touches it.
            with m.State(_State.SCAN_READ):
                m.d.comb += runs_r.addr.eq(base(bank) + k)
                m.next = _State.SCAN_CHECK
            with m.State(_State.SCAN_CHECK):
                with m.If((k != above) & (run.start <= ev.stop)):
                    m.d.sync += [find.eq(run.label), ret.eq(_Return.MERGE), k.eq(k + 1)]
                    m.next = _State.FIND
                with m.Else():
                    m.next = _State.FINISH

            # Union-find: follow parents to the root; its entry is then in `found`.
            with m.State(_State.FIND):
                m.d.comb += table_r.addr.eq(find)
                m.next = _State.FIND_CHECK
            with m.State(_State.FIND_CHECK):
                with m.If(found.parent != find):
                    m.d.sync += find.eq(found.parent)
                    m.next = _State.FIND
                with m.Elif(ret == _Return.MERGE):
                    with m.If(~have_root | (find != root)):
                        m.d.sync += [acc.eq(joined), acc_peak.eq(joined_peak)]
                    with m.If(~have_root):
                        m.d.sync += [root.eq(find), have_root.eq(1)]
                    with m.Elif(find != root):
                        # The other blob joins ours; its label forwards until this line ends.
                        m.d.comb += [
                            table_w.addr.eq(find), table_w.en.eq(1),
                            table_w.data.eq(Cat(found.moments, root, found.line, found_peak)),
                            merged.w_en.eq(1), merged.w_data.eq(find),
                        ]
                    m.next = _State.SCAN_READ
                with m.Elif(ret == _Return.COMPLETE):
                    with m.If(found.line != mark[0]):
                        # No run of this line continued the blob: it is complete.
                        fm = found.moments
                        m.d.sync += [completed.eq(fm), completed_peak.eq(found_peak)]
                        m.d.comb += [
                            table_w.addr.eq(find), table_w.en.eq(1),
                            # Reported: not again.
                            table_w.data.eq(Cat(fm, find, mark[0], found_peak)),
                            free.w_en.eq(1), free.w_data.eq(find),
                        ]
                        m.next = _State.JUDGE
                    with m.Else():
                        m.next = _State.COMPLETE_READ
                    m.d.sync += k.eq(k + 1)
                with m.Else():
                    with m.If(find != fixing.label):
                        m.d.comb += [
                            runs_w.addr.eq(base(~bank) + k), runs_w.en.eq(1),
                            runs_w.data.eq(Cat(fixing.start, fixing.stop, find)),
                        ]
                    m.d.sync += k.eq(k + 1)
                    m.next = _State.FIXUP_READ

            with m.State(_State.FINISH):
                # Never a fresh label while a freed one is on its way out of the FIFO.
                with m.If(have_root | free.r_rdy | (free.level == 0)):
                    new_label = Mux(free.r_rdy, free.r_data, fresh_label)
                    label_now = Mux(have_root, root, new_label)[:label.width]
                    with m.If(~have_root):
                        m.d.comb += free.r_en.eq(1)
                        with m.If(~free.r_rdy):
                            m.d.sync += fresh_label.eq(fresh_label + 1)
                    m.d.comb += [
                        table_w.addr.eq(label_now), table_w.en.eq(1),
                        table_w.data.eq(Cat(acc, label_now, ev.y[0], acc_peak)),
                        runs_w.addr.eq(base(~bank) + here), runs_w.en.eq(1),
                        runs_w.data.eq(Cat(ev.start, ev.stop, label_now)),
                    ]
                    m.d.sync += here.eq(here + 1)
                    with m.If(ev.eol):
                        m.d.sync += [mark.eq(ev.y), k.eq(0)]
                        m.next = _State.COMPLETE_READ
                    with m.Else():
                        m.next = _State.IDLE

            # A completed blob against the best so far, from a register: the comparisons are
            # too long a path after the table's read (timing, docs/hardware.md).
            with m.State(_State.JUDGE):
                candidate = ((completed.count >= limits.min_count)
                             & (completed.xmax - completed.xmin < limits.max_side)
                             & (completed.ymax - completed.ymin < limits.max_side))
                peaks = (completed_peak, best_peak) if scored else ()
                with m.If(candidate & ((best.count == 0) | _better(completed, best, peaks))):
                    m.d.sync += [best.eq(completed), best_peak.eq(completed_peak)]
                m.next = _State.COMPLETE_READ

            # Line end, 1: the blobs of the runs above that no run of this line continued.
            with m.State(_State.COMPLETE_READ):
                m.d.comb += runs_r.addr.eq(base(bank) + k)
                with m.If(k != above):
                    m.next = _State.COMPLETE_CHECK
                with m.Else():
                    m.d.sync += k.eq(0)
                    m.next = _State.FIXUP_READ
            with m.State(_State.COMPLETE_CHECK):
                m.d.sync += [find.eq(run.label), ret.eq(_Return.COMPLETE)]
                m.next = _State.FIND

            # Line end, 2: the runs of this line get their blobs' roots, so no label forwards.
            with m.State(_State.FIXUP_READ):
                m.d.comb += runs_r.addr.eq(base(~bank) + k)
                with m.If(k != here):
                    m.next = _State.FIXUP_CHECK
                with m.Else():
                    m.next = _State.RELEASE
            with m.State(_State.FIXUP_CHECK):
                m.d.sync += [find.eq(run.label), ret.eq(_Return.FIXUP), fixing.eq(run)]
                m.next = _State.FIND

            # Line end, 3: the labels that forwarded are free again.
            with m.State(_State.RELEASE):
                m.d.comb += [merged.r_en.eq(1), free.w_en.eq(merged.r_rdy),
                             free.w_data.eq(merged.r_data)]
                with m.If(merged.level == 0):
                    m.next = _State.NEXT_LINE

            with m.State(_State.NEXT_LINE):
                m.d.sync += [bank.eq(~bank), above.eq(here), here.eq(0), j.eq(0)]
                with m.If(ev.eof & ~flushed):
                    # After the last line, a line without runs completes every open blob.
                    m.d.sync += [mark.eq(ev.y + 1), k.eq(0), flushed.eq(1)]
                    m.next = _State.COMPLETE_READ
                with m.Elif(ev.eof):
                    m.next = _State.OUTPUT
                with m.Else():
                    m.next = _State.IDLE

            with m.State(_State.OUTPUT):
                m.d.comb += [self.o.valid.eq(1), self.o.p.eq(best)]
                with m.If(self.o.ready):
                    m.next = _State.IDLE
        return m


class SkyStepLimit(wiring.Component):
    """The first line of each gray frame whose sum steps against the sum ``distance`` lines
    above, the twin of :func:`lanner.golden.blobs.sky_step_limit`.

    A line ``y >= distance`` steps when ``|S[y] - S[y - distance]| > step · width``, ``S`` a
    line's sum of gray levels; ``step · width`` is formed once, at the end of the first line,
    when the width is known.

    Parameters
    ----------
    max_width, max_height : int
        Largest frame accepted.
    distance : int
        Lines between the two sums compared; the last ``distance`` sums are kept.
    well_formed : bool
        The input is well-formed by construction (inside the top): the malformed-frame checks
        are left out (:class:`~lanner.rtl.frame.FramePosition`).

    Members
    -------
    i : ``In(stream.Signature(pixel_layout(8)))``
        Gray pixels.
    step : ``In(8)``
        Sampled with each frame's first pixel.
    o : ``Out(stream.Signature(unsigned(bits_for(max_height))))``
        One per frame: the first stepping line, or the height if none.
    error : ``Out(1)``
        Pulse: one cycle for each malformed frame.
    """

    def __init__(self, *, max_width=4096, max_height=4096, distance=8, well_formed=False):
        self._well_formed = well_formed
        self._max_width = check_max_width(max_width, 1)
        self._max_height = check_positive(max_height, "Maximum height")
        self._distance = check_positive(distance, "Distance")
        super().__init__({
            "i": In(stream.Signature(pixel_layout(8))),
            "step": In(8),
            "o": Out(stream.Signature(unsigned(bits_for(max_height)))),
            "error": Out(1),
        })

    def elaborate(self, platform):
        m = Module()
        i, o = self.i, self.o
        m.submodules.position = position = FramePosition(max_beats=self._max_width,
                                                         max_lines=self._max_height,
                                                         well_formed=self._well_formed)
        m.d.comb += i.ready.eq(~(o.valid & ~o.ready & i.p.eof))
        follow(m, position, i)
        m.d.comb += self.error.eq(position.error)
        start = i.valid & i.ready & i.p.sof
        step = Signal(8)
        with m.If(start):
            m.d.sync += step.eq(self.step)
        cur_step = Mux(start, self.step, step)
        sum_bits = bits_for(self._max_width * 255)
        line_sum = Signal(sum_bits)
        history = [Signal(sum_bits, name=f"sum_{n}") for n in range(self._distance)]
        bound = Signal(sum_bits + 1)             # step · width, from the first line's end on
        limit = Signal.like(o.p)
        found = Signal()
        pixel = i.p.data[0]
        sum_now = Mux(position.x == 0, 0, line_sum) + pixel
        # |S - S_older| > bound as S - S_older > bound or S - S_older + bound < 0: one
        # subtraction, no absolute value (area: the Cynthion's LUT4 budget).
        difference = Signal(signed(sum_bits + 1))
        m.d.comb += difference.eq(sum_now - history[-1])
        below = difference + bound
        steps = (position.y >= self._distance) & ((difference > bound) | below[-1])
        cur_found = found & ~start
        with m.If(position.ok):
            m.d.sync += line_sum.eq(sum_now)
            with m.If(start):
                m.d.sync += found.eq(0)
            with m.If(i.p.eol):
                m.d.sync += [history[0].eq(sum_now),
                             *(new.eq(old) for old, new in zip(history, history[1:]))]
                with m.If(position.first_line):
                    m.d.sync += bound.eq(cur_step * (position.x + 1))
                with m.If(steps & ~cur_found):
                    m.d.sync += [limit.eq(position.y), found.eq(1)]
        with m.If(o.ready):
            m.d.sync += o.valid.eq(0)
        with m.If(position.done):
            m.d.sync += [o.valid.eq(1),
                         o.p.eq(Mux(cur_found, limit, Mux(steps, position.y, position.y + 1)))]
        return m
