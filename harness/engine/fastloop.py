"""The stepping loop in C (``step_loop.c``), for FMUs whose own steps take a few
microseconds: a Python loop spends more than that on its ctypes calls alone.

The C loop runs the schedule of :mod:`.schedule` (its Python oracle), on the same
objects: each instance's port groups (value-reference and value arrays), the FMUs'
function pointers that fmpy loaded, the scenario rows converted beforehand and the
record (or a streamed record's buffer: ``Loop.row0`` is the record row of its first row,
and its scenario rows a window from step ``Loop.scen_row0`` on: :meth:`Prepared.point_scenario`).
Python runs it in chunks of steps and between chunks checks for an interrupt, updates
the progress bar and logs a doStep that returned Warning. A chunk takes about
:data:`CHUNK_SECONDS` of time: the first is :data:`CHUNK` steps, and each next one twice or
half the steps of the last when that took less than half or more than twice as long. An
interrupt is then seen within a few milliseconds (or one step of an FMU slower than that),
where 64 steps of a slow FMU took seconds, and a fast pair returns to Python a tenth as
often (64 of its steps take 0.1 ms). A status above
Warning, or an FMI 3.0 doStep that asks to terminate the simulation, returns to Python,
which reports it (or finishes the step and ends the run) exactly as the Python loop does.

The library is compiled by ``helicosim build`` (:func:`compile`) or on first use, with the
``ziglang`` package's ``zig cc``, into the cache (:func:`helicosim.toolchain.cached_build`,
keyed by the source, the compiler's version and its flags). Where that fails, or with
``HELICOSIM_LOOP=python``, the Python loop runs instead (the same numbers: both do the
same double arithmetic).
"""

from __future__ import annotations

import ctypes
import logging
import os
import platform
from pathlib import Path

import numpy as np

from helicosim.errors import HelicosimError
from helicosim.toolchain import cached_build

log = logging.getLogger("helicosim")

SOURCE = Path(__file__).with_name("step_loop.c")
#: the steps of a run's first C chunk
CHUNK = 64
#: the time a chunk of C steps aims at [s], and its most steps
CHUNK_SECONDS = 0.002
CHUNK_MAX = 1 << 16

E_DOUBLE, E_INT32, E_BOOL_INT, E_BOOL_BYTE = 0, 1, 2, 3
#: element kinds of FMI 3.0's other numeric types (step_loop.c's enum)
E_OTHER = {
    ctypes.c_float: 4,
    ctypes.c_int8: 5,
    ctypes.c_uint8: 6,
    ctypes.c_int16: 7,
    ctypes.c_uint16: 8,
    ctypes.c_uint32: 9,
    ctypes.c_int64: 10,
    ctypes.c_uint64: 11,
}


class Link(ctypes.Structure):
    _fields_ = [
        ("i", ctypes.c_int32),
        ("src_elem", ctypes.c_int32),
        ("src", ctypes.c_void_p),
        ("j", ctypes.c_int32),
        ("scaled", ctypes.c_int32),
        ("gain", ctypes.c_double),
        ("offset", ctypes.c_double),
    ]


class Group(ctypes.Structure):
    _fields_ = [
        ("elem", ctypes.c_int32),
        ("n", ctypes.c_int32),
        ("vr", ctypes.c_void_p),
        ("val", ctypes.c_void_p),
        ("fn", ctypes.c_void_p),
        ("n_scen", ctypes.c_int32),
        ("scen", ctypes.c_void_p),
        ("n_links", ctypes.c_int32),
        ("links", ctypes.c_void_p),
        ("record_at", ctypes.c_int32),
    ]


class Comp(ctypes.Structure):
    _fields_ = [
        ("version", ctypes.c_int32),
        ("component", ctypes.c_void_p),
        ("do_step", ctypes.c_void_p),
        ("n_in", ctypes.c_int32),
        ("n_out", ctypes.c_int32),
        ("in_", ctypes.c_void_p),
        ("out", ctypes.c_void_p),
    ]


class Loop(ctypes.Structure):
    _fields_ = [
        ("n_comp", ctypes.c_int32),
        ("comps", ctypes.c_void_p),
        ("jacobi", ctypes.c_int32),
        ("t0", ctypes.c_double),
        ("h", ctypes.c_double),
        ("record", ctypes.c_void_p),
        ("n_cols", ctypes.c_int32),
        ("row0", ctypes.c_int64),
        ("scen_row0", ctypes.c_int64),
        ("stop_comp", ctypes.c_int32),
        ("stop_call", ctypes.c_int32),
        ("stop_group", ctypes.c_int32),
        ("stop_status", ctypes.c_int32),
        ("stop_terminate", ctypes.c_int32),
        ("stop_early", ctypes.c_int32),
        ("stop_time", ctypes.c_double),
    ]


_LIB: ctypes.CDLL | None | bool = None  # None: not tried yet; False: not available


def next_chunk(steps: int, seconds: float) -> int:
    """The steps of the next chunk after one of ``steps`` that took ``seconds``."""
    if seconds < CHUNK_SECONDS / 2 and steps < CHUNK_MAX:
        return steps * 2
    if seconds > CHUNK_SECONDS * 2 and steps > 1:
        return steps // 2
    return steps


def compile() -> Path:  # noqa: A001 - the build command's name for it
    """Compile the C loop into the cache now (``helicosim build``), so that no run compiles
    it; returns the library. Raises OSError naming the compiler's complaint."""
    suffix = {"Darwin": ".dylib", "Windows": ".dll"}.get(platform.system(), ".so")
    return cached_build(SOURCE, f"step_loop{suffix}", shared=True)


def library() -> ctypes.CDLL | None:
    """The compiled loop, or None (the Python loop runs): compiled once per source version,
    compiler version and flags."""
    global _LIB
    choice = os.environ.get("HELICOSIM_LOOP", "").lower()
    if choice not in ("", "c", "python"):
        raise HelicosimError(
            f"HELICOSIM_LOOP={os.environ['HELICOSIM_LOOP']!r}: expected c or python (unset: c, where it compiles)"
        )
    if _LIB is None:
        if choice == "python":
            return None
        try:
            path = compile()
            lib = ctypes.CDLL(str(path))
            lib.loop_run.argtypes = [ctypes.POINTER(Loop), ctypes.c_int64, ctypes.c_int64]
            lib.loop_run.restype = ctypes.c_int64
            _LIB = lib
        except OSError as exc:
            log.warning("the C stepping loop is not available (%s): using the Python loop", exc)
            _LIB = False
    return _LIB if isinstance(_LIB, ctypes.CDLL) else None


def _elem(group) -> int:
    t = group.val._type_
    if t is ctypes.c_double:
        return E_DOUBLE
    if t is ctypes.c_bool:
        return E_BOOL_BYTE
    if group.ctype == "Boolean":
        return E_BOOL_INT
    if group.ctype in ("Integer", "Real"):
        return E_INT32
    return E_OTHER[t]


class Prepared:
    """The C structures of one run (they point into the instances' arrays: keep this alive)."""

    def __init__(self, order, recorder, jacobi: bool, t0: float, h: float):
        self.order = order
        self._keep: list = []
        self._scen: list[tuple] = []  # (C group, port group) of every scenario-driven input group
        self._scen_rows: list[np.ndarray] = []  # their rows as the C loop reads them
        comps = (Comp * len(order))()
        starts = {inst.name: start for inst, start in recorder.starts}
        for ci, inst in enumerate(order):
            c = comps[ci]
            c.version = inst.api.version
            c.component = inst.fmu.component
            c.do_step = ctypes.cast(inst._c(inst.api.do_step), ctypes.c_void_p)
            c.n_in, c.in_ = self._groups(inst, inst.in_groups, inst.api.set, None)
            c.n_out, c.out = self._groups(inst, inst.out_groups, inst.api.get, starts[inst.name])
        self.loop = Loop(
            n_comp=len(order),
            comps=ctypes.cast(comps, ctypes.c_void_p),
            jacobi=int(jacobi),
            t0=t0,
            h=h,
            record=recorder.data.ctypes.data_as(ctypes.c_void_p),
            n_cols=recorder.data.shape[1],
        )
        self._keep += [comps, recorder.data]
        self.point_scenario()

    def _groups(self, inst, groups, names, record_start):
        arr = (Group * max(1, len(groups)))()
        at = record_start
        for gi, g in enumerate(groups):
            s = arr[gi]
            s.elem, s.n = _elem(g), len(g)
            s.vr = ctypes.cast(g.vr, ctypes.c_void_p)
            s.val = ctypes.cast(g.val, ctypes.c_void_p)
            s.fn = ctypes.cast(inst._c(names[g.ctype]), ctypes.c_void_p)
            if record_start is not None:
                s.record_at = at
                at += len(g)
                continue
            s.n_scen = g.n_scen
            if g.n_scen:
                self._scen.append((s, g))
            links = [(i, src, j, 0, 1.0, 0.0) for i, src, j in g.copies]
            links += [(i, src, j, 1, gain, offset) for i, src, j, gain, offset in g.scaled]
            if links:
                la = (Link * len(links))()
                for li, (i, src, j, scaled, gain, offset) in enumerate(links):
                    src_elem = {ctypes.c_double: E_DOUBLE, ctypes.c_bool: E_BOOL_BYTE}.get(src._type_)
                    if src_elem is None and src._type_ in E_OTHER and g.ctype not in ("Integer", "Boolean"):
                        src_elem = E_OTHER[src._type_]
                    if src_elem is None:  # an int array: Integer or FMI 2.0 Boolean (copied as int)
                        src_elem = E_INT32
                    la[li] = Link(i, src_elem, ctypes.cast(src, ctypes.c_void_p), j, scaled, gain, offset)
                self._keep.append(la)
                s.n_links, s.links = len(links), ctypes.cast(la, ctypes.c_void_p)
        self._keep.append(arr)
        return len(groups), ctypes.cast(arr, ctypes.c_void_p)

    def point_scenario(self, step0: int = 0) -> None:
        """Point the C input groups at their port groups' scenario blocks, whose first row
        is that of step ``step0`` (a streamed run's inputs come a window of rows at a time)."""
        self._scen_rows = []
        for s, g in self._scen:
            rows = np.ascontiguousarray(g.scen_block, dtype=np.float64)
            self._scen_rows.append(rows)
            s.scen = rows.ctypes.data_as(ctypes.c_void_p)
        self.loop.scen_row0 = step0
