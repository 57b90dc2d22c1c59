"""Pre-serialised lpv_msgs/StateSpaceModel: the CDR bytes of one grid's messages, written in place.

Every message the node publishes for one grid has the same layout: the array lengths, the names,
the mode list and the grid id do not change with Mach, so neither do the offsets of the fields
that do (stamp, Mach, matrices, slopes, bracket, mode frequencies, status).  A
:class:`ModelSerializer` serialises the constant part once into a buffer and, per update, writes
the changing fields at their offsets (numpy copies and ``struct.pack_into``); the node publishes
the bytes (``Publisher.publish(bytes)``, rmw's serialised-message path).  That skips building a
Python message (``model_to_msg``) and the type support's conversion of it, the bulk of the node's
per-update work besides the executor.

The format is plain CDR (XCDR1) as Fast DDS writes it for ROS 2: a 4-byte encapsulation header
(``00 01 00 00`` little-endian, ``00 00 00 00`` big-endian), then the fields in .msg order, each
primitive aligned to its size relative to the end of that header; a string is a uint32 length
that counts its terminating NUL, the bytes and the NUL; a sequence is a uint32 count then the
elements (no alignment for the elements of an empty sequence).  Padding bytes are written as
zeros.  The node checks at start that rclpy reads the bytes back to exactly the message
``model_to_msg`` builds, and falls back to that path otherwise (tests compare byte for byte
against rosbags' CDR serialiser and round-trip through rclpy).

Nothing here imports rclpy.
"""

from __future__ import annotations

import math
import struct
import sys
from collections.abc import Sequence

import numpy as np

from ..schedule import LpvGrid, ScheduledModel
from ..serving import ModeSummary, all_finite, parameter_unit, signal_unit

__all__ = ["ModelSerializer"]

_SLOTS = ("a", "b", "e", "c", "d")
#: A uint32 count below 2**20 read (with a zero or another count) as one float64 word gives a
#: subnormal or zero, never NaN or inf: the finiteness check may read across the counts.
_COUNT_LIMIT = 1 << 20


class _Writer:
    """Appends CDR fields to a buffer, aligned relative to the payload (after the 4-byte header)."""

    def __init__(self, order: str) -> None:
        self.order = order
        self.buf = bytearray(b"\x00\x01\x00\x00" if order == "<" else b"\x00\x00\x00\x00")

    def align(self, size: int) -> int:
        pad = -(len(self.buf) - 4) % size
        self.buf += b"\x00" * pad
        return len(self.buf)

    def put(self, fmt: str, *values: float | int) -> int:
        """One primitive (``fmt`` a single struct code); returns its offset in the buffer."""
        off = self.align(struct.calcsize(fmt))
        self.buf += struct.pack(self.order + fmt, *values)
        return off

    def string(self, text: str) -> None:
        data = text.encode("utf-8")
        if b"\x00" in data:
            raise ValueError(f"string {text!r} contains a NUL character")
        self.put("I", len(data) + 1)
        self.buf += data + b"\x00"

    def strings(self, texts: Sequence[str]) -> None:
        self.put("I", len(texts))
        for t in texts:
            self.string(t)

    def sequence(self, count: int, size: int) -> int:
        """A sequence of ``count`` zero primitives of ``size`` bytes; the offset of its first element."""
        self.put("I", count)
        if count == 0:
            return len(self.buf)
        off = self.align(size)
        self.buf += bytes(size * count)
        return off

    def doubles(self, count: int) -> int:
        """A float64 sequence of ``count`` zeros; returns the offset of its first element."""
        return self.sequence(count, 8)


class ModelSerializer:
    """CDR bytes of the StateSpaceModel messages of one grid, built by writing fields in place.

    Parameters
    ----------
    grid : LpvGrid
        The grid served (fixes the array lengths, names and mode list).
    grid_id : str
        The ``grid_id`` field.
    frame_id : str, keyword-only
        ``header.frame_id``.
    modes : sequence of ModeSummary, keyword-only
        A mode summary of this grid (its names and aligned indices are constant; the values are
        rewritten per message).  Default: the summary at the grid's first point.

    Notes
    -----
    Not thread-safe: one buffer is rewritten per call of :meth:`encode`.
    """

    def __init__(self, grid: LpvGrid, grid_id: str, *, frame_id: str = "",
                 modes: Sequence[ModeSummary] | None = None) -> None:
        from ..serving import mode_summary

        order = "<" if sys.byteorder == "little" else ">"
        self.order = order
        first = grid.evaluate(tuple(float(v[0]) for v in grid.grid.values))
        m = first.model
        if modes is None:
            modes = mode_summary(grid, first)
        self.mode_keys = tuple((s.name, int(s.aligned_index)) for s in modes)
        w = _Writer(order)
        self._stamp = w.put("i", 0)
        w.put("I", 0)
        w.string(frame_id)
        self._mach = w.put("d", 0.0)
        self.names = names = tuple(grid.parameter_names)
        k = len(names)
        self.is_mach = names == ("mach",)
        self.mach_axis = names.index("mach") if "mach" in names else -1
        w.strings(list(names))
        w.strings([parameter_unit(n) for n in names])
        self._point = w.doubles(k)
        self._requested = w.doubles(k)
        for dim in (m.n_states, m.n_inputs, m.n_disturbances, m.n_outputs):
            w.put("I", int(dim))
        self.sizes = {k: int(getattr(m, k).size) for k in _SLOTS}
        if (2 + k) * sum(self.sizes.values()) >= _COUNT_LIMIT:
            raise ValueError(f"model too large for the pre-serialised path ({sum(self.sizes.values())} values)")
        offsets = {}
        for key in _SLOTS:
            offsets[key] = w.doubles(self.sizes[key])
        # d*_dmach (filled on a 1-D Mach grid, else empty), then d*_dparameters (one block per axis).
        for key in _SLOTS:
            offsets["dm" + key] = w.doubles(self.sizes[key] if self.is_mach else 0)
        for key in _SLOTS:
            offsets["dp" + key] = w.doubles(k * self.sizes[key])
        groups = (m.state_names, m.input_names, m.disturbance_names, m.output_names)
        for names in groups:
            w.strings(list(names))
        for names in groups:
            w.strings([signal_unit(n) for n in names])
        self._lowers = w.sequence(k, 4)
        self._uppers = w.sequence(k, 4)
        self._weights = w.doubles(k)
        self._lower = w.put("I", 0)
        self._upper = w.put("I", 0)
        self._weight = w.put("d", 0.0)
        w.put("I", len(self.mode_keys))
        self._modes: list[tuple[int, int]] = []
        for mode_name, index in self.mode_keys:
            w.string(mode_name)
            w.put("I", index)
            off_wn = w.put("d", 0.0)
            w.put("d", 0.0)
            self._modes.append((off_wn, w.put("B", 0)))
        w.string(grid_id)
        self._status = w.put("B", 0)
        self._flags = w.put("B", 0)
        self._age = w.put("d", 0.0)
        self.buf = w.buf
        dt = np.dtype(np.float64).newbyteorder("<" if order == "<" else ">")
        views = {key: np.frombuffer(self.buf, dtype=dt, count=self.sizes[key[-1]] * (k if key[:2] == "dp" else 1),
                                    offset=off)
                 for key, off in offsets.items() if self.is_mach or not key.startswith("dm")}
        # Per matrix: its view, the views of its slopes (one block per axis) and of d*_dmach, shaped as the
        # matrix, so that one update is one copy per array (no reshape, no index arithmetic).
        self._fields = [(key, views[key].reshape(getattr(m, key).shape),
                         views["dp" + key].reshape(k, *getattr(m, key).shape),
                         views["dm" + key].reshape(getattr(m, key).shape) if self.is_mach else None)
                        for key in _SLOTS]
        self._point_view = np.frombuffer(self.buf, dtype=dt, count=k, offset=self._point)
        self._requested_view = np.frombuffer(self.buf, dtype=dt, count=k, offset=self._requested)
        self._weights_view = np.frombuffer(self.buf, dtype=dt, count=k, offset=self._weights)
        it = np.dtype(np.uint32).newbyteorder("<" if order == "<" else ">")
        self._lowers_view = np.frombuffer(self.buf, dtype=it, count=k, offset=self._lowers)
        self._uppers_view = np.frombuffer(self.buf, dtype=it, count=k, offset=self._uppers)
        # All matrix and slope values, with the counts and padding between them (see _COUNT_LIMIT).
        start, end = offsets["a"], offsets["dpd"] + 8 * k * self.sizes["d"]
        self._all = np.frombuffer(self.buf, dtype=dt, count=(end - start) // 8, offset=start)
        self._pack_stamp = struct.Struct(order + "iI").pack_into
        self._pack_d = struct.Struct(order + "d").pack_into
        self._pack_i = struct.Struct(order + "I").pack_into
        self._pack_mode = struct.Struct(order + "dd").pack_into
        self._pack_b = struct.Struct("B").pack_into

    @property
    def size(self) -> int:
        """Length of every message in bytes (with the encapsulation header)."""
        return len(self.buf)

    def encode(self, sched: ScheduledModel, modes: Sequence[ModeSummary], status: int, stamp_ns: int,
               input_flags: int = 0, input_age: float = 0.0) -> bytes:
        """The message for one scheduled model, as CDR bytes.

        Parameters
        ----------
        sched : ScheduledModel
            From the grid given at construction.
        modes : sequence of ModeSummary
            Its mode summary (same names and order as at construction).
        status : int
            ``StateSpaceModel.STATUS_*``.
        stamp_ns : int
            ``header.stamp`` in nanoseconds (ROS time).
        input_flags : int
            ``StateSpaceModel.INPUT_*`` bits.
        input_age : float
            ``input_age`` (s).

        Raises
        ------
        ValueError
            On a non-finite value (nothing is returned for it), a model of other sizes, or a mode
            list that differs from the construction's.
        """
        m = sched.model
        partials = [sched.partials[n] for n in self.names]
        for key, value, slopes, dmach in self._fields:
            x = getattr(m, key)
            shape = value.shape
            if x.shape != shape:
                raise ValueError(f"field {key} has shape {x.shape}, this serializer was built for {shape}")
            value[...] = x
            for a, p in enumerate(partials):
                slope = p[key]
                if slope.shape != shape:
                    raise ValueError(f"slope of field {key} has shape {slope.shape}, this serializer was built for "
                                     f"{shape}")
                slopes[a] = slope
            if dmach is not None:
                dmach[...] = partials[0][key]
        if len(modes) != len(self._modes):
            raise ValueError(f"{len(modes)} modes given, this serializer was built for {len(self._modes)}")
        buf = self.buf
        for (off_wn, off_unstable), mode, mode_key in zip(self._modes, modes, self.mode_keys, strict=True):
            if mode.name != mode_key[0]:
                raise ValueError(f"mode {mode.name!r} where this serializer has {mode_key[0]!r}")
            wn, zeta = mode.natural_frequency, mode.damping_ratio
            if not (math.isfinite(wn) and math.isfinite(zeta)):
                raise ValueError(f"non-finite frequency or damping of mode {mode.name}: refusing to build a message")
            self._pack_mode(buf, off_wn, wn, zeta)
            self._pack_b(buf, off_unstable, 1 if mode.unstable else 0)
        point, requested, weights = sched.point, sched.requested_point, sched.weights
        if not (all_finite(self._all) and all(math.isfinite(v) for v in (*point, *requested, *weights))
                and math.isfinite(input_age)):
            raise ValueError("non-finite entry in the model or its slopes: refusing to build a message")
        sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
        self._pack_stamp(buf, self._stamp, sec, nsec)
        self._pack_d(buf, self._mach, point[self.mach_axis] if self.mach_axis >= 0 else 0.0)
        self._point_view[:] = point
        self._requested_view[:] = requested
        self._weights_view[:] = weights
        self._lowers_view[:] = [lo for lo, _ in sched.cells]
        self._uppers_view[:] = [hi for _, hi in sched.cells]
        one = len(self.names) == 1
        self._pack_i(buf, self._lower, int(sched.lower) if one else 0)
        self._pack_i(buf, self._upper, int(sched.upper) if one else 0)
        self._pack_d(buf, self._weight, float(sched.weight) if one else 0.0)
        self._pack_b(buf, self._status, int(status))
        self._pack_b(buf, self._flags, int(input_flags))
        self._pack_d(buf, self._age, float(input_age))
        return bytes(buf)
