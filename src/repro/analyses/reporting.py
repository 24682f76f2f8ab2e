"""Reports: the stamp every report carries, claims files, and the claims table (index.html).

Each analysis notebook writes a claims file: a JSON list of rows
``{"id", "claim", "paper", "reproduced", "status", "report", "note", "class", "where", "criterion",
"maps", "stamp"}`` where ``claim`` quotes the paper, ``paper`` and ``reproduced`` are short values,
``status`` is one of :data:`STATUSES`, and ``class``, ``where`` (the paper's figure, table or
proposition) and ``criterion`` come from the claim's entry in :mod:`repro.analyses`; ``maps`` says
where the maps came from and ``stamp`` is the report's own (profile, commit, date).
:func:`render_index` gathers them into one HTML table, adds the rows of analyses that have not
run yet as "not yet", marks rows whose report is older than the code it depends on, and stamps
the page with the profile, the commit and the date.
"""

from __future__ import annotations

import datetime as _dt
import html
import json
import subprocess
from pathlib import Path

from repro.analyses import CLASSES, REAL_SUFFIX, analysis_of, claim_spec
from repro.analyses.claims import STATUS_MEANING, STATUSES, claim, status_within
from repro.analyses.plan_doc import plan_rows
from repro.base.files import atomic_path
from repro.base.errors import ReproError
from repro.base.files import load_json, sha256_file

__all__ = ["STATUSES", "STATUS_MEANING", "stamp", "claim", "write_claims", "read_claims", "varying_path", "stamp_path",
           "VARYING", "results_files", "file_digests", "results_digest", "render_index", "stale_reports",
           "status_within", "PENDING", "DEPENDS", "facts_path", "read_facts", "machine_words", "banner", "merge_twins"]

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


def varying_path(path) -> Path:
    """Where the run-to-run varying rows of a claims file live: ``x.json`` -> ``x.varying.json``."""
    p = Path(path)
    return p.with_name(f"{p.stem}.varying{p.suffix}")


def stamp_path(path) -> Path:
    """Where the stamp of a claims file's report lives: ``x.json`` -> ``x.stamp.json`` (apart from
    the rows, which repeat bit for bit between runs; the stamp has the date and the commit)."""
    p = Path(path)
    return p.with_name(f"{p.stem}.stamp{p.suffix}")


def facts_path(path) -> Path:
    """Where a claims file's facts go: ``<name>.facts.json`` beside it."""
    p = Path(path)
    return p.with_name(f"{p.stem}.facts{p.suffix}")


def write_claims(path, rows: list[dict], stamp_: dict | None = None, facts: dict | None = None) -> None:
    """Write claim rows atomically: the rows that repeat bit for bit to ``path``, those flagged
    ``varies`` (timings) to :func:`varying_path` (removed when there are none), and ``stamp_``
    (the report's :func:`stamp`) to :func:`stamp_path`; :func:`read_claims` puts it back into
    every row. ``facts``: what the report's numbers rest on (maps, scale ratios; JSON values that
    repeat bit for bit), to :func:`facts_path`, for the index's banner (:func:`banner`)."""
    if facts is not None:
        with atomic_path(facts_path(path)) as tmp:
            Path(tmp).write_text(json.dumps(facts, indent=1, sort_keys=True) + "\n")
    if stamp_ is not None:
        with atomic_path(stamp_path(path)) as tmp:
            Path(tmp).write_text(json.dumps(stamp_, indent=1) + "\n")
    fixed = [r for r in rows if not r.get("varies")]
    varying = [r for r in rows if r.get("varies")]
    with atomic_path(path) as tmp:
        Path(tmp).write_text(json.dumps(fixed, indent=1) + "\n")
    vp = varying_path(path)
    if varying:
        with atomic_path(vp) as tmp:
            Path(tmp).write_text(json.dumps(varying, indent=1) + "\n")
    elif vp.exists():
        vp.unlink()


def read_claims(paths) -> list[dict]:
    """The rows of claims files, each followed by its varying rows (when it has any), each with
    its report's stamp (when the file has one)."""
    rows = []
    for p in paths:
        sp = stamp_path(p)
        st = json.loads(sp.read_text()) if sp.exists() else None
        for q in (Path(p), varying_path(p)):
            if q == Path(p) or q.exists():
                rows.extend(dict(r, stamp=st) if st else r for r in json.loads(q.read_text()))
    return rows


# ---------------------------------------------------------------------------------------------
# The results digest: what two runs of the same profile must agree on, byte for byte
# ---------------------------------------------------------------------------------------------

# files under results/<profile>/ that legitimately differ between two runs (README, "Repeatability")
VARYING = (
    "notebooks/*",          # executed notebooks: outputs with dates, timings, the commit
    "logs/*",               # rule logs: progress bars, timings
    "benchmarks/*",         # Snakemake's benchmark records of each job: seconds, memory
    "reports/*",            # rendered HTML (the ci profile's reports_dir): stamps with dates
    "*timings*.parquet",    # seconds per map and method (study, calibration, network study)
    "*/timings.json",       # seconds per training epoch, and the machine
    "*.varying.json",       # claim rows that are measurements of time
    "*.stamp.json",         # the commit and date each report was made at
    "city/result.json",     # repro place's result holds its timings; its sensors are in sensors.geojson (checked)
    ".*",                   # temporary files of an interrupted write
    "*/.*",
)


def results_files(root) -> list[Path]:
    """The files under ``root`` that enter the digest: every file except :data:`VARYING`, sorted."""
    from fnmatch import fnmatch

    root = Path(root)
    out = []
    for p in sorted(root.rglob("*")):
        if not p.is_file():
            continue
        rel = p.relative_to(root).as_posix()
        if any(fnmatch(rel, pat) for pat in VARYING):
            continue
        out.append(p)
    return out


def file_digests(root) -> dict[str, str]:
    """SHA-256 of every results file under ``root``, keyed by its path relative to ``root``."""
    root = Path(root)
    return {p.relative_to(root).as_posix(): sha256_file(p) for p in results_files(root)}


def results_digest(root) -> dict:
    """One SHA-256 over the results files' relative paths and contents (:func:`file_digests`), with
    the per-file digests: two runs of the same profile must give the same value."""
    import hashlib

    files = file_digests(root)
    h = hashlib.sha256()
    for rel, d in files.items():
        h.update(f"{rel}\0{d}\n".encode())
    return {"digest": h.hexdigest(), "n_files": len(files), "files": files}


_CSS = """
body{font-family:system-ui,sans-serif;max-width:90em;margin:2em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;width:100%}td,th{border:1px solid #ccc;padding:.4em .6em;vertical-align:top}
th{background:#f3f3f3;text-align:left}td.claim{font-style:italic;max-width:26em}td.crit{max-width:20em;color:#444}
.reproduced{background:#e3f6e3}.differs{background:#fdf2d0}.not-reproduced{background:#f8dcdc}
.contrary-at-reduced-scale{background:#fbe6d6}.inconclusive{background:#efe6f7}.not-yet{background:#eee;color:#666}.assumption{background:#e4ecfa}
.stamp{color:#555}.stale{color:#a33;font-weight:bold}dl.legend dt{font-weight:bold}dl.legend dd{margin:0 0 .3em 1.5em}
.banner{background:#fff8e1;border:1px solid #e0c060;padding:.6em .9em;margin:1em 0}
table.counts{width:auto;margin:.5em 0}
"""

_CHECKOUT = Path(__file__).resolve().parents[3]  # the checkout of an editable install (git answers None elsewhere)

#: Where a report's results come from, for its freshness: a change to these paths after the
#: commit it was rendered at makes it stale (the package, its notebook, the profiles).
DEPENDS = ("src/repro", "notebooks/{name}.ipynb", "params", "rules", "Snakefile")


def stale_reports(rows: list[dict], head: str | None, cwd=None) -> dict[str, str]:
    """report -> why it is stale, for the reports of ``rows`` whose stamp is not ``head``: the
    code, notebook or parameters it depends on (:data:`DEPENDS`) changed since its commit (by
    ``git diff``), its commit is unknown here, or it was rendered from uncommitted changes.
    Reports at ``head`` are fresh; without a checkout (``head`` None) nothing is judged."""
    out = {}
    if not head or head == "unknown":
        return out
    head_c = head.split("+")[0]
    for r in rows:
        rep, st = r.get("report"), r.get("stamp")
        if not rep or not st or rep in out:
            continue
        c = str(st.get("commit", "unknown"))
        if c == head:
            continue
        name = rep.removesuffix(".html")
        if c == "unknown" or c.endswith("+dirty"):
            out[rep] = f"rendered at {c}: its code cannot be compared with {head}"
            continue
        paths = [d.format(name=name) for d in DEPENDS]
        changed = _git("diff", "--name-only", c, head_c, "--", *paths, cwd=cwd or _CHECKOUT)
        if changed is None:
            out[rep] = f"rendered at {c}, a commit not in this checkout"
        elif changed:
            files = changed.splitlines()
            out[rep] = f"rendered at {c}; since then {len(files)} file(s) it depends on changed ({files[0]}, ...)"
        elif head.endswith("+dirty"):
            out[rep] = f"rendered at {c}; this checkout has uncommitted changes"
    return out


def read_facts(paths) -> dict:
    """The facts beside claims files (:func:`facts_path`), merged: report name -> its facts."""
    out = {}
    for p in paths:
        fp = facts_path(p)
        if fp.is_file():
            data = load_json(fp, "facts file")
            if not isinstance(data, dict):
                raise ReproError(f"facts file {str(fp)!r} must hold a JSON object")
            out[Path(p).stem] = data
    return out


def machine_words() -> str:
    """This machine in words: the CPU's model, its cores, the OS."""
    import os
    import platform

    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{model}, {os.cpu_count()} cores, {platform.system()} {platform.machine()}"


def banner(facts: dict, machine: str | None = None) -> list[str]:
    """What every number of the claims table rests on, in sentences (the index's banner, and the
    README's, checked against it by a test): each population of maps and how it compares with the
    paper's dataset (the study's and the examples' facts), the networks as trained and how often
    they pick inside Algorithm 1's choice set against a random pick (the surrogate's), the
    theorem check's extent (the bounds'), the height convention, the timing's hardware and the
    machine. A report without facts leaves its sentence out."""
    out = []
    st, ex, sg, bd = (facts.get(k, {}) for k in ("study", "examples", "surrogate", "bounds"))
    pops = st.get("populations") or {}
    maps = [f"the study's {st['synthetic']}" if st.get("synthetic") else "",
            f"and {st['real']}" if st.get("real") else "",
            f"the examples on one map: {ex['map']}" if ex.get("map") else ""]
    if any(maps):
        out.append("Maps: " + "; ".join(m for m in maps if m) + ".")
    if pops:
        out.append("Populations against the paper's dataset (Massachusetts Buildings, 256 px crops at 1 m): "
                   + "; ".join(f"{k}: {v}" for k, v in pops.items()) + ". Each study row states the population it "
                   "is judged on; no population vouches for another.")
    if sg:
        per = sg.get("samples_per_network")
        samples = (", ".join(f"{k} {int(n):,}" for k, n in per.items()) + " samples" if isinstance(per, dict) and per
                   else f"{sg['samples_trained']:,} samples each")
        out.append(f"Networks: trained on {samples} (at most {sg['trained_ratio']:.3f} of the paper's "
                   f"{sg['paper_samples']:,}), training splits at least {sg['data_ratio']:.3f} of the paper's "
                   f"datasets, {sg['parameters']:,} parameters ({sg['param_ratio']:.3f} of the paper's), "
                   f"{sg['epochs']} epochs ({sg['epoch_ratio']:.3f} of the 30 assumed); every network row is "
                   "judged at this scale.")
        hit = sg.get("hit_rate")
        if isinstance(hit, dict) and hit:
            words = "; ".join(f"{k} {h['rate']:.3f} (95% lower bound {h['lower']:.3f}) against {h['chance']:.4f} for a "
                              f"random pick{'' if h.get('valid') else ', no better than chance by the plan'}"
                              for k, h in hit.items())
            out.append(f"Held-out hit rate (argmax inside Algorithm 1's choice set): {words}; a network row whose "
                       "network is no better than chance is inconclusive.")
        if sg.get("timing_hardware"):
            out.append(f"Timing: measured on {sg['timing_hardware']}, against the paper's 24-core Xeon and V100 GPU.")
    if bd.get("extent") or bd.get("map"):
        out.append(f"Theory: Theorem 3.1 checked against proven optima on {bd.get('extent') or bd['map'] + ' maps'}.")
    if st.get("heights"):
        out.append(f"Heights: {st['heights']}.")
    if machine:
        isa = f"; torch's kernels pinned to {sg['cpu_isa']}" if sg.get("cpu_isa") else ""
        out.append(f"Machine: {machine}{isa}.")
    return out


def merge_twins(rows: list[dict]) -> list[dict]:
    """One row per claim: a claim judged on a second population (its id ends in
    :data:`repro.analyses.REAL_SUFFIX`) joins its first population's row as ``twin`` (the second
    row), so the table counts it once, by its first population's status; a twin whose first row
    is absent stays a row of its own."""
    ids = {r["id"] for r in rows}
    twins = {r["id"].removesuffix(REAL_SUFFIX): r for r in rows
             if r["id"].endswith(REAL_SUFFIX) and r["id"].removesuffix(REAL_SUFFIX) in ids}
    return [dict(r, twin=twins[r["id"]]) if r["id"] in twins else r for r in rows
            if not (r["id"].endswith(REAL_SUFFIX) and r["id"].removesuffix(REAL_SUFFIX) in ids)]


def _plan_appendix(plan: dict, e) -> list[str]:
    out = ["<h2 id=plan>Appendix: the analysis plan</h2>",
           "<p>Written before the data (docs/analysis-plan.md, from the registry and the profile's plan values): for "
           "each claim its testable form, population, statistic, test, margin, Holm family, the smallest effect the "
           "test can see, the checks before a verdict and the decision table.</p>",
           "<p>Values: " + "; ".join(f"{e(k)} = {e(str(v))}" for k, v in plan.items()) + "</p>",
           "<table class=plan><tr><th>claim</th><th>hypothesis</th><th>contrary</th><th>population</th><th>statistic and "
           "test</th><th>margin</th><th>family</th><th>smallest effect seen</th><th>decision</th></tr>"]
    for r in plan_rows(plan):
        checks = "".join(f"<br><small>before: {e(c)}</small>" for c in r["validity"])
        dec = "<br>".join(f"{e(o)} &rarr; <b>{e(s)}</b>" for o, s in r["decision"])
        out.append(f"<tr id=plan-{e(r['id'])}><td><a href=#{e(r['id'])}>{e(r['id'])}</a><br><small>{e(r['class'])}"
                   f"</small></td><td>{e(r['hypothesis'])}</td><td>{e(r['contrary'])}</td><td>{e(r['population'])}</td>"
                   f"<td>{e(r['statistic'])}<br><small>{e(r['test'])}</small></td><td>{e(r['margin'])}</td>"
                   f"<td>{e(r['family'])}</td><td>{e(r['mde'])}</td><td>{dec}{checks}</td></tr>")
    out.append("</table>")
    return out


def render_index(rows: list[dict], out, stamp_: dict, reports: list[str], title: str = "Claims table",
                 notes: list[str] | None = None, digest: dict | None = None, stale: dict | None = None,
                 banner_lines: list[str] | None = None, plan: dict | None = None) -> None:
    """Write the claims table as one HTML page (atomically): ``banner_lines`` (:func:`banner`)
    first, then the counts by class (each class by status; a claim judged on two populations
    counts once, :func:`merge_twins`), then by status; ``digest`` (from :func:`results_digest`)
    is printed with its per-file list; ``stale`` (from :func:`stale_reports`) marks rows whose
    report is older than what it depends on; ``plan`` (the profile's plan values): the analysis
    plan as an appendix, each row linked to its entry."""
    have = {r["id"] for r in rows}
    rows = list(rows) + [dict(r, reproduced="", status="not yet", note="analysis not run yet")
                         for r in PENDING if r["id"] not in have]
    rows = merge_twins([_with_spec(r) for r in rows])
    stale = stale or {}
    counts = {s: sum(r["status"] == s for r in rows) for s in STATUSES}
    by_class = {c: sum(r.get("class") == c for r in rows) for c in CLASSES}
    e = html.escape
    body = [f"<h1>{e(title)}</h1>",
            "<p>Optimizing Sensor Network Design for Multiple Coverage (Taus &amp; Tsai), reproduced.</p>"]
    if banner_lines:
        body.append("<div class=banner><b>What these numbers rest on.</b> " + " ".join(e(b) for b in banner_lines)
                    + "</div>")
    body.append(f"<p class=stamp>this page: profile <b>{e(stamp_['profile'])}</b> &middot; commit "
                f"<code>{e(stamp_['commit'])}</code> &middot; {e(stamp_['date'])}; each row carries its own report's "
                "stamp</p>")
    used = [s for s in STATUSES if counts[s]]
    body.append("<table class=counts><tr><th>class</th><th>rows</th>" + "".join(f"<th>{e(s)}</th>" for s in used)
                + "</tr>")
    for c, n in by_class.items():
        if n:
            body.append(f"<tr><td>{e(c)}</td><td>{n}</td>" + "".join(
                f"<td>{sum(r.get('class') == c and r['status'] == s for r in rows) or ''}</td>" for s in used)
                + "</tr>")
    body.append("</table>")
    body.append("<p>By status: " + " &middot; ".join(f"{n} {e(s)}" for s, n in counts.items() if n) + "</p>")
    if any(r.get("twin") for r in rows):
        body.append("<p>A claim judged on two populations (the synthetic maps, then the real squares) is one row and "
                    "counts once, by its first population's status; the second's status stands beside it.</p>")
    if stale:
        body.append(f"<p class=stale>{len(stale)} report(s) older than the code they depend on: "
                    + "; ".join(f"{e(k)}: {e(v)}" for k, v in stale.items()) + "</p>")
    for n in notes or []:
        body.append(f"<p>{e(n)}</p>")
    body.append("<p>Reports: " + ", ".join(f'<a href="{e(r)}">{e(r.removesuffix(".html"))}</a>' for r in reports)
                + "</p>")
    body.append("<table><tr><th>claim (the paper's words)</th><th>in the paper</th><th>class</th><th>paper</th>"
                "<th>reproduced</th><th>status</th><th>criterion</th><th>maps</th><th>report</th></tr>")
    planned = {r["id"] for r in plan_rows(plan)} if plan else set()
    for r in rows:
        cls = r["status"].replace(" ", "-")
        note = f"<br><small>{e(r['note'])}</small>" if r.get("note") else ""
        tw = r.get("twin")
        status = e(r["status"])
        if tw:
            note += (f"<br><b>Second population</b> ({e(tw.get('maps', ''))}): {e(tw['reproduced'])}"
                     f"<br><small>{e(tw.get('note', ''))}</small>")
            status = f"{status}<br><small>real squares: <b>{e(tw['status'])}</b></small>"
        if r.get("id") in planned:
            status += f"<br><small><a href=#plan-{e(r['id'])}>plan</a></small>"
        link = f'<a href="{e(r["report"])}">{e(r["report"].removesuffix(".html"))}</a>' if r.get("report") else ""
        st = r.get("stamp") or {}
        if st:
            link += f"<br><small class=stamp>{e(str(st.get('commit', '')))} &middot; {e(str(st.get('date', '')))}</small>"
        if st and r.get("report") in stale:
            link += "<br><small class=stale>stale</small>"
        rid = f" id={e(r['id'])}" if r.get("id") else ""
        body.append(f"<tr class={cls}{rid}><td class=claim>{e(r['claim'])}</td><td>{e(r.get('where', ''))}</td>"
                    f"<td>{e(r.get('class', ''))}</td><td>{e(r['paper'])}</td>"
                    f"<td>{e(r['reproduced'])}{note}</td><td>{status}</td>"
                    f"<td class=crit>{e(r.get('criterion', ''))}</td><td>{e(r.get('maps', ''))}</td><td>{link}</td></tr>")
    body.append("</table>")
    body.append("<h2>Legend</h2><dl class=legend>"
                + "".join(f"<dt>{e(s)}</dt><dd>{e(m)}</dd>" for s, m in STATUS_MEANING.items())
                + "".join(f"<dt>class: {e(c)}</dt><dd>{e(m)}</dd>" for c, m in CLASSES.items()) + "</dl>")
    if plan:
        body += _plan_appendix(plan, e)
    if digest is not None:
        body.append(f"<p class=digest>results digest (SHA-256 of {digest['n_files']} results files, "
                    f"timings, logs, stamps and rendered pages excluded): <code>{e(digest['digest'])}</code></p>")
        body.append("<details><summary>per file</summary><pre>" + "\n".join(
            f"{e(d)}  {e(rel)}" for rel, d in digest["files"].items()) + "</pre></details>")
    page = (f"<!doctype html><html><head><meta charset=utf-8><title>{e(title)}</title><style>{_CSS}</style></head>"
            f"<body>{''.join(body)}</body></html>\n")
    with atomic_path(out) as tmp:
        Path(tmp).write_text(page)


def _with_spec(r: dict) -> dict:
    """A row with its registered class, place in the paper and criterion: the registry's, over what
    the row was written with (they do not depend on a run, so a committed claims file written
    before a change of the registry shows the registry's); its maps, when the row has none, its
    analysis's. An unregistered id keeps what it has."""
    try:
        spec, an = claim_spec(r["id"]), analysis_of(r["id"])
    except KeyError:
        return r
    out = {"maps": an.maps, **r, "class": spec.cls, "where": spec.where, "criterion": spec.criterion}
    if spec.cls == "assumption" and r.get("status") not in ("assumption", "not yet"):
        # the registry classes the row as a convention, measured and not judged: a file written when it was judged
        # shows the registry's class and status, its old verdict kept in the note
        out["note"] = (f"{r.get('note', '')}; written as {r['status']!r} when this row was judged; the registry now "
                       "classes it an assumption").lstrip("; ")
        out["status"] = "assumption"
    return out


def checked_claims(paths) -> list[dict]:
    """:func:`read_claims`, with every file and row checked: a missing file, malformed JSON or a
    row without its string fields is a one-line error naming the file."""
    rows = []
    for p0 in paths:
        sp = stamp_path(p0)
        st = load_json(sp, "claims stamp file") if sp.exists() else None
        if st is not None and not (isinstance(st, dict) and all(isinstance(v, str) for v in st.values())):
            raise ReproError(f"claims stamp file {str(sp)!r} must hold a JSON object of strings")
        for p in [q for q in (Path(p0), varying_path(p0)) if q == Path(p0) or q.exists()]:
            data = load_json(p, "claims file")
            if not isinstance(data, list):
                raise ReproError(f"claims file {str(p)!r} must hold a JSON list of claim rows, got {type(data).__name__}")
            for i, r in enumerate(data):
                if not isinstance(r, dict):
                    raise ReproError(f"claims file {str(p)!r}: row {i} is not a JSON object")
                for key in ("id", "claim", "paper", "reproduced", "status"):
                    if not isinstance(r.get(key), str):
                        raise ReproError(f"claims file {str(p)!r}: row {i} needs a string {key!r}")
                for key in ("report", "note", "class", "where", "criterion", "maps"):
                    if r.get(key) is not None and not isinstance(r[key], str):
                        raise ReproError(f"claims file {str(p)!r}: row {i}: {key!r} must be a string")
                if r["status"] not in STATUSES:
                    raise ReproError(f"claims file {str(p)!r}: row {i} has status {r['status']!r}; "
                                     f"use one of {', '.join(STATUSES)}"[:300])
                rows.append(dict(r, stamp=st) if st else r)
    return rows


# ---------------------------------------------------------------------------------------------
# What every notebook does first and last (they stay thin: parameters, calls, display)
# ---------------------------------------------------------------------------------------------

#: The file every report with an interactive figure loads, once, from its own folder (written by
#: the workflow into the reports folder; :func:`write_plotly_js`), so no report inlines 4.8 MB.
PLOTLY_JS = "plotly.min.js"


def header(profile: str, commit: str | None = None, maps: str | None = None) -> dict:
    """Start a report: the house figure style, the stamp line (and, when given, a line saying which
    maps it ran on: source and seeds) displayed; returns the :func:`stamp`."""
    import matplotlib.pyplot as plt
    from IPython.display import Markdown, display

    plt.rcParams.update({"figure.dpi": 110, "figure.figsize": (10, 4.5), "font.size": 9})
    plt.switch_backend(plt.get_backend())  # activates the kernel's inline backend: a returned Figure displays
    st = stamp(profile, commit)
    display(Markdown(f"*profile **{st['profile']}** · commit `{st['commit']}` · {st['date']}*"))
    if maps:
        display(Markdown(f"*maps: {maps}*"))
    return st


def finish(rows: list[dict], claims_out, stamp_: dict, facts: dict | None = None, plan: dict | None = None):
    """End a report: write its claim rows (and ``facts``, for the index's banner; ``plan``, the
    profile's plan values the rows were judged by, goes with them for the index's appendix) when
    ``claims_out`` is set, and return them as the table the report shows."""
    import pandas as pd
    from IPython.display import Markdown, display

    if plan is not None:
        facts = dict(facts or {}, plan=dict(plan))
    if claims_out:
        write_claims(claims_out, rows, stamp_, facts)
    display(Markdown("### Claims checked here"))
    if not rows:
        return pd.DataFrame()
    cols = ["claim", "where", "class", "paper", "reproduced", "status", "criterion", "note"]
    return pd.DataFrame(rows).reindex(columns=cols).fillna("").style.hide(axis="index").set_uuid("claims")


def plotly_html(fig, js: str = PLOTLY_JS):
    """A plotly figure as HTML for a report: the figure's div and a script that loads ``js`` (a
    path relative to the rendered report) instead of inlining plotly.js."""
    from IPython.display import HTML

    import hashlib

    div = "plot-" + hashlib.sha256(fig.to_json().encode()).hexdigest()[:12]  # the same bytes on every run
    return HTML(fig.to_html(full_html=False, include_plotlyjs=js, div_id=div, config={"displaylogo": False}))


def write_plotly_js(out) -> None:
    """Write the plotly.js bundle of the installed plotly to ``out`` (atomically)."""
    from plotly.offline import get_plotlyjs

    with atomic_path(out) as tmp:
        Path(tmp).write_text(get_plotlyjs())
