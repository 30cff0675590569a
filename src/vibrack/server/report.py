"""The day's report of a pour block, as a quality engineer files it (DOMAIN.md):
plan map (outline, coverage raster, every insertion by status, missed zones outlined),
KPIs, alarm log, data quality (RTK-fixed share, telemetry gaps, angle confidence) and
sign-off fields.  HTML (self-contained: the map is an embedded PNG), PDF (two pages)
or the map alone as PNG.

The report rebuilds the block's coverage from the stored insertions up to the end of
the report's day (UTC), so a report of an earlier day shows the block as it was then.
"""

from __future__ import annotations

import base64
import datetime as dt
import html
import io

import numpy as np

from vibrack.server.block_state import as_insertion, row_status
from vibrack.server.coverage import MISSED, CoverageGrid

#: a telemetry gap longer than this (s) is reported (terminals send one per second)
GAP_S = 5.0
STATUS_RGB = {-1: "#ffffff", 0: "#d9d9d9", 1: "#f4a259", 2: "#5bb974", 3: "#8e44ad"}
MARKERS = {"ok": ("o", "#1b5e20"), "short": ("^", "#c0392b"), "long": ("v", "#c0392b")}
MARKERS["shallow"] = ("s", "#c0392b")


def site_zone(tz: str | None):
    """The site's time zone (an IANA name, e.g. ``Asia/Shanghai``; None: UTC).

    Raises:
        ValueError: an unknown zone, named."""
    if tz is None or tz.upper() == "UTC":
        return dt.UTC
    from zoneinfo import ZoneInfo, ZoneInfoNotFoundError

    try:
        return ZoneInfo(tz)
    except (ZoneInfoNotFoundError, ValueError):
        raise ValueError(f"time zone {tz!r}: give an IANA name such as Asia/Shanghai") from None


def day_window(day: str | None, tz: str | None = None) -> tuple[float, float, str]:
    """(start s, end s, label) of the day 'YYYY-MM-DD' in the site's time zone ``tz``
    (midnight to midnight, 23 or 25 h on a daylight-saving change); None = all so far."""
    if day is None:
        return 0.0, float("inf"), "all records to date"
    try:
        d = dt.date.fromisoformat(day)
    except ValueError:
        raise ValueError(f"day {day!r}: give it as YYYY-MM-DD") from None
    zone = site_zone(tz)
    start = dt.datetime(d.year, d.month, d.day, tzinfo=zone).timestamp()
    nxt = d + dt.timedelta(days=1)
    end = dt.datetime(nxt.year, nxt.month, nxt.day, tzinfo=zone).timestamp()
    return start, end, d.isoformat()


def build_report(store, block_id: str, day: str | None = None, tz: str | None = None) -> dict:
    """Everything the report shows, as plain data (also the JSON of the API); ``day`` and
    every time shown are in the site's time zone ``tz`` (None: UTC)."""
    site_zone(tz)  # an unknown zone is an error even for a report of all days
    t0, t1, label = day_window(day, tz)
    block = next((b for b in store.blocks() if b["id"] == block_id), None)
    if block is None:
        raise KeyError(f"no block {block_id!r}")
    grid = CoverageGrid(block["outline_xy_m"], cell_m=block["cell_m"])
    rows = [r for r in store.insertions(block_id) if r["end_s"] < t1]
    today = []
    for r in rows:
        if not r.get("flag"):  # stored flagged (outside the block): in no KPI
            grid.add(as_insertion(r))
        if r["end_s"] >= t0:
            today.append({**r, "status": row_status(r, grid.rules)})
    alarms = [a for a in store.alarms(block_id) if t0 <= a["t_s"] < t1]
    machines = sorted({r["machine"] for r in today})
    return {
        "block": block,
        "day": label,
        "tz": tz or "UTC",
        "grid": grid,
        "kpis": grid.kpis(),
        "insertions": today,
        "off_map": off_map(grid, today),
        "alarms": alarms,
        "quality": data_quality(store, machines, today, t0, t1),
    }


def map_extent(grid: CoverageGrid) -> tuple[float, float, float, float]:
    """(x0, x1, y0, y1) m of the block's grid: every plan map shows exactly this."""
    g = grid
    return (g.x0, g.x0 + g.shape[1] * g.cell_m, g.y0, g.y0 + g.shape[0] * g.cell_m)


def off_map(grid: CoverageGrid, insertions: list[dict]) -> list[dict]:
    """The insertions the plan map cannot show (listed instead): stored flagged, or with
    their rods' centre outside the map's extent."""
    x0, x1, y0, y1 = map_extent(grid)
    out = []
    for r in insertions:
        x, y = np.mean(r["rods_xy_m"], axis=0)
        if r.get("flag") or not (x0 <= x <= x1 and y0 <= y <= y1):
            out.append({**r, "centre_xy_m": [float(x), float(y)]})
    return out


def data_quality(store, machines: list[str], today: list[dict], t0: float, t1: float) -> dict:
    """RTK-fixed share and gaps of the machines' telemetry; angle confidence."""
    per_machine = {}
    for m in machines:
        tel = store.telemetry(m, t0, t1)
        t = np.array([x["t_s"] for x in tel])
        fixed = np.array([x["body"]["gnss_fix"] == 4 for x in tel])
        gaps = np.diff(np.sort(t)) if len(t) > 1 else np.zeros(0)
        per_machine[m] = {
            "telemetry": len(tel),
            "rtk_fixed_pct": float(100 * fixed.mean()) if len(tel) else None,
            "gaps": int((gaps > GAP_S).sum()),
            "longest_gap_s": float(gaps.max()) if len(gaps) else None,
        }
    q = [r["angle_quality"] for r in today if r.get("angle_quality") is not None]
    return {
        "machines": per_machine,
        "insertions_with_angle_pct": (
            float(100 * np.mean([r.get("rack_angle_deg") is not None for r in today]))
            if today
            else None
        ),
        "angle_std_deg_median": float(np.median(q)) if q else None,
        "angle_std_deg_p95": float(np.percentile(q, 95)) if q else None,
    }


def plan_map_png(report: dict, dpi: int = 110) -> bytes:
    """The plan map as PNG bytes (matplotlib, headless)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    g: CoverageGrid = report["grid"]
    status = g.status_raster()
    extent = map_extent(g)
    w, h = extent[1] - extent[0], extent[3] - extent[2]
    fig, ax = plt.subplots(figsize=(10, max(3.0, min(10.0, 10 * h / max(w, 1e-6)) + 1.2)))
    cmap = ListedColormap([STATUS_RGB[k] for k in (-1, 0, 1, 2, 3)])
    ax.imshow(status, origin="lower", extent=extent, cmap=cmap, vmin=-1.5, vmax=3.5)
    missed = ((status == MISSED) & g.inside).astype(float)
    if missed.any() and missed.sum() < missed.size:
        ax.contour(
            missed, levels=[0.5], origin="lower", extent=extent, colors="#c0392b", linewidths=0.8
        )
    outline = np.vstack([g.outline_xy_m, g.outline_xy_m[:1]])
    ax.plot(outline[:, 0], outline[:, 1], color="#23303d", lw=1.5)
    for status_name, (marker, colour) in MARKERS.items():
        pts = [
            np.mean(r["rods_xy_m"], axis=0)
            for r in report["insertions"]
            if r["status"] == status_name
        ]
        if pts:
            p = np.array(pts)
            ax.scatter(
                p[:, 0], p[:, 1], marker=marker, s=14, c=colour, label=f"insertion {status_name}"
            )
    k = report["kpis"]
    ax.set_title(
        f"{report['block']['name']} ({report['block']['id']}), {report['day']}: "
        f"{k['covered_pct']:.1f} % covered, {k['missed_m2']:.1f} m² missed"
    )
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_xlim(extent[0], extent[1])  # the block, whatever a stray insertion says
    ax.set_ylim(extent[2], extent[3])
    ax.set_aspect("equal")
    if report["insertions"]:
        ax.legend(loc="upper right", fontsize=7)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


def _fmt(v, spec="{:.1f}") -> str:
    return "–" if v is None else spec.format(v)


def kpi_rows(k: dict) -> list[tuple[str, str]]:
    return [
        ("area covered", _fmt(k["covered_pct"], "{:.1f} %")),
        ("missed area", _fmt(k["missed_m2"], "{:.2f} m²")),
        ("under-vibrated area", _fmt(k["under_m2"], "{:.2f} m²")),
        ("over-vibrated cells", str(k["over_cells"])),
        ("insertions", str(k["insertions"])),
        ("dwell in window", _fmt(k["dwell_in_window_pct"], "{:.0f} %")),
        ("deep enough", _fmt(k["deep_enough_pct"], "{:.0f} %")),
        ("spacing ≤ 1.5 R", _fmt(k["spacing_ok_pct"], "{:.0f} %")),
    ]


def _local(t_s: float, tz: str | None) -> str:
    return dt.datetime.fromtimestamp(t_s, site_zone(tz)).strftime("%Y-%m-%d %H:%M:%S")


def report_html(report: dict) -> str:
    """A self-contained HTML page."""
    e = html.escape
    png = base64.b64encode(plan_map_png(report)).decode()
    b, q = report["block"], report["quality"]
    kpis = "".join(f"<tr><th>{e(a)}</th><td>{e(v)}</td></tr>" for a, v in kpi_rows(report["kpis"]))
    alarms = (
        "".join(
            f"<tr><td>{_local(a['t_s'], report.get('tz'))}</td><td>{e(a['machine'])}</td><td>{e(a['kind'])}</td>"
            f"<td>{e(a['message'])}</td><td>{e(a['ack_by'] or 'open')}</td></tr>"
            for a in report["alarms"]
        )
        or "<tr><td colspan=5>no alarms</td></tr>"
    )
    off = "".join(
        f"<tr><td>{_local(r['end_s'], report.get('tz'))}</td><td>{e(r['machine'])}</td>"
        f"<td>{r['centre_xy_m'][0]:.1f}, {r['centre_xy_m'][1]:.1f}</td><td>{e(r['status'])}</td>"
        f"<td>{e(r.get('flag') or 'outside the map')}</td></tr>"
        for r in report["off_map"]
    )
    off_html = (
        "<h2>Insertions off the map</h2><p>Not drawn on the plan map; flagged ones are in no "
        "KPI.</p><table><tr><th>end</th><th>machine</th><th>centre x, y (m)</th>"
        f"<th>status</th><th>why</th></tr>{off}</table>"
        if off
        else ""
    )
    mq = (
        "".join(
            f"<tr><td>{e(m)}</td><td>{v['telemetry']}</td><td>{_fmt(v['rtk_fixed_pct'], '{:.1f} %')}</td>"
            f"<td>{v['gaps']}</td><td>{_fmt(v['longest_gap_s'], '{:.0f} s')}</td></tr>"
            for m, v in q["machines"].items()
        )
        or "<tr><td colspan=5>no machine worked the block</td></tr>"
    )
    return f"""<!doctype html><html lang="en"><head><meta charset="utf-8">
<title>Vibration report {e(b["id"])} {e(report["day"])}</title>
<style>body{{font:14px system-ui,sans-serif;margin:2rem;max-width:60rem}}table{{border-collapse:collapse;margin:.5rem 0 1.5rem}}
th,td{{border:1px solid #ccc;padding:.2rem .5rem;text-align:left}}img{{max-width:100%}}.sign td{{height:2.2rem;min-width:14rem}}</style>
</head><body>
<h1>Vibration-quality report: {e(b["name"])} ({e(b["id"])}, layer {b["layer"]})</h1>
<p>Day: {e(report["day"])} ({e(report.get("tz") or "UTC")}) · insertions that day: {len(report["insertions"])} · made by vibrack</p>
<h2>Plan map</h2><img alt="plan map" src="data:image/png;base64,{png}">
{off_html}<h2>KPIs (block state at the end of the day)</h2><table>{kpis}</table>
<h2>Alarm log</h2><table><tr><th>time ({e(report.get("tz") or "UTC")})</th><th>machine</th><th>kind</th><th>message</th><th>acknowledged</th></tr>{alarms}</table>
<h2>Data quality</h2><table><tr><th>machine</th><th>telemetry</th><th>RTK fixed</th><th>gaps &gt; {GAP_S:.0f} s</th><th>longest gap</th></tr>{mq}</table>
<p>Insertions with a rack angle: {_fmt(q["insertions_with_angle_pct"], "{:.0f} %")} ·
angle standard deviation median {_fmt(q["angle_std_deg_median"], "{:.2f}°")}, 95th percentile {_fmt(q["angle_std_deg_p95"], "{:.2f}°")}</p>
<h2>Sign-off</h2><table class="sign"><tr><th>quality engineer</th><td></td><th>date</th><td></td></tr>
<tr><th>site supervisor</th><td></td><th>signature</th><td></td></tr></table>
</body></html>"""


def report_pdf(report: dict) -> bytes:
    """Two A4 pages: plan map + KPIs; alarm log + data quality + sign-off."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.image as mpimg
    import matplotlib.pyplot as plt
    from matplotlib.backends.backend_pdf import PdfPages

    buf = io.BytesIO()
    with PdfPages(buf) as pdf:
        fig = plt.figure(figsize=(8.27, 11.69))
        fig.suptitle(f"Vibration-quality report {report['block']['id']}, {report['day']}")
        ax = fig.add_axes((0.05, 0.42, 0.9, 0.5))
        ax.imshow(mpimg.imread(io.BytesIO(plan_map_png(report, dpi=150)), format="png"))
        ax.axis("off")
        t = fig.add_axes((0.15, 0.05, 0.7, 0.32))
        t.axis("off")
        t.table(cellText=kpi_rows(report["kpis"]), colLabels=["KPI", "value"], loc="upper center")
        pdf.savefig(fig)
        plt.close(fig)
        fig = plt.figure(figsize=(8.27, 11.69))
        ax = fig.add_axes((0.05, 0.05, 0.9, 0.9))
        ax.axis("off")
        lines = [f"Alarm log ({report.get('tz') or 'UTC'})"] + [
            f"{_local(a['t_s'], report.get('tz'))}  {a['machine']}  {a['kind']}: {a['message']}  [{a['ack_by'] or 'open'}]"
            for a in report["alarms"][:60]
        ]
        if len(report["alarms"]) > 60:
            lines.append(f"... and {len(report['alarms']) - 60} more (see the HTML report)")
        lines += ["", "Data quality"]
        for m, v in report["quality"]["machines"].items():
            lines.append(
                f"{m}: {v['telemetry']} telemetry, RTK fixed {_fmt(v['rtk_fixed_pct'], '{:.1f} %')}, "
                f"{v['gaps']} gaps > {GAP_S:.0f} s"
            )
        lines += [
            "",
            "Quality engineer: ____________________   date: ____________",
            "Site supervisor:  ____________________   signature: _______",
        ]
        ax.text(0, 1, "\n".join(lines), va="top", family="monospace", fontsize=7)
        pdf.savefig(fig)
        plt.close(fig)
    return buf.getvalue()
