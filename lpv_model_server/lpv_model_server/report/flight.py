"""Report of a recorded flight: what the model server published while a flight profile was replayed.

``write_flight_report(bag, out_dir)`` reads a rosbag2 bag recorded from the node (its scheduling
inputs: one ``std_msgs/Float64`` topic per axis, named after the axis as the node subscribes them
(``/mach``, ``/altitude``), and the stamped ``lpv_msgs/SchedulingInput``; ``lpv/model``,
``lpv/wing_tip_response``, ``/diagnostics``; whichever are present) with the ``rosbags`` library
and writes PNG figures, ``flight_summary.json`` and ``index.html``:

* one figure per scheduling axis (``flight_mach.png``, ``flight_altitude.png``, ...): the raw
  input over time (invalid samples marked at the bottom) and that axis' value of each published
  model, coloured by its status (OK, CLAMPED, HELD);
* damping ratio of every served mode (labelled with the name the node published: ``"torsion 1"``,
  or ``"mode k (w rad/s)"`` for a set without names) and the least one over time, with the unstable
  spans shaded; the summary names the modes unstable at the first unstable model and its point;
* wing-tip responses: the peak tip bending and torsion of each published response over time, and
  a few responses overlaid;
* diagnostics: the level of every diagnostic over time, events marked.

Times are the bag's log times (receive times), in seconds from the first message.
"""

from __future__ import annotations

import html
import json
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from numpy.typing import NDArray

from ..errors import LpvError
from ..serving import parameter_unit
from ._common import FloatArray, new_figure, save_figure

__all__ = ["FlightRecord", "fig_damping", "fig_parameter", "read_flight", "write_flight_report"]

_STATUS = ("OK", "CLAMPED", "HELD")
_LEVEL = ("OK", "WARN", "ERROR", "STALE")


@dataclass
class FlightRecord:
    """The node's inputs and outputs in a bag, as lists over time (s from the first message).

    ``input_t`` / ``input_values``: per scheduling axis (the name of its Float64 topic's last
    component, or a name of the stamped input), the time and value of every sample.
    ``model_parameters``: per axis, its value in each published model (``model_t``).
    """

    start_ns: int = 0
    input_t: dict[str, list[float]] = field(default_factory=dict)
    input_values: dict[str, list[float]] = field(default_factory=dict)
    model_t: list[float] = field(default_factory=list)
    model_parameters: dict[str, list[float]] = field(default_factory=dict)
    model_status: list[int] = field(default_factory=list)
    mode_names: list[str] = field(default_factory=list)
    mode_damping: list[list[float]] = field(default_factory=list)
    mode_frequency: list[list[float]] = field(default_factory=list)
    resp_t: list[float] = field(default_factory=list)
    resp_point: list[dict[str, float]] = field(default_factory=list)
    resp_excitation: str = ""
    resp_time: FloatArray = field(default_factory=lambda: np.zeros(0))
    tip_bending: list[FloatArray] = field(default_factory=list)
    tip_torsion: list[FloatArray] = field(default_factory=list)
    tip_station: str = ""
    diag_t: list[float] = field(default_factory=list)
    diag_level: list[int] = field(default_factory=list)
    diag_message: list[str] = field(default_factory=list)
    diag_event: list[bool] = field(default_factory=list)

    @property
    def axes(self) -> list[str]:
        """The scheduling axes: those of the published models, then any other axis with inputs."""
        return [*self.model_parameters, *(a for a in self.input_t if a not in self.model_parameters)]

    def add_input(self, axis: str, t: float, value: float) -> None:
        self.input_t.setdefault(axis, []).append(t)
        self.input_values.setdefault(axis, []).append(value)


def _level(raw: Any) -> int:
    if isinstance(raw, bytes | bytearray):
        return int(raw[0]) if raw else 0
    return int(raw)


def read_flight(bag: str | Path) -> FlightRecord:
    """Read the node's outputs from ``bag`` (see the module docstring for the topics)."""
    from ..ros.bagio import read_messages

    rec = FlightRecord()
    first: int | None = None
    for item in read_messages(bag):
        if first is None:
            first = rec.start_ns = item.timestamp_ns
        t = (item.timestamp_ns - first) * 1e-9
        if item.msgtype == "std_msgs/msg/Float64":
            rec.add_input(item.topic.rsplit("/", 1)[-1], t, float(item.decode().data))
        elif item.msgtype == "lpv_msgs/msg/SchedulingInput":
            msg = item.decode()
            for name, value in zip(msg.names, msg.values, strict=False):
                rec.add_input(str(name), t, float(value))
        elif item.msgtype == "lpv_msgs/msg/StateSpaceModel":
            msg = item.decode()
            rec.model_t.append(t)
            point = _point(msg)
            if not rec.model_parameters:
                rec.model_parameters = {axis: [] for axis in point}
            if list(point) != list(rec.model_parameters):
                raise LpvError(f"{bag}: the models of lpv/model change axes at t = {t:.3f} s")
            for axis, value in point.items():
                rec.model_parameters[axis].append(value)
            rec.model_status.append(int(msg.status))
            names = [m.name for m in msg.modes]
            if not rec.mode_names:
                rec.mode_names = names
            if names == rec.mode_names:
                rec.mode_damping.append([float(m.damping_ratio) for m in msg.modes])
                rec.mode_frequency.append([float(m.natural_frequency) for m in msg.modes])
            else:
                raise LpvError(f"{bag}: the modes of lpv/model change names at t = {t:.3f} s")
        elif item.msgtype == "lpv_msgs/msg/WingTipResponse":
            msg = item.decode()
            n_st, n_s = len(msg.station_names), len(msg.time)
            if n_st == 0 or n_s == 0:
                continue
            tip = n_st - 1  # stations run root to tip
            rec.resp_t.append(t)
            rec.resp_point.append(_point(msg))
            rec.resp_excitation = str(msg.excitation)
            rec.resp_time = np.asarray(msg.time, dtype=float)
            rec.tip_station = str(msg.station_names[tip])
            rec.tip_bending.append(np.asarray(msg.bending, dtype=float).reshape(n_st, n_s)[tip])
            rec.tip_torsion.append(np.asarray(msg.torsion, dtype=float).reshape(n_st, n_s)[tip])
        elif item.msgtype == "diagnostic_msgs/msg/DiagnosticArray":
            for st in item.decode().status:
                keys = {kv.key: kv.value for kv in st.values}
                rec.diag_t.append(t)
                rec.diag_level.append(_level(st.level))
                rec.diag_message.append(str(st.message))
                rec.diag_event.append(keys.get("trigger") == "event")
    if first is None:
        raise LpvError(f"{bag}: the bag has no messages")
    return rec


def _point(msg: Any) -> dict[str, float]:
    """The scheduling point of a model or response message (``mach`` alone in a message without names)."""
    names = [str(n) for n in msg.parameter_names]
    if not names:
        return {"mach": float(msg.mach)}
    return {n: float(v) for n, v in zip(names, msg.parameters, strict=True)}


def _axis_label(axis: str) -> str:
    """``Mach``, ``altitude (m)``: an axis with its unit (none for a dimensionless or unknown one)."""
    if axis == "mach":
        return "Mach"
    unit = parameter_unit(axis)
    return axis if unit in ("", "1") else f"{axis} ({unit})"


def _valid(axis: str, values: FloatArray) -> NDArray[np.bool_]:
    """The samples the node takes as valid (finite; Mach also >= 0)."""
    ok = np.isfinite(values)
    return ok & (values >= 0) if axis == "mach" else ok


def _spans(t: Sequence[float], flag: Sequence[bool]) -> list[tuple[float, float]]:
    out: list[tuple[float, float]] = []
    start: float | None = None
    for ti, f in zip(t, flag, strict=True):
        if f and start is None:
            start = ti
        elif not f and start is not None:
            out.append((start, ti))
            start = None
    if start is not None:
        out.append((start, t[-1]))
    return out


def fig_parameter(rec: FlightRecord, axis: str) -> Figure:
    """One scheduling axis over time: its raw input and its value in each published model, by status."""
    fig = new_figure(10, 4.5)
    ax = fig.add_subplot()
    label = _axis_label(axis)
    mt, mv = np.asarray(rec.input_t.get(axis, [])), np.asarray(rec.input_values.get(axis, []), dtype=float)
    if mt.size:
        ok = _valid(axis, mv)
        ax.plot(mt[ok], mv[ok], ".", ms=1.5, color="0.6", label="input")
        if (~ok).any():
            lo = np.nanmin(mv[ok]) if ok.any() else 0.0
            rule = "NaN/inf/<0" if axis == "mach" else "NaN/inf"
            ax.plot(mt[~ok], np.full((~ok).sum(), lo), "x", color="crimson", ms=5, label=f"invalid input ({rule})")
    colours = ("tab:blue", "tab:orange", "tab:red")
    st = np.asarray(rec.model_status)
    values = np.asarray(rec.model_parameters.get(axis, []), dtype=float)
    for k, name in enumerate(_STATUS):
        sel = st == k
        if values.size and sel.any():
            ax.plot(np.asarray(rec.model_t)[sel], values[sel], "o", ms=2.5, color=colours[k],
                    label=f"published model, {name} ({int(sel.sum())})")
    ax.set_xlabel("time (s)")
    ax.set_ylabel(label)
    ax.set_title(f"{axis if axis != 'mach' else 'Mach'} input and its value in each published model")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    return fig


def fig_damping(rec: FlightRecord) -> Figure:
    """The damping ratio of every served mode over time, one line per mode labelled with its published name."""
    fig = new_figure(10, 5)
    ax = fig.add_subplot()
    t = np.asarray(rec.model_t)
    z = np.asarray(rec.mode_damping, dtype=float).reshape(len(rec.mode_damping), len(rec.mode_names))
    for j, name in enumerate(rec.mode_names):
        ax.plot(t, z[:, j], lw=0.8, label=name)
    if z.size:
        least = z.min(axis=1)
        ax.plot(t, least, "k", lw=2, label="least damping ratio")
        for a, b in _spans(list(t), list(least < 0)):
            ax.axvspan(a, b, color="crimson", alpha=0.12)
    ax.axhline(0, color="crimson", lw=0.8)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("damping ratio")
    ax.set_title("Damping ratio of the served modes (shaded: an unstable mode)")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=7, ncol=2)
    return fig


def _fig_tip(rec: FlightRecord, path: Path) -> Path:
    fig = new_figure(11, 7.5)
    ax1, ax2 = fig.add_subplot(2, 2, 1), fig.add_subplot(2, 2, 2)
    ax3, ax4 = fig.add_subplot(2, 2, 3), fig.add_subplot(2, 2, 4)
    t = np.asarray(rec.resp_t)
    if rec.tip_bending:
        ax1.plot(t, [np.max(np.abs(b)) for b in rec.tip_bending], "o-", ms=2.5)
        ax2.plot(t, [np.max(np.abs(x)) for x in rec.tip_torsion], "o-", ms=2.5, color="tab:green")
        picks = sorted(set(np.linspace(0, len(rec.tip_bending) - 1, min(5, len(rec.tip_bending))).round().astype(int)))
        for k in picks:
            where = ", ".join(f"{'Mach' if a == 'mach' else a} {v:.4g}" for a, v in rec.resp_point[k].items())
            label = f"t = {t[k]:.1f} s, {where}"
            ax3.plot(rec.resp_time, rec.tip_bending[k], label=label)
            ax4.plot(rec.resp_time, rec.tip_torsion[k], label=label)
        ax3.legend(fontsize=7)
    ax1.set(xlabel="time (s)", ylabel="peak |bending| (m)", title=f"peak tip bending ({rec.tip_station})")
    ax2.set(xlabel="time (s)", ylabel="peak |torsion| (rad)", title=f"peak tip torsion ({rec.tip_station})")
    ax3.set(xlabel="response time (s)", ylabel="bending (m)", title=f"tip bending, {rec.resp_excitation} response")
    ax4.set(xlabel="response time (s)", ylabel="torsion (rad)", title=f"tip torsion, {rec.resp_excitation} response")
    for ax in (ax1, ax2, ax3, ax4):
        ax.grid(alpha=0.3)
    return save_figure(fig, path)


def _fig_diagnostics(rec: FlightRecord, path: Path) -> Path:
    fig = new_figure(10, 3.5)
    ax = fig.add_subplot()
    t, lv, ev = np.asarray(rec.diag_t), np.asarray(rec.diag_level), np.asarray(rec.diag_event, dtype=bool)
    if t.size:
        ax.step(t, lv, where="post", color="0.5", lw=0.8)
        ax.plot(t[ev], lv[ev], "D", ms=4, color="tab:purple", label="event diagnostic")
        ax.plot(t[~ev], lv[~ev], ".", ms=4, color="0.3", label="periodic diagnostic")
        ax.legend(fontsize=8)
    ax.set_yticks(range(4), _LEVEL)
    ax.set_xlabel("time (s)")
    ax.set_title("/diagnostics level")
    ax.grid(alpha=0.3)
    return save_figure(fig, path)


def _summary(rec: FlightRecord, bag: Path) -> dict[str, Any]:
    z = np.asarray(rec.mode_damping, dtype=float).reshape(len(rec.mode_damping), len(rec.mode_names))
    least = z.min(axis=1) if z.size else np.zeros(0)
    onset = next((i for i in range(least.size) if least[i] < 0), None)
    invalid = {a: int((~_valid(a, np.asarray(v, dtype=float))).sum()) for a, v in rec.input_values.items()}
    events = [{"t": round(rec.diag_t[k], 3), "level": _LEVEL[min(rec.diag_level[k], 3)],
               "message": rec.diag_message[k]} for k in range(len(rec.diag_t)) if rec.diag_event[k]]
    onset_point = None if onset is None else {a: v[onset] for a, v in rec.model_parameters.items()}
    return {
        "bag": str(bag),
        "duration_s": max([0.0, *(t for ts in rec.input_t.values() for t in ts), *rec.model_t, *rec.resp_t,
                           *rec.diag_t]),
        "axes": rec.axes,
        "inputs": sum(len(v) for v in rec.input_values.values()),
        "inputs_by_axis": {a: len(v) for a, v in rec.input_values.items()},
        "invalid_inputs": sum(invalid.values()),
        "invalid_inputs_by_axis": invalid,
        "models": len(rec.model_t),
        "models_by_status": {name: rec.model_status.count(k) for k, name in enumerate(_STATUS)},
        "responses": len(rec.resp_t),
        "diagnostics": len(rec.diag_t),
        "least_damping_ratio": float(least.min()) if least.size else None,
        "first_unstable": None if onset is None or onset_point is None else {
            "t": rec.model_t[onset], **({"mach": onset_point["mach"]} if "mach" in onset_point else {}),
            "parameters": onset_point, "modes": [n for n, zj in zip(rec.mode_names, z[onset], strict=True) if zj < 0]},
        "events": events,
    }


def write_flight_report(bag: str | Path, out_dir: str | Path) -> list[Path]:
    """Write the figures, ``flight_summary.json`` and ``index.html`` of a recorded flight; return the files."""
    bag = Path(bag)
    rec = read_flight(bag)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    figs = [save_figure(fig_parameter(rec, axis), out / f"flight_{re.sub(r'[^A-Za-z0-9_]+', '_', axis)}.png")
            for axis in rec.axes]
    figs += [save_figure(fig_damping(rec), out / "flight_damping.png"), _fig_tip(rec, out / "flight_tip_response.png"),
             _fig_diagnostics(rec, out / "flight_diagnostics.png")]
    summary = _summary(rec, bag)
    js = out / "flight_summary.json"
    js.write_text(json.dumps(summary, indent=2, allow_nan=False) + "\n", encoding="utf-8")
    rows = "".join(f"<tr><th>{html.escape(k)}</th><td>{html.escape(str(v))}</td></tr>"
                   for k, v in summary.items() if k != "events")
    ev = "".join(f"<tr><td>{e['t']:.3f}</td><td>{e['level']}</td><td>{html.escape(e['message'])}</td></tr>"
                 for e in summary["events"])
    imgs = "".join(f'<figure><img src="{p.name}" style="max-width:100%"><figcaption>{p.stem}</figcaption></figure>'
                   for p in figs)
    page = (f"<!doctype html><html><head><meta charset='utf-8'><title>Flight report: {html.escape(bag.name)}</title>"
            "</head><body><h1>Flight report</h1>"
            f"<p>Recorded outputs of the model server in <code>{html.escape(str(bag))}</code>.</p>"
            f"<table>{rows}</table>{imgs}<h2>Event diagnostics</h2>"
            f"<table><tr><th>t (s)</th><th>level</th><th>message</th></tr>{ev}</table></body></html>\n")
    index = out / "index.html"
    index.write_text(page, encoding="utf-8")
    return [*figs, js, index]
