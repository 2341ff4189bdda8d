"""Binary reconstruction by a propagation wave in block RAM, the twin of :mod:`lanner.golden.recall`.

The mask and the marker frames stream in and are stored (one bit per pixel each, raster order,
address = y·w + x). The wave then alternates forward and backward raster passes over the stored
frame, one pixel per clock, each pass updating the state in place exactly as the golden model
does: a pixel of the mask is set when it is set already or when a neighbour visited before it in
this pass is (left, upper-left, up, upper-right in the pass's own direction). A backward pass is a
forward pass over reversed addresses, so one datapath serves both. It stops after the first pass
other than the first that changes nothing, or at the runtime pass cap; then the result streams out.
"""

from amaranth.hdl import *
from amaranth.lib import data, enum, stream, wiring
from amaranth.lib.memory import Memory
from amaranth.lib.wiring import In, Out

from ..golden.recall import MAX_PASSES
from .frame import FramePosition, follow
from .stream import pixel_layout
from .window import check_positive

__all__ = ["Recall", "status_layout", "MAX_PASSES"]

status_layout = data.StructLayout({"passes": unsigned(8), "not_converged": unsigned(1)})


class _Phase(enum.Enum, shape=2):
    LOAD = 0
    PASS = 1
    OUTPUT = 2


class Recall(wiring.Component):
    """8-connected reconstruction of ``marker`` inside ``mask`` by a propagation wave.

    Bit-exact with :func:`lanner.golden.recall`, including the pass count and convergence.
    A pass over a w × h frame takes w·h + 2 cycles.

    Parameters
    ----------
    max_width, max_height : int
        Largest frame (the build's maximum ROI), default 128 × 128.
    well_formed : bool
        The input is well-formed by construction (inside the top): the malformed-frame checks
        are left out (:class:`~lanner.rtl.frame.FramePosition`).

    Members
    -------
    mask : ``In(stream.Signature(pixel_layout(1)))``
        The mask frame.
    marker : ``In(stream.Signature(pixel_layout(1)))``
        The marker frame, of the same size; either may arrive first.
    o : ``Out(stream.Signature(pixel_layout(1)))``
        The reconstruction, after the wave.
    status : ``Out(stream.Signature(status_layout))``
        One record per frame, before its reconstruction: passes run, and whether the wave
        ``not_converged`` (1: the cap was reached while the last pass still changed pixels).
    max_passes : ``In(8)``
        Pass cap, sampled when the wave starts; 0 counts as 1.
    error : ``Out(1)``
        Pulse: a malformed mask or marker frame, or the two of different sizes (both dropped).
    """

    def __init__(self, *, max_width=128, max_height=128, well_formed=False):
        self._well_formed = well_formed
        self._max_width = check_positive(max_width, "Maximum width")
        self._max_height = check_positive(max_height, "Maximum height")
        super().__init__({
            "mask": In(stream.Signature(pixel_layout(1))),
            "marker": In(stream.Signature(pixel_layout(1))),
            "o": Out(stream.Signature(pixel_layout(1))),
            "status": Out(stream.Signature(status_layout)),
            "max_passes": In(8, init=MAX_PASSES),
            "error": Out(1),
        })

    def elaborate(self, platform):
        m = Module()
        size = self._max_width * self._max_height
        m.submodules.mask_mem = mask_mem = Memory(shape=1, depth=size, init=[])
        m.submodules.state_mem = state_mem = Memory(shape=1, depth=size, init=[])
        # New values of the previous line of the pass, by column in pass order.
        m.submodules.above_mem = above_mem = Memory(shape=1, depth=self._max_width + 1, init=[])
        mask_wr, mask_rd = mask_mem.write_port(), mask_mem.read_port()
        state_wr, state_rd = state_mem.write_port(), state_mem.read_port()
        above_wr = above_mem.write_port()
        # Transparent: on frames one or two pixels wide, the pixel above (or above right) is the
        # one written by stage 2 in the very cycle that reads it.
        above_rd = above_mem.read_port(transparent_for=(above_wr,))        # column x, line above
        above_rd_right = above_mem.read_port(transparent_for=(above_wr,))  # column x+1

        phase = Signal(_Phase)
        last_x = Signal(range(self._max_width))   # frame width - 1
        last_y = Signal(range(self._max_height))
        last_n = Signal(range(size))              # pixels - 1

        # --- load: each input frame into its memory, independently -----------------------
        loaded = {}
        geometry = {}
        errors = []
        for name, port, mem_wr in (("mask", self.mask, mask_wr), ("marker", self.marker, state_wr)):
            position = FramePosition(max_beats=self._max_width, max_lines=self._max_height,
                                     well_formed=self._well_formed)
            m.submodules[f"{name}_position"] = position
            done = Signal(name=f"{name}_loaded")
            count = Signal(range(size), name=f"{name}_count")
            shape = Signal(data.StructLayout({"x": range(self._max_width),
                                              "y": range(self._max_height)}), name=f"{name}_shape")
            m.d.comb += port.ready.eq((phase == _Phase.LOAD) & ~done)
            accept = port.valid & port.ready
            follow(m, position, port)
            n = Mux(accept & port.p.sof, 0, count)
            m.d.comb += [
                mem_wr.addr.eq(n),
                mem_wr.data.eq(port.p.data[0]),
                mem_wr.en.eq(position.ok),
            ]
            with m.If(position.ok):
                m.d.sync += count.eq(n + 1)
            with m.If(position.done):
                m.d.sync += [done.eq(1), shape.x.eq(position.x), shape.y.eq(position.y)]
            loaded[name], geometry[name] = done, shape
            errors.append(position.error)

        # --- the wave ------------------------------------------------------------------------
        n = Signal(range(size))          # pixel index in pass order
        x = Signal(range(self._max_width))
        y = Signal(range(self._max_height))
        backward = Signal()
        issuing = Signal()               # a pixel's reads are issued this cycle
        passes = Signal(8)
        cap = Signal(8)
        changed = Signal()
        mismatch = Signal()

        # Stage 2 (the cycle after issue): the pixel's mask, state and neighbours.
        valid2 = Signal()
        addr2 = Signal(range(size))
        x2 = Signal.like(x)
        first_line2 = Signal()
        last_col2 = Signal()
        left = Signal()                  # new value of the previous pixel of this line
        up_left = Signal()
        up = above_rd.data & ~first_line2
        up_right = above_rd_right.data & ~first_line2 & ~last_col2
        new = mask_rd.data & (state_rd.data | (left & (x2 != 0)) | (up_left & (x2 != 0)) | up | up_right)

        address = Mux(backward, last_n - n, n)
        with m.If(phase == _Phase.PASS):
            m.d.comb += [
                mask_rd.addr.eq(address),
                state_rd.addr.eq(address),
                above_rd.addr.eq(x),
                above_rd_right.addr.eq(x + 1),
            ]
        m.d.sync += [
            valid2.eq(issuing),
            addr2.eq(address),
            x2.eq(x),
            first_line2.eq(y == 0),
            last_col2.eq(x == last_x),
        ]
        with m.If(valid2):
            m.d.comb += [
                state_wr.addr.eq(addr2),
                state_wr.data.eq(new),
                state_wr.en.eq(1),
                above_wr.addr.eq(x2),
                above_wr.data.eq(new),
                above_wr.en.eq(1),
            ]
            m.d.sync += [
                left.eq(new),
                up_left.eq(up),
                changed.eq(changed | (new != state_rd.data)),
            ]

        # --- output ----------------------------------------------------------------------------
        out_n = Signal(range(size + 1))
        out_x = Signal(range(self._max_width))
        out_y = Signal(range(self._max_height))
        out_valid = Signal()
        markers = Signal(3)
        advance = ~out_valid | self.o.ready
        m.d.comb += [
            self.o.valid.eq(out_valid),
            self.o.p.data[0].eq(state_rd.data),
            Cat(self.o.p.sof, self.o.p.eol, self.o.p.eof).eq(markers),
        ]
        with m.If(phase == _Phase.OUTPUT):
            m.d.comb += [state_rd.addr.eq(out_n), state_rd.en.eq(advance)]
        with m.If(self.status.ready):
            m.d.sync += self.status.valid.eq(0)

        m.d.sync += self.error.eq(Cat(*errors).any() | mismatch)
        with m.Switch(phase):
            with m.Case(_Phase.LOAD):
                with m.If(loaded["mask"] & loaded["marker"]):
                    m.d.sync += [loaded["mask"].eq(0), loaded["marker"].eq(0)]
                    with m.If(geometry["mask"].as_value() == geometry["marker"].as_value()):
                        shape = geometry["mask"]
                        m.d.sync += [
                            phase.eq(_Phase.PASS),
                            last_x.eq(shape.x), last_y.eq(shape.y),
                            last_n.eq((shape.y + 1) * (shape.x + 1) - 1),
                            n.eq(0), x.eq(0), y.eq(0), backward.eq(0), issuing.eq(1),
                            passes.eq(0), changed.eq(0),
                            cap.eq(Mux(self.max_passes == 0, 1, self.max_passes)),
                        ]
                    with m.Else():
                        m.d.comb += mismatch.eq(1)
            with m.Case(_Phase.PASS):
                with m.If(issuing):
                    m.d.sync += n.eq(n + 1)
                    with m.If(x == last_x):
                        m.d.sync += [x.eq(0), y.eq(y + 1)]
                    with m.Else():
                        m.d.sync += x.eq(x + 1)
                    with m.If(n == last_n):
                        m.d.sync += issuing.eq(0)
                # The pass ends once its last pixel is written (stage 2 is idle again).
                with m.Elif(~valid2):
                    done = (passes + 1 == cap) | ((passes != 0) & ~changed)
                    m.d.sync += [passes.eq(passes + 1), changed.eq(0)]
                    with m.If(done):
                        m.d.sync += [
                            phase.eq(_Phase.OUTPUT),
                            self.status.valid.eq(1),
                            self.status.p.passes.eq(passes + 1),
                            self.status.p.not_converged.eq((passes == 0) | changed),
                            out_n.eq(0), out_x.eq(0), out_y.eq(0), out_valid.eq(0),
                        ]
                    with m.Else():
                        m.d.sync += [n.eq(0), x.eq(0), y.eq(0), backward.eq(~backward),
                                     issuing.eq(1)]
            with m.Case(_Phase.OUTPUT):
                with m.If(advance):
                    with m.If(out_n <= last_n):
                        last_col = out_x == last_x
                        m.d.sync += [
                            out_valid.eq(1),
                            markers.eq(Cat(out_n == 0, last_col, last_col & (out_y == last_y))),
                            out_n.eq(out_n + 1),
                            out_x.eq(Mux(last_col, 0, out_x + 1)),
                            out_y.eq(out_y + Mux(last_col, 1, 0)),
                        ]
                    with m.Else():
                        m.d.sync += out_valid.eq(0)
                        with m.If(~self.status.valid | self.status.ready):
                            m.d.sync += phase.eq(_Phase.LOAD)
        return m
