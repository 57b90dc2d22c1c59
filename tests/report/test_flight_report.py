"""The flight report of the committed node-output bag (bags/node_accel_climb): figures and summary."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path
from typing import Any

import numpy as np

from lpv_model_server.report.flight import fig_parameter, read_flight, write_flight_report
from lpv_model_server.ros.bagio import bag_info, read_messages

ROOT = Path(__file__).resolve().parents[2]
BAG = ROOT / "bags" / "node_accel_climb"


def test_summary_counts_and_flutter_onset_agree_with_the_bag(tmp_path: Path) -> None:
    files = write_flight_report(BAG, tmp_path / "report")
    names = sorted(p.name for p in files)
    assert names == ["flight_damping.png", "flight_diagnostics.png", "flight_mach.png", "flight_summary.json",
                     "flight_tip_response.png", "index.html"]
    for p in files:
        if p.suffix == ".png":
            assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 10_000
    summary = json.loads((tmp_path / "report" / "flight_summary.json").read_text())
    info = bag_info(BAG)
    counts = {t.name: t.count for t in info.topics}
    assert summary["inputs"] == counts["/mach"] and summary["models"] == counts["/lpv/model"]
    assert summary["responses"] == counts["/lpv/wing_tip_response"]
    # Independently: the first model whose least damping ratio is negative, and the minimum.
    first, least = None, np.inf
    for m in read_messages(BAG, ["/lpv/model"]):
        msg = m.decode()
        z = min(md.damping_ratio for md in msg.modes)
        least = min(least, z)
        if first is None and z < 0:
            first = float(msg.mach)
    assert summary["least_damping_ratio"] == least < 0
    # accel_climb crosses the flutter onset of the gtm-like set (Mach 0.77 .. 0.78; the reduced grid
    # moves it by a little).
    assert first is not None and summary["first_unstable"]["mach"] == first and 0.76 < first < 0.79
    page = (tmp_path / "report" / "index.html").read_text()
    assert all(f'src="{p.name}"' in page for p in files if p.suffix == ".png")


def test_cli_report_and_its_errors(tmp_path: Path) -> None:
    exe = ROOT / ".venv" / "bin" / "lpv-bag"
    ok = subprocess.run([str(exe), "report", str(BAG), "-o", str(tmp_path / "r"), "--quiet"],
                        capture_output=True, text=True)
    assert ok.returncode == 0 and (tmp_path / "r" / "index.html").is_file()
    bad = subprocess.run([str(exe), "report", str(tmp_path / "nope"), "-o", str(tmp_path / "r2")],
                         capture_output=True, text=True)
    lines = [ln for ln in bad.stderr.splitlines() if ln.strip()]
    assert bad.returncode == 1 and len(lines) == 1 and lines[0].startswith("ERROR: ") and "nope" in lines[0]
    assert not (tmp_path / "r2").exists()


ENVELOPE = ROOT / "bags" / "node_envelope_climb"


def _line(ax: Any, label: str) -> np.ndarray:
    (line,) = [ln for ln in ax.get_lines() if ln.get_label() == label]
    return np.asarray(line.get_ydata(), dtype=float)


def test_every_scheduling_axis_of_an_envelope_flight_is_plotted(tmp_path: Path) -> None:
    """The replay of the envelope flight (bags/node_envelope_climb: Mach and altitude inputs, the node's
    outputs): one figure per axis, each axis' input and model values those of the bag, read here
    straight from its messages."""
    files = write_flight_report(ENVELOPE, tmp_path / "report")
    names = {p.name for p in files}
    assert {"flight_mach.png", "flight_altitude.png"} <= names
    for name in ("flight_mach.png", "flight_altitude.png"):
        data = (tmp_path / "report" / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    counts = {t.name: t.count for t in bag_info(ENVELOPE).topics}
    summary = json.loads((tmp_path / "report" / "flight_summary.json").read_text())
    assert summary["axes"] == ["mach", "altitude"]
    assert summary["inputs_by_axis"] == {"mach": counts["/mach"], "altitude": counts["/altitude"]}
    assert set(summary["first_unstable"]["parameters"]) == {"mach", "altitude"}
    page = (tmp_path / "report" / "index.html").read_text()
    assert 'src="flight_altitude.png"' in page and 'src="flight_mach.png"' in page
    rec = read_flight(ENVELOPE)
    models = [m.decode() for m in read_messages(ENVELOPE, ["/lpv/model"])]
    for axis, unit_label in (("mach", "Mach"), ("altitude", "altitude (m)")):
        ax = fig_parameter(rec, axis).axes[0]
        assert ax.get_ylabel() == unit_label
        raw = np.array([m.decode().data for m in read_messages(ENVELOPE, [f"/{axis}"])], dtype=float)
        np.testing.assert_array_equal(_line(ax, "input"), raw[np.isfinite(raw)])
        served = np.array([dict(zip(m.parameter_names, m.parameters, strict=True))[axis] for m in models])
        plotted = np.concatenate([np.asarray(ln.get_ydata(), dtype=float) for ln in ax.get_lines()
                                  if str(ln.get_label()).startswith("published model")])
        np.testing.assert_array_equal(np.sort(plotted), np.sort(served))
    # The flight climbs from 9 to 13 km while Mach stays below 1: no altitude sample among the Mach ones.
    assert _line(fig_parameter(rec, "altitude").axes[0], "input").min() >= 9000.0
    assert _line(fig_parameter(rec, "mach").axes[0], "input").max() < 1.0
