"""Reports: the stamp every report carries, claims files, and the claims table (index.html).

Each analysis notebook writes a claims file: a JSON list of rows
``{"id", "claim", "paper", "reproduced", "status", "report", "note"}`` where ``claim`` quotes the
paper, ``paper`` and ``reproduced`` are short values, and ``status`` is one of :data:`STATUSES`.
:func:`render_index` gathers them into one HTML table, adds the rows of analyses that have not
run yet as "not yet", and stamps the page with the profile, the commit and the date.
"""

from __future__ import annotations

import datetime as _dt
import html
import json
import subprocess
from pathlib import Path

from repro.io import atomic_path

__all__ = ["STATUSES", "stamp", "claim", "write_claims", "read_claims", "render_index", "status_within", "PENDING"]

STATUSES = ("reproduced", "differs", "not reproduced", "not yet", "assumption")

# Claims of analyses still to come; an analysis's own claims file replaces its rows.
PENDING = [
    {"id": "study-70", "claim": "We used a threshold of 70% ... We observed no significant performance gap, even "
     "with the random sensor placement.", "paper": "no significant gap at 70%", "report": "study.html"},
    {"id": "study-90-random", "claim": "In Figure 9 [90%] ... The random point placement became significantly "
     "less effective.", "paper": "random significantly worse at 90%", "report": "study.html"},
    {"id": "study-under-100", "claim": "Algorithm 1 and its neural network approximation had more consistent "
     "performance and reached the threshold with less than 100 sensors most of the time.",
     "paper": "< 100 sensors most of the time", "report": "study.html"},
    {"id": "study-alg2", "claim": "Algorithm 2 seemed as competitive as Algorithm 1!", "paper": "as competitive",
     "report": "study.html"},
    {"id": "surrogate-dplus", "claim": "the neural network trained on D_0 performs poorly compared to the one "
     "trained on D_+", "paper": "D_+ better than D_0", "report": "surrogate.html"},
    {"id": "surrogate-example", "claim": "Algorithm 1 using G_k^theta[D_+]. Left: 20 sensors placed, 57% order 3 "
     "coverage. Right: 47 sensors placed, 90% order 3 coverage.", "paper": "57% at 20; 90% at 47",
     "report": "surrogate.html"},
    {"id": "timing", "claim": "a brute force computation of G_k by optimized C++ code took (representatively) "
     "1.44 s ... the feedforward evaluation of the network took 0.08 s on a Nvidia V100 GPU.",
     "paper": "1.44 s; 0.08 s", "report": "surrogate.html"},
    {"id": "geometry", "claim": "Notice that the distribution of D_+ is significantly fuller than D_0.",
     "paper": "D_+ fuller than D_0", "report": "geometry.html"},
]


def _git(*args: str, cwd=None) -> str | None:
    try:
        r = subprocess.run(["git", *args], capture_output=True, text=True, cwd=cwd, timeout=10)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return r.stdout.strip() if r.returncode == 0 else None


def stamp(profile: str, commit: str | None = None, cwd=None) -> dict:
    """What every report states: the params profile, the commit (with +dirty when tracked files
    other than the rendered reports have uncommitted changes; 'unknown' outside a checkout) and
    the date (UTC)."""
    if commit is None:
        head = _git("rev-parse", "--short=12", "HEAD", cwd=cwd)
        dirty = _git("status", "--porcelain", "--untracked-files=no", "--", ".", ":(exclude)reports", cwd=cwd)
        commit = "unknown" if head is None else head + ("+dirty" if dirty else "")
    now = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    return {"profile": profile, "commit": commit, "date": now}


def claim(id: str, claim: str, paper: str, reproduced: str, status: str, report: str, note: str = "") -> dict:
    """One row of the claims table."""
    if status not in STATUSES:
        raise ValueError(f"status must be one of {STATUSES}, got {status!r}")
    return {"id": id, "claim": claim, "paper": paper, "reproduced": reproduced, "status": status,
            "report": report, "note": note}


def status_within(reproduced: float, paper: float, rel: float | None = None, abs_: float | None = None) -> str:
    """'reproduced' when ``reproduced`` is within ``rel`` (relative) or ``abs_`` of ``paper``, else 'differs'."""
    ok = False
    if rel is not None:
        ok |= abs(reproduced - paper) <= rel * abs(paper)
    if abs_ is not None:
        ok |= abs(reproduced - paper) <= abs_
    return "reproduced" if ok else "differs"


def write_claims(path, rows: list[dict]) -> None:
    with atomic_path(path) as tmp:
        Path(tmp).write_text(json.dumps(rows, indent=1) + "\n")


def read_claims(paths) -> list[dict]:
    rows = []
    for p in paths:
        rows.extend(json.loads(Path(p).read_text()))
    return rows


_CSS = """
body{font-family:system-ui,sans-serif;max-width:75em;margin:2em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;width:100%}td,th{border:1px solid #ccc;padding:.4em .6em;vertical-align:top}
th{background:#f3f3f3;text-align:left}td.claim{font-style:italic;max-width:28em}
.reproduced{background:#e3f6e3}.differs{background:#fdf2d0}.not-reproduced{background:#f8dcdc}
.not-yet{background:#eee;color:#666}.assumption{background:#e4ecfa}.stamp{color:#555}
"""


def render_index(rows: list[dict], out, stamp_: dict, reports: list[str], title: str = "Claims table",
                 notes: list[str] | None = None) -> None:
    """Write the claims table as one HTML page (atomically)."""
    have = {r["id"] for r in rows}
    rows = list(rows) + [dict(r, reproduced="", status="not yet", note="analysis not run yet")
                         for r in PENDING if r["id"] not in have]
    counts = {s: sum(r["status"] == s for r in rows) for s in STATUSES}
    e = html.escape
    body = [f"<h1>{e(title)}</h1>",
            "<p>Optimizing Sensor Network Design for Multiple Coverage (Taus &amp; Tsai), reproduced.</p>",
            f"<p class=stamp>profile <b>{e(stamp_['profile'])}</b> &middot; commit <code>{e(stamp_['commit'])}</code>"
            f" &middot; {e(stamp_['date'])}</p>",
            "<p>" + " &middot; ".join(f"{n} {e(s)}" for s, n in counts.items() if n) + "</p>"]
    for n in notes or []:
        body.append(f"<p>{e(n)}</p>")
    body.append("<p>Reports: " + ", ".join(f'<a href="{e(r)}">{e(r.removesuffix(".html"))}</a>' for r in reports)
                + "</p>")
    body.append("<table><tr><th>claim (the paper's words)</th><th>paper</th><th>reproduced</th><th>status</th>"
                "<th>report</th></tr>")
    for r in rows:
        cls = r["status"].replace(" ", "-")
        note = f"<br><small>{e(r['note'])}</small>" if r.get("note") else ""
        link = f'<a href="{e(r["report"])}">{e(r["report"].removesuffix(".html"))}</a>' if r.get("report") else ""
        rid = f" id={e(r['id'])}" if r.get("id") else ""
        body.append(f"<tr class={cls}{rid}><td class=claim>{e(r['claim'])}</td><td>{e(r['paper'])}</td>"
                    f"<td>{e(r['reproduced'])}{note}</td><td>{e(r['status'])}</td><td>{link}</td></tr>")
    body.append("</table>")
    page = (f"<!doctype html><html><head><meta charset=utf-8><title>{e(title)}</title><style>{_CSS}</style></head>"
            f"<body>{''.join(body)}</body></html>\n")
    with atomic_path(out) as tmp:
        Path(tmp).write_text(page)


def main(argv=None) -> int:
    """``python -m repro.report index --claims A.json ... --reports a.html ... --profile P --out index.html``"""
    import argparse

    ap = argparse.ArgumentParser(prog="python -m repro.report")
    sub = ap.add_subparsers(dest="cmd", required=True)
    ix = sub.add_parser("index", help="render the claims table")
    ix.add_argument("--claims", nargs="*", default=[])
    ix.add_argument("--reports", nargs="*", default=[])
    ix.add_argument("--profile", required=True)
    ix.add_argument("--commit", default=None)
    ix.add_argument("--note", action="append", default=[])
    ix.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    rows = read_claims(args.claims)
    render_index(rows, args.out, stamp(args.profile, args.commit), [Path(r).name for r in args.reports],
                 notes=args.note)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
